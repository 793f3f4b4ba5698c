#!/usr/bin/env bash
# Mutation test of the safety gate: mutmut mutates the gate's module (every operator,
# constant, comparison and call it can change, one at a time) and runs its unit tests
# (tests/test_safety.py) against each mutant. A surviving mutant is a change to the gate
# that no test notices. Runs on a copy of the repository in a temporary folder, so the
# working tree stays clean.
#
#   scripts/mutation_safety.sh            # the score and the surviving mutants
#   PYTHON=.venv/bin/python scripts/mutation_safety.sh
#   KEEP=1 scripts/mutation_safety.sh     # keep the copy (prints its path; `mutmut show NAME`)
#
# Last result: 613 mutants, 592 killed, 2 timeouts (the halving loop made endless: caught),
# 19 survivors, all equivalent:
# - np.asarray / np.array with dtype float -> None or no dtype (_per_joint, the model's
#   gravity, effort's copy of trial.u, start_error's q(0)), np.zeros(.., int) -> float
#   for the rate-limited counts: every input is already a float array; counts print as int;
# - model.run(0, ..) -> run(1 or None, ..) in predict: the index only labels the model
#   trial; the learner's model runs without conditions, so nothing depends on it;
# - float("nan") -> float("NAN"): the same value;
# - the first `out += ` -> `out = ` in check: out is empty before it;
# - q > q_max -> q >= q_max where the position limit is chosen: at q == q_max the excess
#   is 0, never the reported sample of a violation;
# - np.zeros(3) -> np.zeros(4) for a kinematic model's gravity: unused (add_gravity is
#   False for a kinematic model before the gravity is looked at).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
python=${PYTHON:-python}
module=ilc_pin/session/safety.py
[ -f "$root/$module" ] || module=ilc_pin/safety.py
work=$(mktemp -d)
if [ -z "${KEEP:-}" ]; then trap 'rm -rf "$work"' EXIT; fi
cp -r "$root/ilc_pin" "$root/tests" "$root/robots" "$root/configs" "$root/pyproject.toml" "$work/"
cat > "$work/setup.cfg" <<CFG
[mutmut]
source_paths = ilc_pin
only_mutate = $module
also_copy =
    robots
    configs
pytest_add_cli_args_test_selection = tests/test_safety.py
pytest_add_cli_args = -p no:cacheprovider
CFG
cd "$work"
unset PYTHONPATH  # the mutated copy, not a working tree, must be imported
"$python" -m mutmut run --max-children "${JOBS:-2}" || true
"$python" -m mutmut results --all true
[ -n "${KEEP:-}" ] && echo "kept: $work"
exit 0
