"""The paper's numbers (ilc_pin/reproduce.py): every config in configs/paper/ and
configs/paper/readings/ is run by `reproduce` and its J and iteration count are compared
with the figure printed in the paper (the config's `paper:` section).

Rows that match are held to the printed digits: J within half a unit of the last printed
digit, the iteration count exact. Rows that docs/paper-reading.md (and the README's list of
differences) explain as not reproducible are tested as such: they must differ in the
documented direction, for the reason given in each test's docstring. A row that moves
outside its band fails: either the code changed the paper's numbers, or the notes are out
of date."""

from __future__ import annotations

import json
from decimal import Decimal
from pathlib import Path
from typing import Any

import pytest

from conftest import PAPER
from ilc_pin.config.sections import load_config
from ilc_pin.reproduce import reproduce

pytestmark = pytest.mark.slow  # 25 runs, about 10 s

CONFIGS = sorted(PAPER.glob("*.yaml")) + sorted(PAPER.glob("*/*.yaml"))
TOLERANCE = 1e-4  # the paper's stop rule, J < 1e-4 (every paper config's stop.tolerance)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, dict[str, Any]]:
    """name -> {"summary": summary.json, "paper": the config's paper section}, all runs of
    one `reproduce` (which also writes table.md)."""
    out = tmp_path_factory.mktemp("reproduce")
    table = reproduce(CONFIGS, out, echo=None).read_text()
    found = {}
    for path in CONFIGS:
        cfg = load_config(path)
        assert cfg.paper is not None, f"{path.name} has no paper section"
        assert f"`{cfg.name}`" in table
        found[str(cfg.name)] = {"summary": json.loads((out / str(cfg.name) / "summary.json")
                                                      .read_text()),
                                "paper": cfg.paper.as_dict()}
    return found


def J(run: dict[str, Any]) -> float:
    """Our final J in the paper's unit, 1e-4."""
    return run["summary"]["J"][-1] / 1e-4


def half_digit(printed: float) -> float:
    """Half a unit of the last printed digit: 0.13 -> 0.005, 0.9 -> 0.05."""
    return 0.5 * 10.0 ** Decimal(repr(printed)).as_tuple().exponent


def test_every_paper_config_states_the_papers_row_and_is_tested_here(runs) -> None:
    tested = set(MATCH) | set(DIFFERENT)
    assert set(runs) == tested
    assert all(r["paper"]["example"] and r["paper"]["row"] for r in runs.values())


# ---- rows that match to the printed digits ----------------------------------------------

#: The default reading (m = 2 kg, start on the reference): 1A, 1B law 2.b, 2A law 2.b.
MATCH = ["ex1a_law1a", "ex1b_law2b", "ex2a_law2b"]


@pytest.mark.parametrize("name", MATCH)
def test_a_row_matches_the_papers_J_to_the_printed_digits_and_its_iterations(runs, name):
    run = runs[name]
    paper = run["paper"]
    assert abs(J(run) - paper["J_over_1e4"]) <= half_digit(paper["J_over_1e4"]), J(run)
    assert run["summary"]["iterations"] == paper["iterations"]
    assert run["summary"]["stop_reason"] == "converged"


# ---- rows that differ, as documented ------------------------------------------------------

def test_1b_feedback_only_is_6_percent_above_the_paper(runs) -> None:
    """README ("Feedback only, 210 vs 198"): the remaining 6 % is likely unstated details
    of the paper's simulation (how J is integrated, the bars' exact inertia). Ours is higher,
    by less than a tenth; no learning update runs."""
    run = runs["ex1b_feedback_only"]
    assert 1.0 < J(run) / run["paper"]["J_over_1e4"] < 1.1
    assert run["summary"]["iterations"] == 0


def test_1b_law_1a_ends_below_the_papers_J_after_the_same_50_iterations(runs) -> None:
    """Reading 6 (law 1 at k = 0, one-sided difference) and reading 2 (start on the
    reference): law 1.a depends on both; ours ends at 2.95e-4 against the printed 4.1e-4,
    lower, but like the paper it does not reach 1e-4 in 50 iterations."""
    run = runs["ex1b_law1a"]
    assert 0.5 * run["paper"]["J_over_1e4"] < J(run) < run["paper"]["J_over_1e4"]
    assert run["summary"]["iterations"] == run["paper"]["iterations"] == 50
    assert run["summary"]["stop_reason"] == "max_iterations"


