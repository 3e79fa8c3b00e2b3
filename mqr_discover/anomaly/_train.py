"""Training the anomaly classifier: which rollers go against the field.

:func:`train_anomaly_model` trains a class-weighted random forest on a simulated campaign and
evaluates it on a stratified held-out set; :meth:`AnomalyFit.save` writes ``model.skops``,
``metrics.json``, the paper's Fig. 4 (simulation beside classifier) and ``paper_comparison.md``.

Straight rollers (|mean turning angle| <= the dataset's label threshold) are neither regular
nor anomalous: they are kept out of the binary task, split like the others, and counted in
``metrics.json`` (with what the classifier says about the held-out ones).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reference_model import PAM2_PER_AM2

from .._dataset import Dataset, load_dataset
from .._io import atomic_directory
from ._eval import (
    AnomalySettings,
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
from ._features import (
    NEGATIVE,
    POSITIVE,
    STRAIGHT,
    feature_names,
    features_from_rollers,
)
from ._io import save_model
from ._model import AnomalyClassifier
from ._predict import AnomalyModel

__all__ = ["AnomalyFit", "AnomalySettings", "train_anomaly_model"]

MODEL_FILE = "model.skops"
METRICS_FILE = "metrics.json"
FIG4_FILE = "fig4.png"
COMPARISON_FILE = "paper_comparison.md"


@dataclass(frozen=True, eq=False)
class AnomalyFit:
    """A trained and evaluated anomaly classifier.

    Attributes
    ----------
    model : AnomalyModel
        The classifier with its features, training range and training manifest;
        ``model.predict_proba(rollers)`` gives ``p_anomalous`` for any rollers.
    metrics : dict
        The content of ``metrics.json``: held-out ROC AUC, average precision, balanced
        accuracy, counts, straight rollers, permutation importance, partial dependence, timing.
    rollers : DataFrame
        The training dataset's roller table (for the figures).
    held_out : DataFrame
        Held-out rollers (all labels) with ``p_anomalous`` and ``predicted_anomalous``.
    partial_dependence : PartialDependence
    wall_time_s : float
        Training and evaluation time [s].
    """

    model: AnomalyModel
    metrics: dict[str, Any]
    rollers: pd.DataFrame
    held_out: pd.DataFrame
    partial_dependence: PartialDependence
    wall_time_s: float

    def summary(self) -> str:
        """A few lines for the terminal: metrics, threshold, importances, files."""
        m = self.metrics
        s = m["straight"]
        lines = [
            f"anomalous vs regular: {m['n_train']} training, {m['n_test']} held-out rollers "
            f"({m['n_test_anomalous']} anomalous); {s['n_total']} straight rollers set aside",
            f"held-out ROC AUC {m['roc_auc']:.4f}  average precision {m['average_precision']:.3f}  "
            f"balanced accuracy {m['balanced_accuracy']:.3f}",
            f"threshold p >= {m['threshold']['value']:.3f} (Youden's J on out-of-bag training "
            f"predictions): precision {m['precision_at_threshold']:.2f}, "
            f"recall {m['recall_at_threshold']:.2f}",
            "permutation importance (drop of held-out "
            f"{m['permutation_importance_scoring']}, share of largest):",
        ]
        for name, imp in m["permutation_importance"].items():
            lines.append(
                f"  {name:<18} {imp['mean']:8.4f} ± {imp['std']:.4f}  ({imp['relative_to_largest']:6.1%})"
            )
        f = m["partial_dependence"].get("frequency_hz")
        if f is not None:
            lines.append(
                f"partial dependence peaks at {f['argmax']:g} Hz ({f['max_pct']:.1f} % anomalous)"
            )
        lines.append(f"trained and evaluated in {self.wall_time_s:.1f} s")
        return "\n".join(lines)

    def save(
        self,
        out: str | os.PathLike[str],
        *,
        force: bool = False,
        figures: bool = True,
        compare_with: Sequence[Dataset] = (),
    ) -> dict[str, Path]:
        """Write ``model.skops``, ``metrics.json`` and, with ``figures``, ``fig4.png`` (with
        one PNG per panel) and ``paper_comparison.md`` into the directory ``out``, atomically.

        ``compare_with``: other campaigns (e.g. simulated with calibrated mobilities) whose
        simulation ``paper_comparison.md`` sets beside this one's, statement by statement.

        Returns
        -------
        dict
            ``{"model", "metrics", "fig4", "comparison", "fig4a", …}`` -> path.
        """
        out = Path(out)
        metrics = dict(self.metrics)
        names: list[str] = [MODEL_FILE, METRICS_FILE]
        trained_on = self.metrics.get("dataset", {}).get("path")
        inputs = [
            p
            for p in (trained_on, *(d.path for d in compare_with))
            if p not in (None, "<in memory>")
        ]
        with atomic_directory(out, force=force, input_paths=inputs) as staging:
            save_model(
                staging / MODEL_FILE,
                self.model.estimator,
                training_manifest=self.model.training_manifest.to_dict(),
                features=self.model.features,
                training_domain=self.model.training_domain,
            )
            if figures and self.model.features_kind == "raw":  # Fig. 4 is over raw features
                names += self._figures(staging, metrics, compare_with)
            (staging / METRICS_FILE).write_text(
                json.dumps(_finite(metrics), indent=2, allow_nan=False) + "\n"
            )
        return {Path(n).stem: out / n for n in names}

    def _figures(
        self, staging: Path, metrics: dict[str, Any], compare_with: Sequence[Dataset]
    ) -> list[str]:
        from ._fig4 import plot_fig4
        from ._paper import write_comparison

        threshold = self.model.training_manifest.settings.label_threshold_deg
        panels = plot_fig4(
            self.rollers,
            self.held_out,
            self.partial_dependence,
            staging / FIG4_FILE,
            threshold_deg=threshold,
        )
        others = {model_name(d): d.rollers for d in compare_with}
        metrics["paper_comparison"] = write_comparison(
            self.rollers,
            self.held_out,
            self.partial_dependence,
            metrics,
            staging / COMPARISON_FILE,
            others,
        )
        return [FIG4_FILE, COMPARISON_FILE, *(p.name for p in panels)]


def _finite(obj: Any) -> Any:
    """``obj`` with non-finite floats as None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def train_anomaly_model(
    data: Dataset | str | os.PathLike[str],
    *,
    seed: int = 0,
    settings: AnomalySettings | None = None,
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

    Returns
    -------
    AnomalyFit
        ``save(dir)`` writes ``model.skops``, ``metrics.json``, Fig. 4 and the comparison
        with the paper.

    Raises
    ------
    ValueError
        For a missing or malformed dataset, or too few anomalous rollers to learn from.
    """
    settings = settings or AnomalySettings()
    t0 = time.perf_counter()
    dataset = data if isinstance(data, Dataset) else load_dataset(data)
    rollers = dataset.rollers.reset_index(drop=True)
    check_labels(rollers, settings.min_per_class)
    names = feature_names(rollers, settings.features)
    X_all = features_from_rollers(rollers, names, dataset.params)
    bad = ~np.isfinite(X_all.to_numpy()).all(axis=1)
    if bad.any():
        raise ValueError(f"{dataset.name}: {bad.sum()} roller(s) with non-finite features")
    labels = rollers["label"].astype(str).to_numpy()
    train_pos, test_pos = stratified_split(rollers, settings.test_fraction, seed)
    binary = labels != STRAIGHT
    tr, te = train_pos[binary[train_pos]], test_pos[binary[test_pos]]
    y_all = (labels == POSITIVE).astype(int)
    timing = {"load_s": time.perf_counter() - t0}
    estimator = settings.estimator(seed).fit(X_all.iloc[tr], y_all[tr])
    timing["fit_s"] = time.perf_counter() - t0 - sum(timing.values())
    metrics, pd_result = _evaluate(estimator, X_all, y_all, (tr, te), settings, seed, timing, t0)
    metrics["straight"] = _straight_summary(
        estimator,
        X_all,
        rollers["m0_norm_Am2"].to_numpy() * PAM2_PER_AM2,
        binary,
        train_pos,
        test_pos,
        dataset.settings.label_threshold_deg,
    )
    wall = time.perf_counter() - t0
    metrics.update(
        wall_time_s=wall, seed=seed, settings=settings.as_dict(), features=names,
        dataset={
            "path": dataset.name,
            "n_rollers": len(rollers),
            "seed": dataset.manifest.seed,
            "scheme": dataset.settings.scheme,
            "created_utc": dataset.manifest.created_utc,
        },
    )  # fmt: skip
    domain = {n: [float(X_all[n].iloc[tr].min()), float(X_all[n].iloc[tr].max())] for n in names}
    domain.setdefault(
        "field_mT", [float(rollers["field_mT"].min()), float(rollers["field_mT"].max())]
    )
    p_test = estimator.predict_proba(X_all.iloc[test_pos])[:, 1]
    held_out = rollers.iloc[test_pos].assign(
        p_anomalous=p_test, predicted_anomalous=p_test >= estimator.threshold_
    )
    model = AnomalyModel(estimator, names, domain, dataset.manifest)
    return AnomalyFit(model, metrics, rollers, held_out, pd_result, wall)


def _evaluate(
    estimator: AnomalyClassifier,
    X_all: pd.DataFrame,
    y_all: np.ndarray,
    split: tuple[np.ndarray, np.ndarray],
    settings: AnomalySettings,
    seed: int,
    timing: dict[str, float],
    t0: float,
) -> tuple[dict[str, Any], PartialDependence]:
    """Held-out metrics, permutation importance and partial dependence."""
    tr, te = split
    X_train, X_test, y_train, y_test = X_all.iloc[tr], X_all.iloc[te], y_all[tr], y_all[te]
    metrics: dict[str, Any] = {
        "task": f"{POSITIVE} (1) vs {NEGATIVE} (0); {STRAIGHT} rollers excluded and counted below",
        **binary_metrics(estimator, X_test, y_test),
        "n_train": len(tr),
        "n_test": len(te),
        "n_train_anomalous": int(y_train.sum()),
        "n_test_anomalous": int(y_test.sum()),
    }
    timing["metrics_s"] = time.perf_counter() - t0 - sum(timing.values())
    metrics["permutation_importance_scoring"] = settings.permutation_scoring
    metrics["permutation_importance"] = held_out_importance(
        estimator, X_test, y_test, settings, seed
    )
    timing["permutation_importance_s"] = time.perf_counter() - t0 - sum(timing.values())
    pd_result = partial_dependences(
        estimator, X_test.iloc[pd_reference_rows(y_test, settings.pd_rows, seed)],
        pd_grids(X_train, settings), settings,
    )  # fmt: skip
    metrics["partial_dependence"] = pd_summary(pd_result)
    timing["partial_dependence_s"] = time.perf_counter() - t0 - sum(timing.values())
    metrics["timing_s"] = timing
    return metrics, pd_result


def _straight_summary(
    estimator: AnomalyClassifier,
    X_all: pd.DataFrame,
    moment_pAm2: np.ndarray,
    binary: np.ndarray,
    train_pos: np.ndarray,
    test_pos: np.ndarray,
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
            estimator.predict_proba(X_all.iloc[straight_test])[:, 1].mean()
        )
        if len(straight_test)
        else None,
    }


def model_name(dataset: Dataset) -> str:
    """A short name of a campaign's model: its mobilities and where it came from."""
    p = dataset.params
    return f"μ_r {p.mu_r:.3g}, μ_⊥ {p.mu_perp:.3g}, μ̃_t {p.mu_t:.3g} ({Path(dataset.name).name})"
