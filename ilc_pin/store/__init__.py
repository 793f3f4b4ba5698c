"""Results on disk: atomic, durable writing and careful reading of result folders.

- `results`: run folders (trial files, summary, config) written and read; `writer`: the
  background writer; `npz`: trial files built in memory; `lock`: one writer per folder;
- `budget`: the memory and disk a run will need, checked before it starts;
- `linearization_cache`: the frozen norm-optimal models kept in a session folder.
"""
