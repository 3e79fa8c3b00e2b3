"""``predict-anomaly``: which rollers go against the field, and why (DESIGN §6, §7).

- :func:`train_anomaly_model` trains a class-weighted random forest on a simulated campaign,
  evaluates it on a stratified held-out set and writes ``model.skops``, ``metrics.json``, the
  paper's Fig. 4 (simulation beside classifier) and ``paper_comparison.md``.
- :func:`predict_anomaly` gives the probability of anomalous motion for given rollers.

Straight rollers (|mean turning angle| <= the dataset's label threshold) are neither regular
nor anomalous: they are kept out of the binary task, split like the others, and counted in
``metrics.json`` (with what the classifier says about the held-out ones).
"""

from __future__ import annotations

import json
import os
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reference_model import (
    RollerParameters,
    atomic_directory,
    atomic_file,
    check_output,
    read_initial_conditions,
)

from .._dataset import load_dataset
from ._eval import (
    AnomalySettings,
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
    features_from_initial,
    features_from_rollers,
)
from ._io import load_model, save_model

__all__ = ["AnomalyReport", "AnomalySettings", "predict_anomaly", "train_anomaly_model"]

MODEL_FILE = "model.skops"
METRICS_FILE = "metrics.json"
FIG4_FILE = "fig4.png"
COMPARISON_FILE = "paper_comparison.md"


