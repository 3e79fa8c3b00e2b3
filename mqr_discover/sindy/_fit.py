"""``mqr-discover fit-sindy``: recover the MQR equations from trajectories and score them.

The pipeline (docs/sindy.md): trajectories in scaled units → optional Gaussian noise on
the states → :class:`~mqr_discover._sindy_model.MQRSindy` (weak form by default, or pysindy
differentiation; STLSQ on a library without exact collinearities, threshold chosen by
cross-validation over trajectories) →
scores against the truth computed from the dataset's parameters → rollouts against the reference
simulator on held-out rollers.
"""

from __future__ import annotations

import json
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

from reference_model import PAM2_PER_AM2

from .._dataset import Dataset, load_dataset
from .._io import atomic_directory
from ._library import STATE, VARIABLES, parse_monomial
from ._metrics import coef_rel_error, per_equation_errors, support_scores
from ._model import MQRSindy, SindySettings
from ._report import format_equations, plot_noise_sweep, plot_rollout, write_json
from ._rollout import HeldOut, held_out_rollers, rollout_errors
from ._truth import true_equations

__all__ = ["SindyFit", "SindySettings", "fit_sindy", "load_scaled_trajectories", "load_sindy"]

FloatArray = NDArray[np.float64]

#: Dataset columns (file units) of the variables, and the factor to the scaled units.
_COLUMNS = (
    ("vx_um_s", 1.0), ("vy_um_s", 1.0), ("mx_Am2", PAM2_PER_AM2), ("my_Am2", PAM2_PER_AM2),
    ("mz_Am2", PAM2_PER_AM2), ("Bx_mT", 1.0), ("By_mT", 1.0), ("dBx_mT_s", 1.0),
    ("dBy_mT_s", 1.0),
)  # fmt: skip

UNITS = {
    "vx": "um/s", "vy": "um/s", "mx": "pAm2 (1e-12 A m^2)", "my": "pAm2", "mz": "pAm2",
    "Bx": "mT", "By": "mT", "dBx": "mT/s", "dBy": "mT/s", "t": "s",
}  # fmt: skip


