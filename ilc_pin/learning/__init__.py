"""Learning laws and operators: u_ff^{i+1} = u_ff^i + sum of updates computed from trial i."""

from ilc_pin.learning.base import LearnerModel, Update
from ilc_pin.learning.laws import Law, Law1, Law2, LawUpdate
from ilc_pin.learning.linearization import Linearization, Linearizer
from ilc_pin.learning.norm_optimal import NormOptimal
from ilc_pin.learning.operators import ConstantGain, Operator, Pseudoinverse, SteepestDescent
from ilc_pin.learning.qfilter import QFilter

__all__ = [
    "ConstantGain", "Law", "Law1", "Law2", "LawUpdate", "LearnerModel", "Linearization",
    "Linearizer", "NormOptimal", "Operator", "Pseudoinverse", "QFilter", "SteepestDescent",
    "Update",
]
