"""The learner's own model run as a trial source: what the learner predicts a trial to be.

The learner's robot (or the kinematic model), its feedback or servo model, input gain,
RK4 sub-steps and input limit, on the experiment's time grid, reference and start state,
under ideal conditions. The safety gate predicts every command with it (`safety.py`);
norm-optimal ILC with `linearize: prediction` linearizes once along its prediction of the
first trial (`norm_optimal.py`).
"""

from __future__ import annotations

import numpy as np

from ilc_pin.sim.plant import KinematicPlant, TorquePlant
from ilc_pin.sim.rollout import TrialRunner
from ilc_pin.learning.base import LearnerModel


def model_runner(learner: LearnerModel, runner: TrialRunner,
                 state_limit: float) -> TrialRunner:
    """A TrialRunner of the learner's model on `runner`'s grid t, reference r and start
    state (q0, v0); state_limit: |q|, |v| above it count as divergence."""
    nv = learner.nv
    plant = (KinematicPlant(nv, learner.dt, np.zeros(nv)) if learner.robot is None
             else TorquePlant(learner.robot, learner.dt, learner.substeps))
    return TrialRunner(plant, learner.output, learner.feedback, runner.t, runner.r,
                       runner.q0, runner.v0, learner.u_limit, state_limit, None,
                       input_gain=learner.input_gain)