@dataclass(frozen=True)
class AnomalyReport:
    """What :func:`train_anomaly_model` wrote and measured.

    Attributes
    ----------
    out_dir : Path
        The output directory.
    metrics : dict
        The content of ``metrics.json``.
    files : dict
        ``{"model", "metrics", "fig4", "comparison"}`` -> path, and ``"panels"`` -> list of paths.
    wall_time_s : float
        Training and evaluation time [s] (without writing figures).
    """

    out_dir: Path
    metrics: dict[str, Any]
    files: dict[str, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0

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
        lines.append(f"model       {self.files['model']}")
        lines.append(f"metrics     {self.files['metrics']}")
        lines.append(f"Fig. 4      {self.files['fig4']}")
        lines.append(f"vs paper    {self.files['comparison']}")
        return "\n".join(lines)


def _finite(obj: Any) -> Any:
    """``obj`` with non-finite floats as None (strict JSON)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def _jsonable(obj: Any) -> Any:
    """The manifest as plain JSON types (what skops stores without extra trust)."""
    return json.loads(json.dumps(obj, default=str))


def train_anomaly_model(
    data_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    seed: int = 0,
    force: bool = False,
    settings: AnomalySettings | None = None,
    figures: bool = True,
) -> AnomalyReport:
    """Train and evaluate the anomaly classifier on a dataset directory.

    Parameters
    ----------
    data_dir : path
        Dataset written by ``mqr-discover generate`` (DESIGN §4).
    out_dir : path
        Directory to write (atomically): ``model.skops``, ``metrics.json``, ``fig4.png`` and
        ``fig4{a..f}.png``, ``paper_comparison.md``.
    seed : int
        Seed of the split, the forest, the permutations and the PD subsample.
    force : bool
        Replace an existing ``out_dir``.
    settings : AnomalySettings, optional
        Forest and evaluation settings (default :class:`AnomalySettings()`).
    figures : bool
        Write Fig. 4 and the paper comparison (tests switch them off for speed).

    Returns
    -------
    AnomalyReport

    Raises
    ------
    ValueError
        For a missing or malformed dataset, or too few anomalous rollers to learn from.
    FileExistsError
        If ``out_dir`` exists and ``force`` is false.
    """
    settings = settings or AnomalySettings()
    out_dir = Path(out_dir)
    check_output(out_dir, force=force, input_paths=[data_dir])
    t0 = time.perf_counter()
    dataset = load_dataset(data_dir)
    rollers = dataset.rollers.reset_index(drop=True)
    check_labels(rollers, settings.min_per_class)
    names = feature_names(rollers)
    X_all = features_from_rollers(rollers, names)
    bad = ~np.isfinite(X_all.to_numpy()).all(axis=1)
    if bad.any():
        raise ValueError(
            f"{Path(data_dir) / 'rollers.parquet'}: {bad.sum()} roller(s) with non-finite features"
        )
    labels = rollers["label"].astype(str).to_numpy()

    train_pos, test_pos = stratified_split(rollers, settings.test_fraction, seed)
    binary = labels != STRAIGHT
    tr = train_pos[binary[train_pos]]
    te = test_pos[binary[test_pos]]
    y_all = (labels == POSITIVE).astype(int)
    X_train, y_train = X_all.iloc[tr], y_all[tr]
    X_test, y_test = X_all.iloc[te], y_all[te]

    timing = {"load_s": time.perf_counter() - t0}
    estimator = settings.estimator(seed).fit(X_train, y_train)
    timing["fit_s"] = time.perf_counter() - t0 - sum(timing.values())
    metrics: dict[str, Any] = {
        "task": f"{POSITIVE} (1) vs {NEGATIVE} (0); {STRAIGHT} rollers excluded and counted below",
        **binary_metrics(estimator, X_test, y_test),
        "n_train": len(tr),
        "n_test": len(te),
        "n_train_anomalous": int(y_train.sum()),
        "n_test_anomalous": int(y_test.sum()),
        "features": names,
    }
    straight_test = test_pos[~binary[test_pos]]
    label_threshold = float(dataset.manifest.get("label_threshold_deg", 0.01))
    metrics["straight"] = {
        "handling": "excluded from the binary task (neither regular nor anomalous: "
        f"|mean turning angle| <= {label_threshold:g} deg); "
        "counted here; p_anomalous of a roller is the probability of anomalous given that it "
        "is not straight",
        "n_total": int((~binary).sum()),
        "fraction": float(np.mean(~binary)),
        "n_train_excluded": int((~binary[train_pos]).sum()),
        "n_test_excluded": len(straight_test),
        "median_m0_norm_pAm2": float(np.median(X_all["m0_norm_pAm2"].to_numpy()[~binary]))
        if (~binary).any()
        else None,
        "mean_p_anomalous_held_out": float(
            estimator.predict_proba(X_all.iloc[straight_test])[:, 1].mean()
        )
        if len(straight_test)
        else None,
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
    wall = time.perf_counter() - t0
    timing["partial_dependence_s"] = wall - sum(timing.values())
    metrics["timing_s"] = timing
    metrics["wall_time_s"] = wall
    metrics["seed"] = seed
    metrics["settings"] = settings.as_dict()
    metrics["dataset"] = {
        "path": str(Path(data_dir).resolve()),
        "n_rollers": len(rollers),
        "seed": dataset.manifest.get("seed"),
        "scheme": dataset.manifest.get("scheme"),
        "created_utc": dataset.manifest.get("created_utc"),
    }
    domain = {n: [float(X_train[n].min()), float(X_train[n].max())] for n in names}
    domain.setdefault(
        "field_mT", [float(rollers["field_mT"].min()), float(rollers["field_mT"].max())]
    )

    files: dict[str, Any] = {}
    with atomic_directory(out_dir, force=force, input_paths=[data_dir]) as staging:
        save_model(
            staging / MODEL_FILE,
            estimator,
            training_manifest=_jsonable(dataset.manifest),
            features=names,
            training_domain=domain,
        )
        if figures:
            from ._fig4 import plot_fig4
            from ._paper import write_comparison

            p_test = estimator.predict_proba(X_all.iloc[test_pos])[:, 1]
            held_out = rollers.iloc[test_pos].assign(
                p_anomalous=p_test, predicted_anomalous=p_test >= estimator.threshold_
            )
            panels = plot_fig4(
                rollers, held_out, pd_result, staging / FIG4_FILE, threshold_deg=label_threshold
            )
            files["panels"] = [out_dir / p.name for p in panels]
            metrics["paper_comparison"] = write_comparison(
                rollers, held_out, pd_result, metrics, staging / COMPARISON_FILE
            )
            files["fig4"] = out_dir / FIG4_FILE
            files["comparison"] = out_dir / COMPARISON_FILE
        (staging / METRICS_FILE).write_text(
            json.dumps(_finite(metrics), indent=2, allow_nan=False) + "\n"
        )
    files.update(model=out_dir / MODEL_FILE, metrics=out_dir / METRICS_FILE)
    files.setdefault("fig4", "(not written)")
    files.setdefault("comparison", "(not written)")
    return AnomalyReport(out_dir=out_dir, metrics=metrics, files=files, wall_time_s=wall)


def _outside_domain(
    X: pd.DataFrame, initial_field: np.ndarray, bundle: dict[str, Any]
) -> list[str]:
    """Human-readable notes on rollers outside the training campaign's range."""
    notes = []
    domain = bundle["training_domain"]
    for name in X.columns:
        if name.endswith("_deg"):
            continue  # angles cover their whole range by construction
        lo, hi = domain[name]
        tol = 1e-9 * max(abs(lo), abs(hi), 1.0)
        n = int(((X[name] < lo - tol) | (X[name] > hi + tol)).sum())
        if n:
            notes.append(f"{n} roller(s) with {name} outside the training range [{lo:g}, {hi:g}]")
    if "field_mT" not in X.columns:
        lo, hi = domain["field_mT"]
        n = int((np.abs(initial_field - lo) > 1e-9 * max(abs(lo), 1.0)).sum())
        if n:
            notes.append(
                f"{n} roller(s) with field_mT != {lo:g}, the only field the model was trained "
                "at: its prediction ignores B0"
            )
    return notes


def predict_anomaly(
    model_path: str | os.PathLike[str],
    initial_conditions_path: str | os.PathLike[str],
    *,
    out: str | os.PathLike[str] | None = None,
    force: bool = False,
) -> pd.DataFrame:
    """Probability of anomalous motion for given rollers.

    Parameters
    ----------
    model_path : path
        ``model.skops`` written by :func:`train_anomaly_model` (loaded with skops, trusting only
        the types that file format contains).
    initial_conditions_path : path
        CSV or Parquet with ``frequency_hz, m0_x_Am2, m0_y_Am2, m0_z_Am2, v0_um_s, psi_deg``
        (optional ``roller_id``, ``field_mT``; the latter defaults to the training field).
    out : path, optional
        CSV to write (atomically); nothing is written when None.
    force : bool
        Replace an existing ``out``.

    Returns
    -------
    DataFrame
        One row per input roller, in input order: ``roller_id``, ``p_anomalous`` (probability
        of anomalous motion given that the roller is not straight), ``predicted_label``
        (``anomalous`` if ``p_anomalous`` reaches the model's threshold, else ``regular``).

    Raises
    ------
    ValueError
        Unknown or damaged model file; missing columns, NaN or out-of-range values in the input.
    FileExistsError
        If ``out`` exists and ``force`` is false.

    Warns
    -----
    UserWarning
        For rollers outside the range of the training campaign (the forest extrapolates flat).
    """
    inputs = [model_path, initial_conditions_path]
    if out is not None:
        check_output(out, force=force, input_paths=inputs, directory=False)
    bundle = load_model(model_path)
    estimator = bundle["estimator"]
    try:
        params = RollerParameters(**bundle["training_manifest"]["parameters"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{model_path}: training manifest lacks valid parameters ({exc})") from exc
    initial = read_initial_conditions(initial_conditions_path, params=params)
    X = features_from_initial(initial, list(bundle["features"]))
    for note in _outside_domain(X, initial.field_mT, bundle):
        warnings.warn(f"{initial_conditions_path}: {note}", UserWarning, stacklevel=2)
    p = estimator.predict_proba(X)[:, 1]
    table = pd.DataFrame(
        {
            "roller_id": initial.roller_id,
            "p_anomalous": p,
            "predicted_label": np.where(p >= estimator.threshold_, POSITIVE, NEGATIVE),
        }
    )
    if out is not None:
        with atomic_file(out, force=force, input_paths=inputs) as staging:
            table.to_csv(staging, index=False)
    return table