def test_1b_law_1a_with_constant_inertia_learns_almost_as_well_as_law_1a(runs) -> None:
    """The paper prints no number, only "almost equally well" as law 1.a: ours ends at or
    below law 1.a's J within its 50 iterations."""
    run = runs["ex1b_law1a_const_inertia"]
    assert run["paper"]["J_over_1e4"] is None
    assert J(run) <= J(runs["ex1b_law1a"]) and run["summary"]["iterations"] <= 50


def test_1b_law_2a_diverges_as_printed(runs) -> None:
    """The paper: the Newton-like law 2.a diverges (no J printed)."""
    assert runs["ex1b_law2a"]["summary"]["stop_reason"] == "diverged"


def test_1b_law_2c_learns_nothing_where_the_paper_prints_7_7(runs) -> None:
    """Reading 4: with Phi = dT B and the printed Q the steepest-descent gain is about six
    orders of magnitude below operator b's; implemented as printed and not tuned, J barely
    moves from feedback-only's (well above the printed 7.7e-4)."""
    run = runs["ex1b_law2c"]
    J0 = run["summary"]["J"][0] / 1e-4
    assert J(run) > 10 * run["paper"]["J_over_1e4"]
    assert 0.99 * J0 < J(run) <= J0
    assert run["summary"]["iterations"] == run["paper"]["iterations"] == 50


def test_1b_law_1a_and_2b_converges_in_a_few_more_iterations_than_printed(runs) -> None:
    """README ("1.a & 2.b: 8 vs 5 iterations"): law 1 depends on its boundary rule at k = 0
    (reading 6) and on the initial velocity (reading 2). Ours needs more iterations than
    the printed 5, at most twice as many, and ends below the stop tolerance."""
    run = runs["ex1b_law1a_law2b"]
    assert run["paper"]["iterations"] < run["summary"]["iterations"] <= 2 * run["paper"][
        "iterations"]
    assert run["summary"]["stop_reason"] == "converged" and J(run) < 1.0


def test_1c_step_stops_improving_within_one_trial_of_the_printed_27(runs) -> None:
    """README ("1C, 27 iterations"): the step is not realizable, so J cannot reach 1e-4 and
    the paper stops at "no further improvement", which it does not define. Ours (patience
    10) finds its best J one trial after the printed 27 and stops for no improvement."""
    run = runs["ex1c_step_law2b"]
    s = run["summary"]
    assert s["stop_reason"] == "no_improvement"
    assert abs(s["best_trial"] - run["paper"]["iterations"]) <= 1
    assert s["best_J"] > TOLERANCE


def test_2a_law_1a_converges_within_two_iterations_of_the_printed_33(runs) -> None:
    """Example 2A, law 1.a: printed 0.73e-4 after 33 iterations, ours converges in 35 (to
    0.82e-4). The notes do not account for the 2 extra iterations: law 1's boundary rule
    (reading 6) does not (`repeat` gives 36), the start on the reference (readings 2 and 7)
    is the remaining unprinted choice. Both J values are the first below the stop tolerance,
    so J itself is held only to that; the count to within 2."""
    run = runs["ex2a_law1a"]
    s = run["summary"]
    assert s["stop_reason"] == "converged" and J(run) < 1.0
    assert run["paper"]["iterations"] <= s["iterations"] <= run["paper"]["iterations"] + 2


@pytest.mark.parametrize("name", ["ex2a_undamped", "ex2a_undamped_law1a"])
def test_2a_undamped_is_forced_into_a_singular_configuration_in_a_few_updates(runs, name):
    """The paper: without damping the arm is "forced into singular configurations"; ours
    stops as `singular` (w < 15 % of w(q0)) after one or two updates."""
    s = runs[name]["summary"]
    assert s["stop_reason"] == "singular" and 1 <= s["iterations"] <= 3


def test_2b_manipulability_rises_by_the_printed_factor(runs) -> None:
    """Reading 8: the printed 1.66 -> 2.10 is the time average of w. Its start, 1.66, is w
    after learning with law 2.b, whose gain the paper does not print (reading 7; we use
    Lp = Lv = 10), so both ends are held to 1 %, and ours lie below; the rise, 2.10 / 1.66,
    does not depend on where it starts and matches within the printed digits."""
    s, paper = runs["ex2b_manipulability"]["summary"], runs["ex2b_manipulability"]["paper"]
    before, after = s["manipulability_before"], s["manipulability_after"]
    p_before, p_after = paper["manipulability_before"], paper["manipulability_after"]
    assert 0.99 * p_before < before < p_before and 0.99 * p_after < after < p_after
    low = (p_after - half_digit(p_after)) / (p_before + half_digit(p_before))
    high = (p_after + half_digit(p_after)) / (p_before - half_digit(p_before))
    assert low < after / before < high
    assert s["stop_reason"] == "converged"


