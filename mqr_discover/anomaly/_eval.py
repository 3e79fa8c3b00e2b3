"""Evaluation of the anomaly classifier: split, metrics, importances, partial dependence."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from sklearn.inspection import partial_dependence, permutation_importance
from sklearn.metrics import (
    average_precision_score,
    balanced_accuracy_score,
    precision_score,
    recall_score,
    roc_auc_score,
)
from sklearn.model_selection import FixedThresholdClassifier, train_test_split

from reference_model import InputError

from ..features import NEGATIVE, POSITIVE, STRAIGHT
from ._model import THRESHOLD_RULE, AnomalyForest
from ._settings import AnomalySettings


def check_labels(rollers: pd.DataFrame, min_per_class: int) -> None:
    """Raise InputError unless labels are known and both classes have ``min_per_class`` rows."""
    labels = rollers["label"].astype(str)
    unknown = sorted(set(labels) - {POSITIVE, NEGATIVE, STRAIGHT})
    if unknown:
        raise InputError(f"unknown label(s) in rollers.parquet: {', '.join(unknown)}")
    for name in (POSITIVE, NEGATIVE):
        n = int((labels == name).sum())
        if n < min_per_class:
            raise InputError(
                f"the dataset has {n} {name} roller(s); training needs at least {min_per_class} "
                "(generate a larger campaign, e.g. --preset paper)"
            )


def stratified_split(
    rollers: pd.DataFrame, test_fraction: float, seed: int
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Positions of the training and held-out rollers.

    Stratified by label (all three, so straight rollers are split too and can be reported)
    crossed with frequency and field; a roller alone in its stratum (the one anomalous roller
    of a frequency) joins the largest stratum of its label, or the largest of all if its label
    has no other.
    """
    labels = rollers["label"].astype(str).to_numpy()
    strata = pd.Series(
        labels
        + "|"
        + rollers["frequency_hz"].map("{:.6g}".format).to_numpy()
        + "|"
        + rollers["field_mT"].map("{:.6g}".format).to_numpy()
    )
    counts = strata.value_counts()
    for i in np.flatnonzero((strata.map(counts) < 2).to_numpy()):
        same = counts[counts.index.str.startswith(labels[i] + "|") & (counts >= 2)]
        strata.iloc[i] = same.idxmax() if len(same) else counts.idxmax()
    positions = np.arange(len(rollers))
    train, test = train_test_split(
        positions, test_size=test_fraction, stratify=strata.to_numpy(), random_state=seed
    )
    return np.sort(train), np.sort(test)


def binary_metrics(
    decision: FixedThresholdClassifier,
    X: pd.DataFrame,
    y: NDArray[np.int_],
    oob_balanced_accuracy: float,
) -> dict[str, Any]:
    """Rare-class metrics on held-out rows (``y`` 1 = anomalous), of the forest's probabilities
    and of the thresholded decision."""
    p = decision.predict_proba(X)[:, 1]
    pred = decision.predict(X).astype(int)
    return {
        "roc_auc": float(roc_auc_score(y, p)),
        "average_precision": float(average_precision_score(y, p)),
        "balanced_accuracy": float(balanced_accuracy_score(y, pred)),
        "precision_at_threshold": float(precision_score(y, pred, zero_division=0)),
        "recall_at_threshold": float(recall_score(y, pred, zero_division=0)),
        "prevalence": float(np.mean(y)),
        "mean_p_anomalous": float(np.mean(p)),
        "threshold": {"value": float(decision.threshold), "rule": THRESHOLD_RULE},
        "oob_balanced_accuracy": oob_balanced_accuracy,
    }


def held_out_importance(
    estimator: AnomalyForest,
    X: pd.DataFrame,
    y: NDArray[np.int_],
    settings: AnomalySettings,
    seed: int,
) -> dict[str, dict[str, float]]:
    """Permutation importance on the held-out set, with each feature's share of the largest.

    Returns
    -------
    dict
        ``{feature: {"mean", "std", "relative_to_largest"}}``, largest first; ``mean`` is the
        drop of ``settings.permutation_scoring`` when the feature is shuffled.
    """
    result = permutation_importance(
        estimator,
        X,
        y,
        scoring=settings.permutation_scoring,
        n_repeats=settings.permutation_repeats,
        random_state=seed,
        n_jobs=1,  # the forest's predict_proba is already parallel
    )
    means = np.asarray(result.importances_mean)
    largest = float(means.max()) if means.max() > 0 else 1.0
    order = np.argsort(-means, kind="stable")
    return {
        X.columns[i]: {
            "mean": float(means[i]),
            "std": float(result.importances_std[i]),
            "relative_to_largest": float(means[i] / largest),
        }
        for i in order
    }


