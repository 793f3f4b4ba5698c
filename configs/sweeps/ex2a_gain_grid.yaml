# Example 2A's gain sweep (docs/guide/paper.md, "Example 2's gain"): law 2.b with L = [Lp I, Lv I] on
# G^+ e, over Lv in {5, 10, 20, 40} and Lp/Lv in {1, 5, 10}; the shipped config
# (configs/paper/ex2a_law2b.yaml) uses the fastest, Lp = Lv = 10.
#   ilc-pin sweep configs/sweeps/ex2a_gain_grid.yaml     then   ilc-pin plot runs/ex2a_gain_grid
name: ex2a_gain_grid
description: Example 2A, law 2.b, gains Lv x Lp/Lv.
base: ../paper/ex2a_law2b.yaml
parameters:
  - {path: "learning.updates[0].Lv", name: Lv, values: [5.0, 10.0, 20.0, 40.0]}
  - {name: Lp_over_Lv, values: [1.0, 5.0, 10.0]}
derived:
  "learning.updates[0].Lp": Lv * Lp_over_Lv
