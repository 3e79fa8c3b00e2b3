"""Training the anomaly classifier: which rollers go against the field.

:func:`train_anomaly_model` trains a class-weighted random forest on a simulated campaign,
sets its decision threshold on out-of-bag training predictions and evaluates it on a stratified
held-out set; :meth:`AnomalyFit.save` writes ``model.skops``, ``metrics.json``, the paper's
Fig. 4 (simulation beside classifier) and the paper comparison.

Straight rollers (abs(mean turning angle) <= the dataset's label threshold) are neither regular
nor anomalous: they are kept out of the binary task, split like the others, and counted in
``metrics.json`` (with what the classifier says about the held-out ones).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from sklearn.model_selection import FixedThresholdClassifier

from reference_model import PAM2_PER_AM2, InputError

from .._dataset import Dataset, load_dataset
from ..features import NEGATIVE, POSITIVE, STRAIGHT, feature_names, features_from_rollers
from ._comparison import Comparison, compare
from ._eval import (
    PartialDependence,
    binary_metrics,
    check_labels,
    held_out_importance,
    partial_dependences,
    pd_grids,
    pd_reference_rows,
    pd_summary,
    stratified_split,
)
from ._model import AnomalyForest, with_threshold, youden_threshold
from ._paper import load_paper_reported
from ._predict import AnomalyModel
from ._result import AnomalyFit, campaign_sampling, model_name
from ._settings import AnomalySettings

__all__ = ["AnomalyFit", "train_anomaly_model"]


def train_anomaly_model(
    data: Dataset | str | os.PathLike[str],
    *,
    seed: int = 0,
    settings: AnomalySettings | None = None,
    compare_with: Sequence[Dataset | str | os.PathLike[str]] = (),
) -> AnomalyFit:
    """Train and evaluate the anomaly classifier on a simulated campaign.

    Parameters
    ----------
    data : Dataset or path
        A dataset (in memory, or the directory ``mqr-discover generate`` wrote).
    seed : int
        Seed of the split, the forest, the permutations and the partial-dependence subsample.
    settings : AnomalySettings, optional
        Forest and evaluation settings (default :class:`AnomalySettings()`).
    compare_with : sequence of Dataset or path
        Other campaigns (e.g. simulated with calibrated mobilities, or with another sampling)
        whose simulation the paper comparison sets beside this one's (for a model on the raw
        features).

    Returns
    -------
    AnomalyFit
        ``save(dir)`` writes ``model.skops``, ``metrics.json``, Fig. 4 and the comparison
        with the paper.

    Raises
    ------
    InputError
        For a missing or malformed dataset, or too few anomalous rollers to learn from.
    """
    settings = settings or AnomalySettings()
    t0 = time.perf_counter()
    dataset = data if isinstance(data, Dataset) else load_dataset(data)
    # read before the forest is trained: a bad one is refused at once
    compared = [d if isinstance(d, Dataset) else load_dataset(d) for d in compare_with]
    rollers = dataset.rollers.reset_index(drop=True)
    check_labels(rollers, settings.min_per_class)
    names = feature_names(rollers, settings.features)
    X_all = features_from_rollers(rollers, names, dataset.params)
    bad = ~np.isfinite(X_all.to_numpy()).all(axis=1)
    if bad.any():
        raise InputError(f"{dataset.name}: {bad.sum()} roller(s) with non-finite features")
    labels = rollers["label"].astype(str).to_numpy()
    train_pos, test_pos = stratified_split(rollers, settings.test_fraction, seed)
    binary = labels != STRAIGHT
    tr, te = train_pos[binary[train_pos]], test_pos[binary[test_pos]]
    y_all = (labels == POSITIVE).astype(int)
    timing = {"load_s": time.perf_counter() - t0}
    X_train, y_train = X_all.iloc[tr], y_all[tr]
    forest = AnomalyForest(**settings.forest_parameters(), random_state=seed).fit(X_train, y_train)
    threshold, oob_balanced_accuracy = youden_threshold(y_train, forest.oob_proba_)
    decision = with_threshold(forest, X_train, y_train, threshold)
    timing["fit_s"] = time.perf_counter() - t0 - sum(timing.values())
    sampling = campaign_sampling(dataset)
    metrics, pd_result = _evaluate(
        decision,
        oob_balanced_accuracy,
        X_all,
        y_all,
        (tr, te),
        settings,
        seed,
        sampling.get("orientation", "sphere"),
        timing,
        t0,
    )
    metrics["straight"] = _straight_summary(
        forest,
        X_all,
        rollers["m0_norm_Am2"].to_numpy() * PAM2_PER_AM2,
        binary,
        train_pos,
        test_pos,
        dataset.settings.label_threshold_deg,
    )
    wall = time.perf_counter() - t0
    metrics.update(
        wall_time_s=wall,
        seed=seed,
        settings=settings.to_dict(),
        features=names,
        dataset={
            "path": dataset.name,
            "n_rollers": len(rollers),
            "seed": dataset.manifest.seed,
            "scheme": dataset.settings.scheme,
            "sampling": sampling,
            "created_utc": dataset.manifest.created_utc,
        },
    )
    domain = {n: [float(X_all[n].iloc[tr].min()), float(X_all[n].iloc[tr].max())] for n in names}
    domain.setdefault(
        "field_mT", [float(rollers["field_mT"].min()), float(rollers["field_mT"].max())]
    )
    X_test = X_all.iloc[test_pos]
    held_out = rollers.iloc[test_pos].assign(
        p_anomalous=decision.predict_proba(X_test)[:, 1],
        predicted_anomalous=decision.predict(X_test) == 1,
    )
    model = AnomalyModel(decision, names, domain, dataset.manifest)
    others: tuple[Comparison, ...] = ()
    if model.features_kind == "raw" and compared:
        paper = load_paper_reported()
        others = tuple(
            compare(d.rollers, name=model_name(d), sampling=campaign_sampling(d), paper=paper)
            for d in compared
        )
    inputs = tuple(str(d.path) for d in (dataset, *compared) if d.path is not None)
    return AnomalyFit(
        model,
        metrics,
        rollers,
        held_out,
        pd_result,
        wall,
        name=model_name(dataset),
        sampling=sampling,
        inputs=inputs,
        others=others,
    )


def _evaluate(
    decision: FixedThresholdClassifier,
    oob_balanced_accuracy: float,
    X_all: pd.DataFrame,
    y_all: NDArray[np.int_],
    split: tuple[NDArray[np.intp], NDArray[np.intp]],
    settings: AnomalySettings,
    seed: int,
    orientation: str,
    timing: dict[str, float],
    t0: float,
) -> tuple[dict[str, Any], PartialDependence]:
    """Held-out metrics, permutation importance and partial dependence (of the forest's
    probabilities, which the threshold does not change)."""
    tr, te = split
    X_train, X_test, y_train, y_test = X_all.iloc[tr], X_all.iloc[te], y_all[tr], y_all[te]
    forest = decision.estimator_.estimator
    metrics: dict[str, Any] = {
        "task": f"{POSITIVE} (1) vs {NEGATIVE} (0); {STRAIGHT} rollers excluded and counted below",
        **binary_metrics(decision, X_test, y_test, oob_balanced_accuracy),
        "n_train": len(tr),
        "n_test": len(te),
        "n_train_anomalous": int(y_train.sum()),
        "n_test_anomalous": int(y_test.sum()),
    }
    timing["metrics_s"] = time.perf_counter() - t0 - sum(timing.values())
    metrics["permutation_importance_scoring"] = settings.permutation_scoring
    metrics["permutation_importance"] = held_out_importance(forest, X_test, y_test, settings, seed)
    timing["permutation_importance_s"] = time.perf_counter() - t0 - sum(timing.values())
    pd_result = partial_dependences(
        forest,
        X_test.iloc[pd_reference_rows(y_test, settings.pd_rows, seed)],
        pd_grids(X_train, settings, orientation),
        settings,
    )
    metrics["partial_dependence"] = pd_summary(pd_result)
    timing["partial_dependence_s"] = time.perf_counter() - t0 - sum(timing.values())
    metrics["timing_s"] = timing
    return metrics, pd_result


def _straight_summary(
    forest: AnomalyForest,
    X_all: pd.DataFrame,
    moment_pAm2: NDArray[np.float64],
    binary: NDArray[np.bool_],
    train_pos: NDArray[np.intp],
    test_pos: NDArray[np.intp],
    label_threshold: float,
) -> dict[str, Any]:
    """How many rollers were set aside as straight, and what the model says of them."""
    straight_test = test_pos[~binary[test_pos]]
    return {
        "handling": "excluded from the binary task (neither regular nor anomalous: "
        f"|mean turning angle| <= {label_threshold:g} deg); "
        "counted here; p_anomalous of a roller is the probability of anomalous given that it "
        "is not straight",
        "n_total": int((~binary).sum()),
        "fraction": float(np.mean(~binary)),
        "n_train_excluded": int((~binary[train_pos]).sum()),
        "n_test_excluded": len(straight_test),
        "median_m0_norm_pAm2": float(np.median(moment_pAm2[~binary])) if (~binary).any() else None,
        "mean_p_anomalous_held_out": float(
            forest.predict_proba(X_all.iloc[straight_test])[:, 1].mean()
        )
        if len(straight_test)
        else None,
    }
