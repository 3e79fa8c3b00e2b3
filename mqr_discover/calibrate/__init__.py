"""Calibration of the model's unknown parameters (the three mobilities; optionally the field) to
observed label statistics, with a binomial likelihood, and the combinations the data leave open.
"""

from ._check import CONVERGENCE_TOLERANCE, CheckResult, RowCheck, check
from ._objective import PARAMETER_NAMES, CRNObjective, Evaluation, ParameterSpace
from ._profile import PROFILE_THRESHOLD, Direction, Profile
from ._report import CalibrationRecord, format_summary, load_calibration, result_json
from ._run import (
    MOBILITY_BOUNDS,
    CalibrationResult,
    CalibrationSettings,
    calibrate,
    run_calibration,
)
from ._target import PAPER_TARGET, STATISTICS, Target, TargetGroup, TargetRow, read_target

__all__ = [
    "CONVERGENCE_TOLERANCE",
    "MOBILITY_BOUNDS",
    "PAPER_TARGET",
    "PARAMETER_NAMES",
    "PROFILE_THRESHOLD",
    "STATISTICS",
    "CRNObjective",
    "CalibrationRecord",
    "CalibrationResult",
    "CalibrationSettings",
    "CheckResult",
    "Direction",
    "Evaluation",
    "ParameterSpace",
    "Profile",
    "RowCheck",
    "Target",
    "TargetGroup",
    "TargetRow",
    "calibrate",
    "check",
    "format_summary",
    "load_calibration",
    "read_target",
    "result_json",
    "run_calibration",
]