@dataclass(frozen=True, eq=False)
class SindyFit:
    """A SINDy fit of the five MQR equations, scored against the truth.

    Attributes
    ----------
    model : MQRSindy
        The fitted estimator: ``predict`` gives the rates, ``simulate`` integrates the
        recovered equations in a rotating field.
    feature_names : list of str
        Monomials of the library, then true terms outside it (coefficient 0).
    coefficients, truth : ndarray, shape (5, n_names)
        Recovered and true coefficients in scaled units, rows ``vx vy mx my mz``.
    metrics : dict
        Support precision / recall / F1, coefficient errors (all and per equation), rollout
        errors on held-out rollers.
    thresholds : dict of str to float
        Selected STLSQ threshold per equation.
    differentiation : str
        ``weak`` or the differentiation used.
    noise : float
        Noise fraction added to the states before fitting.
    noise_sweep : DataFrame or None
        One row per noise level (``noise``, ``support_f1``, ``coef_rel_error``, …).
    wall_time_s : float
    diagnostics : dict
        Identifiability diagnostics: condition number, input relations removed from the
        library, weakest collinear groups.
    held_out : HeldOut
        The held-out reference rollouts the model was scored on.
    predictions : ndarray, shape (K, S, 5)
        The model's rollouts of them.
    rollout : ndarray, shape (K,)
        Relative rollout error per held-out roller.
    settings : SindySettings
    seed : int
    data : str
        The dataset fitted.
    """

    model: MQRSindy
    feature_names: list[str]
    coefficients: FloatArray
    truth: FloatArray
    metrics: dict[str, Any]
    thresholds: dict[str, float]
    differentiation: str
    noise: float
    noise_sweep: pd.DataFrame | None
    wall_time_s: float
    diagnostics: dict[str, Any]
    held_out: HeldOut
    predictions: FloatArray
    rollout: FloatArray
    settings: SindySettings
    seed: int
    data: str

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
        lines.append(f"fitted and scored in {self.wall_time_s:.1f} s")
        return "\n".join(lines)

    def equations(self) -> str:
        """``equations.txt``: recovered beside true, term by term."""
        return format_equations(
            self.feature_names,
            self.coefficients,
            self.truth,
            thresholds=[self.thresholds[eq] for eq in STATE],
        )

    def to_dict(self) -> dict[str, Any]:
        """The content of ``sindy.json``."""
        return _payload(self)

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``sindy.json``, ``equations.txt``, ``rollout.png`` (and the noise sweep)
        into the directory ``out``, atomically; :func:`load_sindy` reads it back."""
        inputs = [] if self.data == "<in memory>" else [self.data]  # never replace the input
        with atomic_directory(out, force=force, input_paths=inputs) as staging:
            write_json(staging / "sindy.json", self.to_dict())
            (staging / "equations.txt").write_text(self.equations())
            _plot_median_rollout(self, staging / "rollout.png")
            if self.noise_sweep is not None:
                self.noise_sweep.to_csv(staging / "noise_sweep.csv", index=False)
                plot_noise_sweep(staging / "noise_sweep.png", self.noise_sweep)
        return Path(out)


def load_scaled_trajectories(ds: Dataset) -> tuple[list[FloatArray], list[FloatArray], list[int]]:
    """The dataset's trajectories as arrays in the scaled units (µm, s, pAm2, mT).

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
    noise: float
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
    return _Fit(noise, model, names, coef, truth, metrics, preds, errors)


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
    data: Dataset | str | os.PathLike[str],
    *,
    noise: float = 0.0,
    noise_sweep: Sequence[float] | None = None,
    seed: int = 0,
    settings: SindySettings | None = None,
) -> SindyFit:
    """Recover the five MQR equations from a dataset's trajectories and score the recovery.

    Parameters
    ----------
    data : Dataset or path
        A dataset with trajectories (``mqr-discover generate --preset sindy``), in memory or
        its directory.
    noise : float
        Gaussian noise added to the states before fitting, as a fraction of each state
        variable's standard deviation.
    noise_sweep : sequence of float, optional
        Also fit (and score) at each of these noise fractions.
    seed : int
        Seeds the noise, the cross-validation folds and the held-out rollers.
    settings : SindySettings, optional

    Returns
    -------
    SindyFit
        ``save(dir)`` writes ``sindy.json``, ``equations.txt`` and ``rollout.png``.

    Raises
    ------
    ValueError
        Bad options, or a dataset that is missing, has no trajectories or too short ones.
    """
    start = time.perf_counter()
    _check_inputs(noise, noise_sweep, seed)
    settings = settings or SindySettings()
    ds = data if isinstance(data, Dataset) else load_dataset(data, need_trajectories=True)
    z, t, ids = load_scaled_trajectories(ds)
    truth_terms = true_equations(ds.params)
    noise_seed, cv_seed, held_seed = np.random.SeedSequence(seed).spawn(3)
    rollers = ds.rollers[ds.rollers["roller_id"].isin(ids)]
    held_int = int(np.random.default_rng(held_seed).integers(2**31, 2**32))
    held = held_out_rollers(ds, rollers, held_int)
    seeds = (noise_seed, cv_seed)
    fit = _fit_and_score(z, t, truth_terms, held, settings, noise, seeds)
    model = fit.model
    # The error floor: the true equations integrated the same way (scoring only).
    floor = None
    if not fit.metrics["true_terms_outside_library"]:
        floor_errors, _ = rollout_errors(model, held, fit.truth[:, : len(model.feature_names_)])
        floor = float(np.mean(floor_errors))
    fit.metrics["rollout_rel_error_true_model"] = floor
    sweep = None
    if noise_sweep is not None:
        sweep = pd.DataFrame(
            [
                _sweep_row(_fit_and_score(z, t, truth_terms, held, settings, float(v), seeds))
                for v in noise_sweep
            ]
        )
    return SindyFit(
        model=model,
        feature_names=fit.names,
        coefficients=fit.coef,
        truth=fit.truth,
        metrics=fit.metrics,
        thresholds={eq: float(v) for eq, v in zip(STATE, model.threshold_, strict=True)},
        differentiation=model.differentiation_,
        noise=float(noise),
        noise_sweep=sweep,
        wall_time_s=time.perf_counter() - start,
        diagnostics=model.diagnostics_,
        held_out=held,
        predictions=fit.predictions,
        rollout=fit.rollout,
        settings=settings,
        seed=int(seed),
        data=ds.name,
    )


