"""Anomaly prediction: a random forest learns which rollers go against the field and
reproduces the paper's Fig. 4.

Modules: ``_features`` (natural-unit features), ``_model`` (the estimator), ``_eval`` (split,
metrics, importance, partial dependence), ``_io`` (the skops model file), ``_fig4``,
``_paper`` (comparison with the paper), ``_train`` (training and evaluation), ``_predict``
(the loaded model and prediction).
"""

from ._eval import AnomalySettings
from ._model import AnomalyClassifier
from ._predict import AnomalyModel, load_anomaly_model, predict_anomaly
from ._train import AnomalyFit, train_anomaly_model

__all__ = [
    "AnomalyClassifier",
    "AnomalyFit",
    "AnomalyModel",
    "AnomalySettings",
    "load_anomaly_model",
    "predict_anomaly",
    "train_anomaly_model",
]
