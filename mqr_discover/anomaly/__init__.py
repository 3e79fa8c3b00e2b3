"""Anomaly prediction: a random forest learns which rollers go against the field and
reproduces the paper's Fig. 4, and the paper's statements are checked against the campaign.

Modules, in the shape of every stage: ``_settings`` (:class:`AnomalySettings`, the verdict
:class:`Tolerances`), ``_run`` (:func:`train_anomaly_model`), ``_result`` (:class:`AnomalyFit`),
``_report`` (text and JSON), ``_figure`` (Fig. 4); and the stage's own: ``_model`` (the
estimator and its threshold), ``_eval`` (split, metrics, importance, partial dependence),
``_predict`` (the loaded model), ``_io`` and ``_safety`` (the model file), ``_paper`` (the
paper's figures), ``_numbers``, ``_verdicts`` and ``_comparison`` (the paper comparison).
The features are :mod:`mqr_discover.features`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ._comparison import ClassifierOutputs, Comparison, StatementResult, across_models, compare
    from ._model import AnomalyForest, with_threshold, youden_threshold
    from ._paper import PaperReported, load_paper_reported
    from ._predict import AnomalyModel, load_anomaly_model, predict_anomaly
    from ._result import AnomalyFit
    from ._run import train_anomaly_model
    from ._settings import AnomalySettings, Tolerances
    from ._verdicts import STATUSES, Part, Verdict

# The stage's public names, imported on first access: the command line reads the settings
# (``_settings``) without loading scikit-learn.
_LAZY = {
    "ClassifierOutputs": "._comparison",
    "Comparison": "._comparison",
    "StatementResult": "._comparison",
    "across_models": "._comparison",
    "compare": "._comparison",
    "AnomalyForest": "._model",
    "with_threshold": "._model",
    "youden_threshold": "._model",
    "PaperReported": "._paper",
    "load_paper_reported": "._paper",
    "AnomalyModel": "._predict",
    "load_anomaly_model": "._predict",
    "predict_anomaly": "._predict",
    "AnomalyFit": "._result",
    "train_anomaly_model": "._run",
    "AnomalySettings": "._settings",
    "Tolerances": "._settings",
    "STATUSES": "._verdicts",
    "Part": "._verdicts",
    "Verdict": "._verdicts",
}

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


def __dir__() -> list[str]:
    return list(__all__)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
