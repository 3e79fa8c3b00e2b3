"""Type stub of :mod:`mqr_discover`: its public names, loaded lazily (SPEC 1)."""

from ._dataset import Dataset, DatasetWriter, format_counts, load_dataset, write_dataset
from ._inputs import read_initial_conditions, read_parameters
from ._io import InputError
from ._result import Result
from .anomaly import (
    AnomalyFit,
    AnomalyForest,
    AnomalyModel,
    AnomalySettings,
    compare,
    load_anomaly_model,
    load_paper_reported,
    predict_anomaly,
    train_anomaly_model,
)
from .calibration import (
    CalibrationResult,
    CalibrationSettings,
    calibrate,
    load_calibration,
    read_target,
)
from .campaign import PRESETS, GenerateSummary, Preset, generate, select_examples, simulate_campaign
from .explanation import ExplainResult, ExplainSettings, GroupRule, explain
from .features import (
    dimensionless_groups,
    feature_names,
    features_from_initial,
    features_from_rollers,
)
from .sindy import MQRSindy, SindyFit, SindySettings, fit_sindy, load_sindy
from .sweep import (
    SweepGrid,
    SweepResult,
    SweepSettings,
    read_grid,
    read_sweep_rollers,
    run_sweep,
)
from .tracks import (
    InferSettings,
    TracksCalibrationResult,
    TracksCalibrationSettings,
    TracksResult,
    TracksSettings,
    analyze_tracks,
    calibrate_from_tracks,
    simulate_tracks,
)

__version__: str

__all__ = [
    "PRESETS",
    "AnomalyFit",
    "AnomalyForest",
    "AnomalyModel",
    "AnomalySettings",
    "CalibrationResult",
    "CalibrationSettings",
    "Dataset",
    "DatasetWriter",
    "ExplainResult",
    "ExplainSettings",
    "GenerateSummary",
    "GroupRule",
    "InferSettings",
    "InputError",
    "MQRSindy",
    "Preset",
    "Result",
    "SindyFit",
    "SindySettings",
    "SweepGrid",
    "SweepResult",
    "SweepSettings",
    "TracksCalibrationResult",
    "TracksCalibrationSettings",
    "TracksResult",
    "TracksSettings",
    "__version__",
    "analyze_tracks",
    "calibrate",
    "calibrate_from_tracks",
    "compare",
    "dimensionless_groups",
    "explain",
    "feature_names",
    "features_from_initial",
    "features_from_rollers",
    "fit_sindy",
    "format_counts",
    "generate",
    "load_anomaly_model",
    "load_calibration",
    "load_dataset",
    "load_paper_reported",
    "load_sindy",
    "predict_anomaly",
    "read_grid",
    "read_initial_conditions",
    "read_parameters",
    "read_sweep_rollers",
    "read_target",
    "run_sweep",
    "select_examples",
    "simulate_campaign",
    "simulate_tracks",
    "train_anomaly_model",
    "write_dataset",
]
