"""Models on raw features and on the groups, trained at one field and scored on others."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from sklearn.ensemble import HistGradientBoostingClassifier
from sklearn.metrics import average_precision_score, roc_auc_score
from threadpoolctl import threadpool_limits

from ..anomaly._model import AnomalyForest
from ..anomaly._settings import AnomalySettings
from ..features import FEATURES, GROUP_FEATURES, features_from_rollers
from ._rule import GroupRule

RAW = [f.name for f in FEATURES]
GROUPS = [f.name for f in GROUP_FEATURES]


@dataclass(frozen=True)
class EvaluationSet:
    """Rollers a model is scored on.

    Attributes
    ----------
    name : str
        ``held-out`` (the training field's held-out split) or ``<dataset> at <B0> mT``.
    field_mT : float
        B0 [mT] of its rollers.
    positions : ndarray of int
        Rows of the explain table.
    """

    name: str
    field_mT: float
    positions: NDArray[np.intp]


@dataclass(frozen=True)
class ModelSpec:
    """One model of the comparison: ``kind`` ``forest`` | ``boosting`` | ``rule`` on
    ``features`` ``raw`` | ``groups``."""

    kind: str
    features: str

    @property
    def name(self) -> str:
        """e.g. ``forest (groups)``."""
        return f"{self.kind} ({self.features})"


MODELS = (
    ModelSpec("forest", "raw"),
    ModelSpec("forest", "groups"),
    ModelSpec("boosting", "raw"),
    ModelSpec("boosting", "groups"),
    ModelSpec("rule", "groups"),
)


def _estimator(spec: ModelSpec, forest: AnomalySettings, rule: GroupRule, seed: int) -> object:
    if spec.kind == "forest":
        return AnomalyForest(**forest.forest_parameters(), random_state=seed)
    if spec.kind == "boosting":
        return HistGradientBoostingClassifier(random_state=seed)
    return rule


def score_models(
    table: pd.DataFrame,
    train: NDArray[np.intp],
    sets: Sequence[EvaluationSet],
    *,
    forest: AnomalySettings,
    rule: GroupRule,
    seed: int,
    boosting_threads: int = 1,
) -> tuple[pd.DataFrame, dict[str, object]]:
    """Fit every model of ``MODELS`` on ``train`` rows and score it on every set.

    Parameters
    ----------
    table : DataFrame
        Non-straight rollers with the raw columns, the groups and ``anomalous``.
    train : ndarray of int
        Training rows (one field).
    sets : sequence of EvaluationSet
    forest : AnomalySettings
        Settings of the random forest (that of ``predict-anomaly``).
    rule : GroupRule
        The unfitted short rule.
    seed : int
    boosting_threads : int
        OpenMP threads of gradient boosting while it fits and predicts.

    Returns
    -------
    scores : DataFrame
        One row per (model, set): ``model, kind, features, evaluation, field_mT, n,
        n_anomalous, roc_auc, average_precision, fit_s``.
    fitted : dict
        Model name -> fitted estimator.
    """
    X = {
        "raw": features_from_rollers(table, RAW),
        "groups": table[GROUPS].astype(float),
    }
    y = table["anomalous"].to_numpy().astype(int)
    rows: list[dict[str, object]] = []
    fitted: dict[str, object] = {}
    for spec in MODELS:
        limit = boosting_threads if spec.kind == "boosting" else None
        with threadpool_limits(limit, user_api="openmp"):
            rows.extend(_fit_and_score(spec, X, y, train, sets, forest, rule, seed, fitted))
    return pd.DataFrame(rows), fitted


def _fit_and_score(
    spec: ModelSpec,
    X: dict[str, pd.DataFrame],
    y: NDArray[np.int_],
    train: NDArray[np.intp],
    sets: Sequence[EvaluationSet],
    forest: AnomalySettings,
    rule: GroupRule,
    seed: int,
    fitted: dict[str, object],
) -> list[dict[str, object]]:
    """Fit one model on the training rows and score it on every set (adds it to ``fitted``)."""
    t0 = time.perf_counter()
    est = _estimator(spec, forest, rule, seed)
    est.fit(X[spec.features].iloc[train], y[train])  # type: ignore[attr-defined]
    fit_s = time.perf_counter() - t0
    fitted[spec.name] = est
    rows: list[dict[str, object]] = []
    for s in sets:
        p = est.predict_proba(X[spec.features].iloc[s.positions])[:, 1]  # type: ignore[attr-defined]
        ys = y[s.positions]
        both = 0 < ys.sum() < len(ys)
        rows.append(
            {
                "model": spec.name,
                "kind": spec.kind,
                "features": spec.features,
                "evaluation": s.name,
                "field_mT": s.field_mT,
                "n": len(ys),
                "n_anomalous": int(ys.sum()),
                "roc_auc": float(roc_auc_score(ys, p)) if both else np.nan,
                "average_precision": float(average_precision_score(ys, p)) if both else np.nan,
                "fit_s": fit_s,
            }
        )
    return rows
