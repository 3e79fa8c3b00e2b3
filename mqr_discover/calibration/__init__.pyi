"""Type stub of :mod:`mqr_discover.calibration`: its public names, loaded lazily."""

from ._check import CONVERGENCE_TOLERANCE, CheckResult, RowCheck, check
from ._objective import PARAMETER_NAMES, CRNObjective, Evaluation, ParameterSpace
from ._profile import PROFILE_THRESHOLD, Direction, Profile
from ._record import CalibrationRecord, load_calibration
from ._result import CALIBRATION_FILE, CalibrationResult
from ._run import calibrate, parameter_space, run_calibration
from ._settings import FIELD_BOUNDS_T, MOBILITY_BOUNDS, CalibrationSettings
from ._target import PAPER_TARGET, STATISTICS, Target, TargetGroup, TargetRow, read_target

__all__ = [
    "CALIBRATION_FILE",
    "CONVERGENCE_TOLERANCE",
    "FIELD_BOUNDS_T",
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
    "load_calibration",
    "parameter_space",
    "read_target",
    "run_calibration",
]
