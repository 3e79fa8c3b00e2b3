"""The result of ``fit-sindy`` (:class:`SindyFit`) and reading a saved one back
(:func:`load_sindy`)."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import InputError, RollerParameters

from .._io import atomic_directory, read_json, write_json
from ._estimate import Estimate
from ._figure import plot_noise_sweep, plot_rollout
from ._library import STATE, parse_monomial
from ._model import MQRSindy
from ._report import format_equations, payload, summary_lines
from ._rollout import DataRollouts, HeldOut
from ._settings import SindySettings

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SindyFit:
    """A SINDy fit of the five MQR equations: the recovered model, the mobilities it implies,
    and, against a claimed truth, its check and the scores.

    Attributes
    ----------
    model : MQRSindy
        The fitted estimator: ``predict`` gives the rates, ``simulate`` integrates the
        recovered equations in a rotating field, ``initial_state`` builds its start.
    feature_names : list of str
        Monomials of the library, then true terms outside it (coefficient 0).
    coefficients : ndarray, shape (5, n_names)
        Recovered coefficients in scaled units, rows ``vx vy mx my mz``.
    truth : ndarray, shape (5, n_names), or None
        The claimed truth (None with ``truth="none"`` or a manifest that states none).
    inclusion : ndarray, shape (5, n_names)
        Each term's inclusion probability over the bootstrap resamples of the trajectories.
    metrics : dict
        Against a truth: support precision / recall / F1, coefficient errors (all and per
        equation), rollout errors on held-out rollers of the reference simulator. Always: the
        number of terms and the rollout error against the data's own trajectories.
    thresholds : dict of str to float
        Selected STLSQ threshold per equation.
    differentiation : str
    noise : float
        Noise fraction added to the states before fitting.
    noise_sweep : DataFrame or None
        One row per noise level.
    wall_time_s : float
    diagnostics : dict
        Condition numbers, input relations removed from the library, weakest collinear groups.
    held_out : HeldOut or None
        Held-out reference rollouts (with a claimed truth).
    predictions : ndarray, shape (K, S, 5), or None
    rollout : ndarray, shape (K,), or None
    data_rollouts : DataRollouts
    estimated : Estimate
        μ_r, μ_⊥, μ̃_t (the roller model's structure fitted to the data's rates), with
        bootstrap intervals.
    truth_check : dict or None
        The claim against the data (``consistent`` and the evidence).
    truth_mode : {"manifest", "none"}
    claimed : RollerParameters or None
    warnings : list of str
        What the data cannot support (few samples per window, conditioning, trajectories).
    settings : SindySettings
    seed : int
    data : str
        The dataset fitted.
    """

    model: MQRSindy
    feature_names: list[str]
    coefficients: FloatArray
    truth: FloatArray | None
    inclusion: FloatArray
    metrics: dict[str, Any]
    thresholds: dict[str, float]
    differentiation: str
    noise: float
    noise_sweep: pd.DataFrame | None
    wall_time_s: float
    diagnostics: dict[str, Any]
    held_out: HeldOut | None
    predictions: FloatArray | None
    rollout: FloatArray | None
    data_rollouts: DataRollouts
    estimated: Estimate
    truth_check: dict[str, Any] | None
    truth_mode: str
    claimed: RollerParameters | None
    warnings: list[str]
    settings: SindySettings
    seed: int
    data: str

    def summary(self) -> str:
        """The lines the command line prints."""
        return "\n".join(summary_lines(self))

    def equations(self) -> str:
        """``equations.txt``: recovered beside the claimed truth (if any), term by term, with
        each term's inclusion probability."""
        return format_equations(
            self.feature_names,
            self.coefficients,
            self.truth,
            self.inclusion,
            thresholds=[self.thresholds[eq] for eq in STATE],
        )

    def to_dict(self) -> dict[str, Any]:
        """The content of ``sindy.json``."""
        return payload(self)

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``sindy.json``, ``equations.txt``, ``rollout.png`` (and the noise sweep) into
        the directory ``out``, atomically; :func:`load_sindy` reads the model back."""
        inputs = [] if self.data == "<in memory>" else [self.data]  # never replace the input
        with atomic_directory(out, force=force, input_paths=inputs) as staging:
            write_json(staging / "sindy.json", self.to_dict(), indent=1)
            (staging / "equations.txt").write_text(self.equations())
            self._plot_rollout(staging / "rollout.png")
            if self.noise_sweep is not None:
                self.noise_sweep.to_csv(staging / "noise_sweep.csv", index=False)
                plot_noise_sweep(staging / "noise_sweep.png", self.noise_sweep)
        return Path(out)

    def _plot_rollout(self, path: Path) -> None:
        if self.held_out is not None and self.rollout is not None and self.predictions is not None:
            held, k = self.held_out, int(np.argsort(self.rollout)[len(self.rollout) // 2])
            plot_rollout(
                path,
                held.t_s,
                held.states[k],
                self.predictions[k],
                title=(
                    f"Held-out roller (median of {len(self.rollout)}): f = "
                    f"{held.initial.frequency_hz[k]:g} Hz, B0 = {held.initial.field_mT[k]:g}"
                    f" mT; rel. error {self.rollout[k]:.1e} (noise {100 * self.noise:g} %)"
                ),
                reference_label="reference simulator (claimed parameters)",
            )
            return
        r = self.data_rollouts
        k = int(np.argsort(r.errors)[len(r.errors) // 2])
        plot_rollout(
            path,
            r.t_s[k],
            r.states[k],
            r.predictions[k],
            title=(
                f"Roller {r.roller_ids[k]} of the data (median of {len(r.errors)}): rel. error "
                f"{r.errors[k]:.1e} (noise {100 * self.noise:g} %)"
            ),
            reference_label="data",
        )


def load_sindy(path: str | os.PathLike[str]) -> MQRSindy:
    """The fitted model saved by :meth:`SindyFit.save` (``sindy.json`` in ``path``).

    Returns
    -------
    MQRSindy
        With ``feature_names_``, ``exponents_``, ``coef_`` and ``state_scale_`` restored, so
        that ``predict``, ``simulate`` and ``initial_state`` work as on the fitted original.

    Raises
    ------
    InputError
        For a missing or malformed ``sindy.json``.
    """
    path = Path(path)
    file = path / "sindy.json" if path.is_dir() else path
    payload_ = read_json(file, what="sindy.json", max_bytes=64 << 20)
    try:
        names = list(payload_["feature_names"])
        coef = np.array([payload_["coefficients"][eq] for eq in STATE], dtype=np.float64)
        scale = np.array([payload_["state_scale"][eq] for eq in STATE], dtype=np.float64)
        exponents = np.array([parse_monomial(n) for n in names], dtype=np.int64)
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"{file} is not a sindy.json written by fit-sindy: {exc}") from exc
    if coef.shape != (len(STATE), len(names)) or not np.all(np.isfinite(coef)):
        raise InputError(f"{file}: coefficients do not match the feature names")
    return MQRSindy.from_coefficients(names, exponents, coef, scale)


__all__ = ["SindyFit", "SindySettings", "load_sindy"]
