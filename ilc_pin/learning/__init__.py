"""Learning laws and operators: u_ff^{i+1} = u_ff^i + sum of updates computed from trial i."""

from .base import LearnerModel, Update
from .laws import Law, Law1, Law2, LawUpdate
from .linearization import Linearization, Linearizer
from .norm_optimal import NormOptimal
from .operators import ConstantGain, Operator, Pseudoinverse, SteepestDescent
from .qfilter import QFilter

__all__ = [
    "ConstantGain", "Law", "Law1", "Law2", "LawUpdate", "LearnerModel", "Linearization",
    "Linearizer", "NormOptimal", "Operator", "Pseudoinverse", "QFilter", "SteepestDescent",
    "Update",
]