def _sweep_row(s: _Fit) -> dict[str, Any]:
    return {
        "noise": s.noise,
        "support_f1": s.metrics["support_f1"],
        "support_precision": s.metrics["support_precision"],
        "support_recall": s.metrics["support_recall"],
        "coef_rel_error": s.metrics["coef_rel_error"],
        "rollout_rel_error": s.metrics["rollout_rel_error"],
        "rollout_rel_error_max": s.metrics["rollout_rel_error_max"],
        "n_terms": s.metrics["n_recovered_terms"],
        "differentiation": s.model.differentiation_,
    }


def _payload(fit: SindyFit) -> dict[str, Any]:
    model, held = fit.model, fit.held_out
    return {
        "feature_names": fit.feature_names,
        "equations": list(STATE),
        "variables": list(VARIABLES),
        "units": UNITS,
        "coefficients": {eq: fit.coefficients[i].tolist() for i, eq in enumerate(STATE)},
        "truth": {eq: fit.truth[i].tolist() for i, eq in enumerate(STATE)},
        "feature_exponents": [list(parse_monomial(n)) for n in fit.feature_names],
        "state_scale": dict(zip(STATE, model.state_scale_.tolist(), strict=True)),
        "metrics": fit.metrics,
        "diagnostics": fit.diagnostics,
        "selection": {
            "rule": fit.settings.selection,
            "thresholds": list(fit.settings.thresholds),
            "selected_threshold": fit.thresholds,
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
                    "m0_pAm2": (held.initial.m0_Am2[k] * PAM2_PER_AM2).tolist(),
                    "rel_error": float(fit.rollout[k]),
                }
                for k in range(len(held.initial))
            ],
            "error_definition": "||(X - X_ref)/s||_F / ||X_ref/s||_F over the window, s the "
            "training std of each state variable; rollout_rel_error is the mean over rollers",
        },
        "settings": {
            **fit.settings.to_dict(),
            "noise": fit.noise,
            "seed": fit.seed,
            "data": fit.data,
            "differentiation_used": model.differentiation_,
            "noise_estimate": dict(zip(STATE, model.noise_estimate_.tolist(), strict=True)),
            "n_samples": model.n_samples_,
        },
        "noise_sweep": None if fit.noise_sweep is None else fit.noise_sweep.to_dict("records"),
        "wall_time_s": round(fit.wall_time_s, 2),
    }


def _plot_median_rollout(fit: SindyFit, path: Path) -> None:
    held, k = fit.held_out, int(np.argsort(fit.rollout)[len(fit.rollout) // 2])
    plot_rollout(
        path,
        held.t_s,
        held.states[k],
        fit.predictions[k],
        title=(
            f"Held-out roller (median of {len(fit.rollout)}): f = "
            f"{held.initial.frequency_hz[k]:g} Hz, B0 = {held.initial.field_mT[k]:g}"
            f" mT, v0 = {held.initial.v0_um_s[k]:.0f} µm/s; rel. error "
            f"{fit.rollout[k]:.1e} (noise {100 * fit.noise:g} %)"
        ),
    )


def load_sindy(path: str | os.PathLike[str]) -> MQRSindy:
    """The fitted model saved by :meth:`SindyFit.save` (``sindy.json`` in ``path``).

    Returns
    -------
    MQRSindy
        With ``feature_names_``, ``exponents_``, ``coef_`` and ``state_scale_`` restored, so
        that ``predict`` and ``simulate`` work as on the fitted original.

    Raises
    ------
    ValueError
        For a missing or malformed ``sindy.json``.
    """
    path = Path(path)
    file = path / "sindy.json" if path.is_dir() else path
    try:
        payload = json.loads(file.read_text())
        names = list(payload["feature_names"])
        coef = np.array([payload["coefficients"][eq] for eq in STATE], dtype=np.float64)
        scale = np.array([payload["state_scale"][eq] for eq in STATE], dtype=np.float64)
        exponents = np.array([parse_monomial(n) for n in names], dtype=np.int64)
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{file} is not a sindy.json written by fit-sindy: {exc}") from exc
    if coef.shape != (len(STATE), len(names)) or not np.all(np.isfinite(coef)):
        raise ValueError(f"{file}: coefficients do not match the feature names")
    return MQRSindy.from_coefficients(names, exponents, coef, scale)
