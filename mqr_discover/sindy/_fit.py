"""``mqr-discover fit-sindy``: recover the MQR equations from trajectories and score them.

The pipeline (DESIGN §5, docs/sindy.md): trajectories in scaled units → optional Gaussian noise on
the states → :class:`~mqr_discover._sindy_model.MQRSindy` (weak form by default, or pysindy
differentiation; STLSQ on a library without exact collinearities, threshold chosen by
cross-validation over trajectories) →
scores against the truth computed from the dataset's parameters → rollouts against the reference
simulator on held-out rollers.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import atomic_directory, check_output

from .._dataset import Dataset, load_dataset
from ._library import STATE, VARIABLES, parse_monomial
from ._metrics import coef_rel_error, per_equation_errors, support_scores
from ._model import MQRSindy, SindySettings
from ._report import format_equations, plot_noise_sweep, plot_rollout, write_json
from ._rollout import HeldOut, held_out_rollers, rollout_errors
from ._truth import true_equations

__all__ = ["SindyReport", "SindySettings", "fit_sindy", "load_scaled_trajectories"]

FloatArray = NDArray[np.float64]

#: Dataset columns (file units) of the variables, and the factor to the scaled units of §3.
_COLUMNS = (
    ("vx_um_s", 1.0), ("vy_um_s", 1.0), ("mx_Am2", 1e12), ("my_Am2", 1e12), ("mz_Am2", 1e12),
    ("Bx_mT", 1.0), ("By_mT", 1.0), ("dBx_mT_s", 1.0), ("dBy_mT_s", 1.0),
)  # fmt: skip

UNITS = {
    "vx": "um/s", "vy": "um/s", "mx": "pAm2 (1e-12 A m^2)", "my": "pAm2", "mz": "pAm2",
    "Bx": "mT", "By": "mT", "dBx": "mT/s", "dBy": "mT/s", "t": "s",
}  # fmt: skip


@dataclass(frozen=True)
class SindyReport:
    """What ``fit_sindy`` found and wrote.

    Attributes
    ----------
    path : Path
        The output directory.
    metrics : dict
        The ``metrics`` of ``sindy.json``.
    thresholds : dict
        Selected STLSQ threshold per equation.
    differentiation : str
        Differentiation used.
    noise : float
        Noise fraction added before fitting.
    noise_sweep : DataFrame or None
        One row per noise level (``noise``, ``support_f1``, ``coef_rel_error``, …).
    wall_time_s : float
    diagnostics : dict
        The identifiability diagnostics of ``sindy.json`` (condition number, input relations
        removed from the library, weakest collinear groups).
    """

    path: Path
    metrics: dict[str, Any]
    thresholds: dict[str, float]
    differentiation: str
    noise: float
    noise_sweep: pd.DataFrame | None
    wall_time_s: float
    diagnostics: dict[str, Any] = dataclasses.field(default_factory=dict)

    def summary(self) -> str:
        """A few lines for the terminal."""
        m = self.metrics
        lines = [
            f"SINDy at noise {100 * self.noise:g} % ({self.differentiation}): "
            f"support F1 {m['support_f1']:.3f} (precision {m['support_precision']:.3f}, "
            f"recall {m['support_recall']:.3f}; {m['n_recovered_terms']} terms, "
            f"{m['n_true_terms']} true)",
            f"coefficient error {m['coef_rel_error']:.2e}; rollout error over "
            f"{m['rollout_duration_s']:g} s on {m['rollout_n_rollers']} held-out rollers: "
            f"mean {m['rollout_rel_error']:.2e}, max {m['rollout_rel_error_max']:.2e}",
        ]
        d = self.diagnostics
        if d:
            lines.append(
                f"library: {d['n_features']} terms, condition number "
                f"{d['condition_number']:.3g} (columns at unit RMS)"
            )
            for dep in d.get("dependent_inputs", []):
                lines.append(f"  removed, exact on these data: {dep['relation']}")
            groups = d.get("collinear_groups", [])
            if groups:
                weakest = groups[0]
                terms = ", ".join(list(weakest["terms"])[:4])
                lines.append(
                    f"  weakest direction (sigma/sigma_max {weakest['sigma_rel']:.2g}): {terms}, ..."
                )
        for eq, e in m["per_equation"].items():
            lines.append(
                f"  d{eq}/dt: {e['n_recovered_terms']} terms ({e['n_true_terms']} true), "
                f"coefficient error {e['coef_rel_error']:.2e}, threshold {self.thresholds[eq]:g}"
            )
        if self.noise_sweep is not None:
            lines.append("noise sweep:")
            lines.append(
                self.noise_sweep[
                    ["noise", "support_f1", "coef_rel_error", "rollout_rel_error", "n_terms"]
                ].to_string(index=False, float_format=lambda v: f"{v:.3g}")
            )
        lines.append(f"{self.wall_time_s:.1f} s -> {self.path}")
        return "\n".join(lines)


def load_scaled_trajectories(ds: Dataset) -> tuple[list[FloatArray], list[FloatArray], list[int]]:
    """The dataset's trajectories as arrays in the scaled units of DESIGN §3.

    Returns
    -------
    z : list of ndarray, each (n_samples, 9)
        ``vx vy mx my mz Bx By dBx dBy`` [µm/s, pAm2, mT, mT/s].
    t : list of ndarray, each (n_samples,)
        Times [s].
    roller_ids : list of int
    """
    if ds.trajectories is None or ds.trajectories.empty:
        raise ValueError(f"{ds.path} has no trajectories to fit")
    frame = ds.trajectories.sort_values(["roller_id", "t_s"], kind="stable")
    names = [c for c, _ in _COLUMNS]
    factors = np.array([f for _, f in _COLUMNS])
    z, t, ids = [], [], []
    for rid, group in frame.groupby("roller_id", sort=True):
        z.append(group[names].to_numpy(dtype=np.float64) * factors)
        t.append(group["t_s"].to_numpy(dtype=np.float64))
        ids.append(int(rid))  # type: ignore[call-overload]
    return z, t, ids


def add_noise(
    z: Sequence[FloatArray], fraction: float, rng: np.random.Generator
) -> list[FloatArray]:
    """Gaussian noise of ``fraction`` times each state variable's standard deviation (pooled over
    all trajectories) on the states ``vx vy mx my mz``; the inputs (the applied field) stay exact.
    """
    n_state = len(STATE)
    if fraction == 0:
        return [np.array(zi) for zi in z]
    std = np.concatenate(z)[:, :n_state].std(axis=0)
    out = []
    for zi in z:
        zi = np.array(zi)
        zi[:, :n_state] += fraction * std * rng.standard_normal((len(zi), n_state))
        out.append(zi)
    return out


def _truth_matrix(
    truth: dict[str, dict[str, float]], feature_names: list[str]
) -> tuple[list[str], FloatArray]:
    """The truth aligned with the features; true terms outside the library are appended."""
    names = list(feature_names)
    for eq in STATE:
        for term in truth[eq]:
            if term not in names:
                names.append(term)
    mat = np.zeros((len(STATE), len(names)))
    for i, eq in enumerate(STATE):
        for term, c in truth[eq].items():
            mat[i, names.index(term)] = c
    return names, mat


@dataclass(frozen=True)
class _Fit:
    model: MQRSindy
    names: list[str]
    coef: FloatArray
    truth: FloatArray
    metrics: dict[str, Any]
    predictions: FloatArray
    rollout: FloatArray


def _fit_and_score(
    z: list[FloatArray],
    t: list[FloatArray],
    truth_terms: dict[str, dict[str, float]],
    held: HeldOut,
    settings: SindySettings,
    noise: float,
    seeds: Sequence[np.random.SeedSequence],
) -> _Fit:
    noise_seed, cv_seed = seeds
    zn = add_noise(z, noise, np.random.default_rng(noise_seed))
    model = MQRSindy(settings, random_state=cv_seed).fit(zn, t)
    names, truth = _truth_matrix(truth_terms, model.feature_names_)
    coef = np.zeros_like(truth)
    coef[:, : len(model.feature_names_)] = model.coef_
    errors, preds = rollout_errors(model, held)
    metrics: dict[str, Any] = {
        **support_scores(coef, truth),
        "coef_rel_error": coef_rel_error(coef, truth),
        "per_equation": per_equation_errors(coef, truth, STATE),
        "rollout_rel_error": float(np.mean(errors)),
        "rollout_rel_error_median": float(np.median(errors)),
        "rollout_rel_error_max": float(np.max(errors)),
        "rollout_duration_s": float(held.t_s[-1]),
        "rollout_n_rollers": len(errors),
        "true_terms_outside_library": names[len(model.feature_names_) :],
    }
    return _Fit(model, names, coef, truth, metrics, preds, errors)


def _check_inputs(noise: float, noise_sweep: Sequence[float] | None, seed: int) -> None:
    if not (isinstance(noise, (int, float)) and math.isfinite(noise) and noise >= 0):
        raise ValueError(f"--noise must be a finite fraction >= 0, got {noise!r}")
    if noise_sweep is not None:
        if len(noise_sweep) == 0:
            raise ValueError("--noise-sweep is empty")
        bad = [v for v in noise_sweep if not (math.isfinite(v) and v >= 0)]
        if bad:
            raise ValueError(f"--noise-sweep values must be finite fractions >= 0, got {bad}")
    if not (isinstance(seed, (int, np.integer)) and seed >= 0):
        raise ValueError(f"--seed must be an integer >= 0, got {seed!r}")


def fit_sindy(
    data: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    noise: float = 0.0,
    noise_sweep: Sequence[float] | None = None,
    seed: int = 0,
    force: bool = False,
    settings: SindySettings | None = None,
) -> SindyReport:
    """Recover the five MQR equations from a dataset's trajectories and score the recovery.

    Parameters
    ----------
    data : path
        Dataset directory with ``trajectories.parquet`` (``mqr-discover generate --preset sindy``).
    out : path
        Output directory (written atomically): ``sindy.json``, ``equations.txt``,
        ``rollout.png`` and, with ``noise_sweep``, ``noise_sweep.csv`` and ``noise_sweep.png``.
    noise : float
        Gaussian noise added to the states before fitting, as a fraction of each state variable's
        standard deviation.
    noise_sweep : sequence of float, optional
        Also fit (and score) at each of these noise fractions.
    seed : int
        Seeds the noise, the cross-validation folds and the held-out rollers.
    force : bool
        Replace an existing ``out``.
    settings : SindySettings, optional

    Returns
    -------
    SindyReport

    Raises
    ------
    ValueError
        Bad options, or a dataset that is missing, has no trajectories or too short ones.
    FileExistsError
        ``out`` exists and ``force`` is false.
    """
    start = time.perf_counter()
    _check_inputs(noise, noise_sweep, seed)
    out = Path(out)
    check_output(out, force=force, input_paths=[data])
    settings = settings or SindySettings()
    ds = load_dataset(data, need_trajectories=True)
    z, t, ids = load_scaled_trajectories(ds)
    truth_terms = true_equations(ds.params)
    root = np.random.SeedSequence(seed)
    noise_seed, cv_seed, held_seed = root.spawn(3)
    rollers = ds.rollers[ds.rollers["roller_id"].isin(ids)]
    held_int = int(np.random.default_rng(held_seed).integers(2**31, 2**32))
    held = held_out_rollers(ds.manifest, rollers, ds.params, held_int)

    fit = _fit_and_score(z, t, truth_terms, held, settings, noise, (noise_seed, cv_seed))
    model = fit.model
    # The error floor: the true equations integrated the same way (scoring only).
    floor = None
    if not fit.metrics["true_terms_outside_library"]:
        floor_errors, _ = rollout_errors(model, held, fit.truth[:, : len(model.feature_names_)])
        floor = float(np.mean(floor_errors))
    fit.metrics["rollout_rel_error_true_model"] = floor

    sweep = None
    if noise_sweep is not None:
        rows = []
        for level in noise_sweep:
            s = _fit_and_score(
                z, t, truth_terms, held, settings, float(level), (noise_seed, cv_seed)
            )
            rows.append(
                {
                    "noise": float(level),
                    "support_f1": s.metrics["support_f1"],
                    "support_precision": s.metrics["support_precision"],
                    "support_recall": s.metrics["support_recall"],
                    "coef_rel_error": s.metrics["coef_rel_error"],
                    "rollout_rel_error": s.metrics["rollout_rel_error"],
                    "rollout_rel_error_max": s.metrics["rollout_rel_error_max"],
                    "n_terms": s.metrics["n_recovered_terms"],
                    "differentiation": s.model.differentiation_,
                }
            )
        sweep = pd.DataFrame(rows)

    thresholds = {eq: float(v) for eq, v in zip(STATE, model.threshold_, strict=True)}
    k_mid = int(np.argsort(fit.rollout)[len(fit.rollout) // 2])
    wall = time.perf_counter() - start
    payload = {
        "feature_names": fit.names,
        "equations": list(STATE),
        "variables": list(VARIABLES),
        "units": UNITS,
        "coefficients": {eq: fit.coef[i].tolist() for i, eq in enumerate(STATE)},
        "truth": {eq: fit.truth[i].tolist() for i, eq in enumerate(STATE)},
        "feature_exponents": [list(parse_monomial(n)) for n in fit.names],
        "metrics": fit.metrics,
        "diagnostics": model.diagnostics_,
        "selection": {
            "rule": settings.selection,
            "thresholds": list(settings.thresholds),
            "selected_threshold": thresholds,
            "cv_mse": {eq: model.cv_mse_[:, i].tolist() for i, eq in enumerate(STATE)},
            "cv_se": {eq: model.cv_se_[:, i].tolist() for i, eq in enumerate(STATE)},
            "n_terms_on_path": {
                eq: model.path_n_terms_[:, i].tolist() for i, eq in enumerate(STATE)
            },
        },
        "rollout": {
            "rollers": [
                {
                    "frequency_hz": float(held.initial.frequency_hz[k]),
                    "field_mT": float(held.initial.field_mT[k]),
                    "v0_um_s": float(held.initial.v0_um_s[k]),
                    "m0_pAm2": (held.initial.m0_Am2[k] * 1e12).tolist(),
                    "rel_error": float(fit.rollout[k]),
                }
                for k in range(len(held.initial))
            ],
            "error_definition": "||(X - X_ref)/s||_F / ||X_ref/s||_F over the window, s the "
            "training std of each state variable; rollout_rel_error is the mean over rollers",
        },
        "settings": {
            **settings.to_dict(),
            "noise": float(noise),
            "seed": int(seed),
            "data": str(data),
            "differentiation_used": model.differentiation_,
            "noise_estimate": dict(zip(STATE, model.noise_estimate_.tolist(), strict=True)),
            "n_trajectories": len(z),
            "n_samples": model.n_samples_,
            "sample_interval_s": float(np.mean(np.diff(t[0]))),
        },
        "noise_sweep": None if sweep is None else sweep.to_dict(orient="records"),
        "wall_time_s": round(wall, 2),
    }
    with atomic_directory(out, force=force, input_paths=[data]) as staging:
        write_json(staging / "sindy.json", payload)
        (staging / "equations.txt").write_text(
            format_equations(fit.names, fit.coef, fit.truth, thresholds=model.threshold_.tolist())
        )
        plot_rollout(
            staging / "rollout.png",
            held.t_s,
            held.states[k_mid],
            fit.predictions[k_mid],
            title=(
                f"Held-out roller (median of {len(fit.rollout)}): f = "
                f"{held.initial.frequency_hz[k_mid]:g} Hz, B0 = {held.initial.field_mT[k_mid]:g}"
                f" mT, v0 = {held.initial.v0_um_s[k_mid]:.0f} µm/s; rel. error "
                f"{fit.rollout[k_mid]:.1e} (noise {100 * noise:g} %)"
            ),
        )
        if sweep is not None:
            sweep.to_csv(staging / "noise_sweep.csv", index=False)
            plot_noise_sweep(staging / "noise_sweep.png", sweep)
    return SindyReport(
        path=out,
        metrics=fit.metrics,
        thresholds=thresholds,
        differentiation=model.differentiation_,
        noise=float(noise),
        noise_sweep=sweep,
        wall_time_s=time.perf_counter() - start,
        diagnostics=model.diagnostics_,
    )