@dataclass(frozen=True)
class PartialDependence:
    """Partial dependence of the classifier's anomalous probability.

    Attributes
    ----------
    one_d : dict
        ``{feature: (grid, p)}``, p the mean predicted probability with the feature set to each
        grid value (a rate, 0–1).
    two_d : tuple
        ``(azimuth_grid_deg, elevation_grid_deg, p)`` with ``p[i, j]`` at azimuth i, elevation j
        (empty arrays for a model without those features).
    n_rows : int
        Held-out rows averaged over.
    """

    one_d: dict[str, tuple[NDArray[np.float64], NDArray[np.float64]]]
    two_d: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]
    n_rows: int


def pd_reference_rows(y: NDArray[np.int_], n: int, seed: int) -> NDArray[np.intp]:
    """Positions of ``n`` held-out rows, stratified by label, over which partial dependence is
    averaged (stratified so that the subsample's anomalous fraction is the held-out one: PD
    levels then match the simulated rates rather than the luck of the draw)."""
    positions = np.arange(len(y))
    if n >= len(y):
        return positions
    chosen, _ = train_test_split(positions, train_size=n, stratify=y, random_state=seed)
    return np.sort(chosen)


def pd_grids(
    X_train: pd.DataFrame, settings: AnomalySettings, orientation: str = "sphere"
) -> dict[str, NDArray[np.float64]]:
    """Grid of each feature: the campaign frequencies; elevation spaced as the campaign drew it
    (``orientation`` ``sphere``: uniform in sin, ``angles``: uniform in angle), so that an
    unweighted mean over the grid is a mean over the campaign's orientations; the others evenly
    over their range."""
    grids: dict[str, NDArray[np.float64]] = {}
    for name in X_train.columns:
        col = X_train[name].to_numpy()
        uniq = np.unique(col)
        if name in ("frequency_hz", "field_mT") and len(uniq) <= 40:
            grids[name] = uniq.astype(np.float64)
        elif name == "m0_elevation_deg" and orientation == "angles":
            grids[name] = np.linspace(-90.0, 90.0, settings.pd_grid)
        elif name == "m0_elevation_deg":
            grids[name] = np.degrees(np.arcsin(np.linspace(-1.0, 1.0, settings.pd_grid)))
        else:
            grids[name] = np.linspace(col.min(), col.max(), settings.pd_grid)
    return grids


def partial_dependences(
    estimator: AnomalyForest,
    X_ref: pd.DataFrame,
    grids: dict[str, NDArray[np.float64]],
    settings: AnomalySettings,
) -> PartialDependence:
    """One-dimensional partial dependence of every feature and the azimuth x elevation map,
    with :func:`sklearn.inspection.partial_dependence` (brute force over ``X_ref``)."""
    one_d = {}
    for name in X_ref.columns:
        res = partial_dependence(
            estimator,
            X_ref,
            [name],
            custom_values={name: grids[name]},
            response_method="predict_proba",
            method="brute",
            kind="average",
        )
        one_d[name] = (np.asarray(res["grid_values"][0]), np.asarray(res["average"][0]))
    if not {"m0_azimuth_deg", "m0_elevation_deg"} <= set(X_ref.columns):
        empty = np.empty(0)
        return PartialDependence(
            one_d=one_d, two_d=(empty, empty, np.empty((0, 0))), n_rows=len(X_ref)
        )
    k = settings.pd_grid_2d
    az = np.linspace(-180.0, 180.0, k)
    el = np.linspace(-90.0, 90.0, k)
    res = partial_dependence(
        estimator,
        X_ref,
        ["m0_azimuth_deg", "m0_elevation_deg"],
        custom_values={"m0_azimuth_deg": az, "m0_elevation_deg": el},
        response_method="predict_proba",
        method="brute",
        kind="average",
    )
    return PartialDependence(
        one_d=one_d,
        two_d=(
            np.asarray(res["grid_values"][0]),
            np.asarray(res["grid_values"][1]),
            res["average"][0],
        ),
        n_rows=len(X_ref),
    )


def pd_summary(pd_result: PartialDependence) -> dict[str, Any]:
    """What ``metrics.json`` records of the partial dependence (rates in percent)."""
    out: dict[str, Any] = {"n_rows_averaged": pd_result.n_rows}
    for name, (grid, p) in pd_result.one_d.items():
        i = int(np.argmax(p))
        out[name] = {
            "grid": [float(g) for g in grid],
            "p_anomalous_pct": [float(100 * v) for v in p],
            "argmax": float(grid[i]),
            "max_pct": float(100 * p[i]),
        }
    return out