# ---- the alternative readings (configs/paper/readings/) ----------------------------------

def test_the_printed_10_kg_mass_is_far_from_the_papers_rows(runs) -> None:
    """Reading 1: with the printed m = 10 kg, ||I - L Phi|| is 0.966-0.991 instead of the
    printed 0.83-0.96, and the rows are far off: feedback only J is more than 5 times the
    printed 198e-4, law 2.b does not reach 1e-4 in 50 iterations (the paper: 27), and no
    row matches to the printed digits."""
    assert J(runs["ex1b_feedback_only_m10"]) > 5 * 198.0
    law2b = runs["ex1b_law2b_m10"]["summary"]
    assert law2b["stop_reason"] == "max_iterations" and law2b["best_J"] > TOLERANCE
    for name, run in runs.items():
        paper = run["paper"]
        if name.endswith("_m10") and paper["J_over_1e4"] is not None and J(run) == J(run):
            assert (abs(J(run) - paper["J_over_1e4"]) > half_digit(paper["J_over_1e4"])
                    or run["summary"]["iterations"] != paper["iterations"]), name


@pytest.mark.parametrize("name", ["ex1a_law1a_m10", "ex1b_law1a_m10",
                                  "ex1b_law1a_const_inertia_m10", "ex1b_law1a_law2b_m10"])
def test_the_10_kg_arm_still_learns_with_law_1(runs, name):
    """Reading 1: law 1 uses the model's own M(q), so the heavier arm still converges; only
    its numbers differ from the printed ones (tested above)."""
    assert runs[name]["summary"]["stop_reason"] == "converged"


@pytest.mark.parametrize("name", ["ex1b_law2a_m10", "ex1b_law2c_m10", "ex1c_step_law2b_m10"])
def test_the_10_kg_arm_keeps_the_qualitative_outcome_of_2a_2c_and_the_step(runs, name):
    """Reading 1: 2.a still diverges, 2.c still barely moves J, the step still stops for no
    improvement above 1e-4."""
    s = runs[name]["summary"]
    want = {"ex1b_law2a_m10": "diverged", "ex1b_law2c_m10": "max_iterations",
            "ex1c_step_law2b_m10": "no_improvement"}[name]
    assert s["stop_reason"] == want
    if name == "ex1b_law2c_m10":
        assert s["J"][-1] > 0.99 * s["J"][0]
    if name == "ex1c_step_law2b_m10":
        assert s["best_J"] > TOLERANCE


def test_started_at_rest_law_1a_cannot_converge_and_law_2b_still_does(runs) -> None:
    """Reading 2: the printed x0 starts at rest, so e0 != 0 and law 1, whose derivation
    needs e0 = 0, cannot converge (J grows above its start); law 2.b converges, in more
    iterations than the printed 27."""
    at_rest = runs["ex1b_law1a_at_rest"]["summary"]
    assert at_rest["stop_reason"] == "max_iterations" and at_rest["J"][-1] > at_rest["J"][0]
    law2b = runs["ex1b_law2b_at_rest"]["summary"]
    assert law2b["stop_reason"] == "converged" and law2b["iterations"] > 27


DIFFERENT = ["ex1b_feedback_only", "ex1b_law1a", "ex1b_law1a_const_inertia", "ex1b_law2a",
             "ex1b_law2c", "ex1b_law1a_law2b", "ex1c_step_law2b", "ex2a_law1a",
             "ex2a_undamped", "ex2a_undamped_law1a", "ex2b_manipulability",
             "ex1b_feedback_only_m10", "ex1b_law2b_m10", "ex1a_law1a_m10", "ex1b_law1a_m10",
             "ex1b_law1a_const_inertia_m10", "ex1b_law1a_law2b_m10", "ex1b_law2a_m10",
             "ex1b_law2c_m10", "ex1c_step_law2b_m10", "ex1b_law1a_at_rest",
             "ex1b_law2b_at_rest"]
