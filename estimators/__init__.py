"""NEKF, MNEKF and baseline multiple-model estimators for the two-mass drive (numpy, and the
native C kernel of :mod:`estimators.native`).

Symbols follow Wróbel, Śleszycki and Majdański, *Multi-Layer Nonlinear Extended Kalman
Filters for Two-Mass Drive System Parameters Identification*, Energies 2026, 19, 28:
state ``[w1, w2, ms, mL, 1/T2]``, input ``me``, measurement ``w1``, per unit; with the
shaft identified too (``FilterConfig(identify=("T2", "Tc"))``) ``[w1, w2, ms, mL, 1/T2, psi]``,
and with the motor's T1 (``identify=("T1", "T2", ...)``) ``1/T1`` last.
"""

from .bank import FilterBank
from .changes import REOPENED, STOPPED, Change, ChangeDetection, Reopening, chains, last_sample_flag
from .base import MultipleModelEstimator, Reset, sample_at
from .baselines import IMM, MMAE
from .config import FilterConfig, initial_states
from .errors import EstimatorConfigError, FilterDivergedError
from .input_search import InputSearch
from .load_steps import LoadSteps
from .mnekf import MNEKF, LostMembers, SecondLayer
from .nekf import NEKF
from .noise import measurement_noise_variance
from .opening import WalkOpening
from .reporting import ESTIMATE_FIELDS, MEMBER_FIELDS, Reporting, estimate_fields, fused_T2_std, member_fields
from .results import ESTIMATE_PARTS, Estimate, Trajectory
from .shaft_check import ShaftCheck
from .two_mass_model import DISCRETISATIONS, TwoMassModel

__all__ = [
    "Change",
    "ChangeDetection",
    "DISCRETISATIONS",
    "ESTIMATE_FIELDS",
    "ESTIMATE_PARTS",
    "Estimate",
    "EstimatorConfigError",
    "FilterBank",
    "FilterConfig",
    "FilterDivergedError",
    "IMM",
    "InputSearch",
    "LoadSteps",
    "MEMBER_FIELDS",
    "MMAE",
    "MNEKF",
    "MultipleModelEstimator",
    "NEKF",
    "REOPENED",
    "Reopening",
    "Reporting",
    "Reset",
    "STOPPED",
    "LostMembers",
    "WalkOpening",
    "SecondLayer",
    "ShaftCheck",
    "Trajectory",
    "TwoMassModel",
    "chains",
    "estimate_fields",
    "fused_T2_std",
    "initial_states",
    "last_sample_flag",
    "measurement_noise_variance",
    "member_fields",
    "sample_at",
]
