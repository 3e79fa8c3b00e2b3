"""Type stub of :mod:`mqr_discover.anomaly`: its public names, loaded lazily (SPEC 1)."""

from ._comparison import ClassifierOutputs, Comparison, StatementResult, across_models, compare
from ._model import AnomalyForest, with_threshold, youden_threshold
from ._paper import PaperReported, load_paper_reported
from ._predict import AnomalyModel, load_anomaly_model, predict_anomaly
from ._result import AnomalyFit
from ._run import train_anomaly_model
from ._settings import AnomalySettings, Tolerances
from ._verdicts import STATUSES, Part, Verdict

__all__ = [
    "STATUSES",
    "AnomalyFit",
    "AnomalyForest",
    "AnomalyModel",
    "AnomalySettings",
    "ClassifierOutputs",
    "Comparison",
    "PaperReported",
    "Part",
    "StatementResult",
    "Tolerances",
    "Verdict",
    "across_models",
    "compare",
    "load_anomaly_model",
    "load_paper_reported",
    "predict_anomaly",
    "train_anomaly_model",
    "with_threshold",
    "youden_threshold",
]
