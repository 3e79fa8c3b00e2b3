"""Training design and evaluation of the anomaly classifier: split, metrics, importances, PD."""

from __future__ import annotations

from dataclasses import asdict, dataclass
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
from sklearn.model_selection import train_test_split

from ._features import FEATURE_SETS, NEGATIVE, POSITIVE, STRAIGHT
from ._model import THRESHOLD_RULE, AnomalyClassifier


@dataclass(frozen=True)
class AnomalySettings:
    """Settings of ``predict-anomaly`` training and evaluation.

    Attributes
    ----------
    test_fraction : float
        Fraction of the rollers held out for evaluation, stratified by label and frequency.
    n_estimators : int
        Trees in the forest.
    max_samples : float
        Fraction of training rows bootstrapped per tree.
    min_samples_leaf : int
        Minimum rows per leaf.
    max_features : float
        Fraction of the features tried at each split.
    n_jobs : int
        Parallel jobs (-1: all cores).
    permutation_repeats : int
        Shuffles per feature for the permutation importance on the held-out set.
    permutation_scoring : str
        Score whose drop measures importance (``average_precision``: a rare-class metric).
    pd_rows : int
        Held-out rows over which partial dependence is averaged (a seeded subsample).
    pd_grid : int
        Grid points per continuous feature (the frequency grid is the campaign's frequencies).
    pd_grid_2d : int
        Grid points per axis of the azimuth x elevation partial dependence.
    min_per_class : int
        Fewest anomalous (and regular) rollers to train on.
    features : str
        ``raw`` (the six features of Fig. 4) or ``groups`` (the three dimensionless groups).
    """

    test_fraction: float = 0.2
    n_estimators: int = 160
    max_samples: float = 0.5
    min_samples_leaf: int = 5
    max_features: float = 0.5
    n_jobs: int = -1
    permutation_repeats: int = 5
    permutation_scoring: str = "average_precision"
    pd_rows: int = 4000
    pd_grid: int = 25
    pd_grid_2d: int = 11
    min_per_class: int = 10
    features: str = "raw"

    def __post_init__(self) -> None:
        if self.features not in FEATURE_SETS:
            raise ValueError(f"features must be one of {', '.join(FEATURE_SETS)}")
        if not 0.0 < self.test_fraction < 1.0:
            raise ValueError("test_fraction must be in (0, 1)")
        if self.n_estimators < 1 or self.min_samples_leaf < 1 or self.permutation_repeats < 1:
            raise ValueError("n_estimators, min_samples_leaf, permutation_repeats must be >= 1")

    def estimator(self, seed: int) -> AnomalyClassifier:
        """The unfitted classifier these settings describe."""
        return AnomalyClassifier(
            n_estimators=self.n_estimators,
            max_samples=self.max_samples,
            min_samples_leaf=self.min_samples_leaf,
            max_features=self.max_features,
            n_jobs=self.n_jobs,
            random_state=seed,
        )

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return asdict(self)


def check_labels(rollers: pd.DataFrame, min_per_class: int) -> None:
    """Raise ValueError unless labels are known and both classes have ``min_per_class`` rows."""
    labels = rollers["label"].astype(str)
    unknown = sorted(set(labels) - {POSITIVE, NEGATIVE, STRAIGHT})
    if unknown:
        raise ValueError(f"unknown label(s) in rollers.parquet: {', '.join(unknown)}")
    for name in (POSITIVE, NEGATIVE):
        n = int((labels == name).sum())
        if n < min_per_class:
            raise ValueError(
                f"the dataset has {n} {name} roller(s); training needs at least {min_per_class} "
                "(generate a larger campaign, e.g. --preset paper)"
            )


def stratified_split(
    rollers: pd.DataFrame, test_fraction: float, seed: int
) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Positions of the training and held-out rollers.

    Stratified by label (all three, so straight rollers are split too and can be reported)
    crossed with frequency and field; strata with fewer than two rollers fall back to the label
    alone.
    """
    labels = rollers["label"].astype(str).to_numpy()
    strata = pd.Series(
        labels
        + "|"
        + rollers["frequency_hz"].map("{:.6g}".format).to_numpy()
        + "|"
        + rollers["field_mT"].map("{:.6g}".format).to_numpy()
    )
    small = strata.map(strata.value_counts()) < 2
    strata[small] = labels[small.to_numpy()]
    positions = np.arange(len(rollers))
    train, test = train_test_split(
        positions, test_size=test_fraction, stratify=strata.to_numpy(), random_state=seed
    )
    return np.sort(train), np.sort(test)


def binary_metrics(
    estimator: AnomalyClassifier, X: pd.DataFrame, y: NDArray[np.int_]
) -> dict[str, Any]:
    """Rare-class metrics on held-out rows (``y`` 1 = anomalous)."""
    p = estimator.predict_proba(X)[:, 1]
    pred = (p >= estimator.threshold_).astype(int)
    return {
        "roc_auc": float(roc_auc_score(y, p)),
        "average_precision": float(average_precision_score(y, p)),
        "balanced_accuracy": float(balanced_accuracy_score(y, pred)),
        "precision_at_threshold": float(precision_score(y, pred, zero_division=0)),
        "recall_at_threshold": float(recall_score(y, pred, zero_division=0)),
        "prevalence": float(np.mean(y)),
        "mean_p_anomalous": float(np.mean(p)),
        "threshold": {"value": estimator.threshold_, "rule": THRESHOLD_RULE},
        "oob_balanced_accuracy": estimator.oob_balanced_accuracy_,
    }


def held_out_importance(
    estimator: AnomalyClassifier,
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


def pd_grids(X_train: pd.DataFrame, settings: AnomalySettings) -> dict[str, NDArray[np.float64]]:
    """Grid of each feature: the campaign frequencies; elevation uniform in sin (so an
    unweighted mean over it is a mean over the sphere); the others evenly over their range."""
    grids: dict[str, NDArray[np.float64]] = {}
    for name in X_train.columns:
        col = X_train[name].to_numpy()
        uniq = np.unique(col)
        if name in ("frequency_hz", "field_mT") and len(uniq) <= 40:
            grids[name] = uniq.astype(np.float64)
        elif name == "m0_elevation_deg":
            grids[name] = np.degrees(np.arcsin(np.linspace(-1.0, 1.0, settings.pd_grid)))
        else:
            grids[name] = np.linspace(col.min(), col.max(), settings.pd_grid)
    return grids


def partial_dependences(
    estimator: AnomalyClassifier,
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
