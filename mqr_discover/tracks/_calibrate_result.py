"""The result of :func:`~mqr_discover.tracks.calibrate_from_tracks`: the calibrated ratios with
their intervals, each round, each particle's outcome, ``calibration.json`` and
``calibration.png``."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from reference_model import RollerParameters

from .._io import atomic_directory, package_version, utc_now, write_json
from .._stats import CONFIDENCE
from ..calibration._result import CALIBRATION_FILE
from ._result import read_files
from ._settings import CalibratedOrientation

if TYPE_CHECKING:
    from ._calibrate import TracksCalibrationSettings

FIGURE_FILE = "calibration.png"


@dataclass(frozen=True)
class RatioEstimate:
    """One ratio's estimate, interval and profile.

    Attributes
    ----------
    name : str — ``"mu_perp/mu_r"`` or ``"mu_t/mu_r"``
    value : float — at the minimum of χ²
    low, high : float — the reported 95 % interval: the union of the profile's, the
        bootstrap's and the robust one
    profile_low, profile_high : float — where the profile rises by the threshold
    bootstrap_low, bootstrap_high : float — percentile interval of the bootstrap over
        particles (NaN without a bootstrap)
    robust_low, robust_high : float — the sandwich interval over particles, with Student's t
        at the effective number of particles less one
    effective_particles : float — (Σ wᵢ)² / Σ wᵢ², wᵢ each particle's share of the ratio's
        information (few: the ratio rests on a few particles)
    standard_error : float — of the log ratio, from the curvature at the minimum
    profile_values : list of float — ratios of the profile points
    profile_delta_chi2 : list of float — χ² above the profile's minimum at each, every other
        unknown re-fitted
    bounded : bool — the profile stays below the threshold at an end of its walk (the interval
        is wider than given)
    """

    name: str
    value: float
    low: float
    high: float
    profile_low: float
    profile_high: float
    bootstrap_low: float
    bootstrap_high: float
    robust_low: float
    robust_high: float
    effective_particles: float
    standard_error: float
    profile_values: list[float]
    profile_delta_chi2: list[float]
    bounded: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON types."""
        return {
            "value": self.value,
            "interval": [self.low, self.high],
            "confidence": CONFIDENCE,
            "profile_interval": [self.profile_low, self.profile_high],
            "bootstrap_interval": [self.bootstrap_low, self.bootstrap_high],
            "robust_interval": [self.robust_low, self.robust_high],
            "effective_particles": self.effective_particles,
            "standard_error_log": self.standard_error,
            "interval_reaches_profile_end": self.bounded,
            "profile": {"values": self.profile_values, "delta_chi2": self.profile_delta_chi2},
        }


@dataclass(frozen=True)
class Round:
    """One round of the fit (shared unknowns, then the particles fitted again).

    Attributes
    ----------
    window : int — continuation window (1 = the shortest)
    fraction : float — of the tracks' fitting window
    round : int — within the window
    ratios : list of float — μ_⊥/μ_r, μ̃_t/μ_r after the round
    phase_corrections_deg : list of float — per recording [deg]
    n_informing : int — particles that informed the shared unknowns
    n_consistent : int — particles fitted within the inlier factor × noise after the round
    n_particles : int
    n_refitted : int — particles fitted again from random starts
    n_improved : int — of which a new state fits better
    lm_steps : int — Levenberg–Marquardt iterations
    """

    window: int
    fraction: float
    round: int
    ratios: list[float]
    phase_corrections_deg: list[float]
    n_informing: int
    n_consistent: int
    n_particles: int
    n_refitted: int
    n_improved: int
    lm_steps: int

    def line(self, n_windows: int) -> str:
        """The progress line of the round."""
        phases = ""
        if self.phase_corrections_deg and any(p != 0 for p in self.phase_corrections_deg):
            phases = (
                "; phase corrections "
                + ", ".join(f"{p:+.3g}" for p in self.phase_corrections_deg)
                + " deg"
            )
        return (
            f"window {self.window}/{n_windows} ({100 * self.fraction:g} %), round {self.round}: "
            f"{self.n_informing} of {self.n_particles} particles inform; {self.lm_steps} LM "
            f"steps -> mu_perp/mu_r {self.ratios[0]:.4g}, mu_t/mu_r {self.ratios[1]:.4g}"
            f"{phases}; {self.n_refitted} fitted again ({self.n_improved} better); "
            f"{self.n_consistent} now consistent"
        )


@dataclass(frozen=True)
class ParticleOutcome:
    """One particle's part in the calibration.

    Attributes
    ----------
    recording : int — index of its tracks directory
    particle : int
    chi2 : float — at the calibrated ratios, over the final window
    n : int — residuals (two per position)
    chi2_per_dof : float
    informs : bool — it informed the final fit
    reason : str or None — why not
    state : dict — its state at the calibrated ratios in the file units with standard errors
        that include the shared unknowns' uncertainty (``m0_norm_Am2``, ``m0_norm_err_Am2``,
        ``m0_elevation_deg``, …)
    """

    recording: int
    particle: int
    chi2: float
    n: int
    chi2_per_dof: float
    informs: bool
    reason: str | None
    state: dict[str, float]


@dataclass(frozen=True, eq=False)
class TracksCalibrationResult:
    """Outcome of :func:`~mqr_discover.tracks.calibrate_from_tracks`.

    Attributes
    ----------
    parameters : RollerParameters — calibrated (μ_r held, the ratios fitted)
    start : RollerParameters — the tracks' parameters
    ratios : list of RatioEstimate
    phases : list of dict — per recording: path, frequency, field, the phase the tracks used
        and the calibrated one with its standard error
    chi2, dof, scale : float — χ² of the informing particles, its degrees of freedom,
        max(1, χ²/dof) (the intervals' inflation)
    threshold : float — the profile's Δχ² at the interval's ends
    rounds : list of Round
    particles : list of ParticleOutcome
    n_particles, n_inliers : int
    sources : list of str — the tracks directories
    settings : TracksCalibrationSettings
    warnings : list of str — what the data say about the result (a bootstrap wider than the
        profile, an interval reaching the end of its profile, the time budget)
    wall_time_s : float
    command : str or None
    shared_names : list of str — the free shared unknowns, in the order of the covariance
    shared_covariance : list of list of float — their covariance (log ratios, phase
        corrections [deg])
    """

    parameters: RollerParameters
    start: RollerParameters
    ratios: list[RatioEstimate]
    phases: list[dict[str, Any]]
    chi2: float
    dof: int
    scale: float
    threshold: float
    rounds: list[Round]
    particles: list[ParticleOutcome]
    n_particles: int
    n_inliers: int
    sources: list[str]
    settings: TracksCalibrationSettings
    warnings: list[str]
    wall_time_s: float
    command: str | None = None
    shared_names: list[str] = dataclasses.field(default_factory=list)
    shared_covariance: list[list[float]] = dataclasses.field(default_factory=list)

    @property
    def chi2_per_dof(self) -> float:
        """χ²/dof of the final fit."""
        return self.chi2 / max(self.dof, 1)

    def summary(self) -> str:
        """The lines the command line prints."""
        lines = [
            f"calibrated from {self.n_particles} tracked particle(s) in {len(self.sources)} "
            f"recording(s) in {len(self.rounds)} round(s); the {self.n_inliers} fitted within "
            f"their noise inform the ratios (chi2/dof {self.chi2_per_dof:.4g}; left out: see "
            "calibration.json 'particles')"
        ]
        for r in self.ratios:
            lines.append(
                f"  {r.name} = {r.value:.4g}  ({100 * CONFIDENCE:g} % interval {r.low:.4g} - "
                f"{r.high:.4g}; profile {r.profile_low:.4g} - {r.profile_high:.4g}"
                + (
                    f", bootstrap {r.bootstrap_low:.4g} - {r.bootstrap_high:.4g})"
                    if math.isfinite(r.bootstrap_low)
                    else ")"
                )
            )
        for ph in self.phases:
            if ph["phase_source"] == "fitted":
                lines.append(
                    f"  field phase of {ph['path']}: {ph['phase_deg']:.4g} +/- "
                    f"{ph['phase_err_deg']:.2g} deg (tracks used {ph['tracks_phase_deg']:.4g})"
                )
        p = self.parameters
        lines.append(
            f"  mu_r held at {p.mu_r:.4g} (the tracks' own; tracks fix ratios only: "
            f"(m0, mu_r, mu_perp, mu_t) -> (m0/k, k mu_r, k mu_perp, k mu_t) changes nothing) -> "
            f"mu_perp {p.mu_perp:.4g}, mu_t {p.mu_t:.4g} 1/(N m s)"
        )
        lines.extend(f"warning: {w}" for w in self.warnings)
        lines.append(
            "next: tracks --parameters calibration.json on each recording (labels and states "
            "at the calibrated ratios)"
        )
        lines.append(f"wall time {self.wall_time_s:.1f} s")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The content of ``calibration.json``; its ``parameters`` feed ``--parameters``."""
        return {
            "kind": "mqr-discover calibrate --tracks",
            "version": package_version(),
            "created_utc": utc_now(),
            "parameters": dataclasses.asdict(self.parameters),
            "units": {
                "radius_m": "m",
                "field_T": "T",
                "mu_r": "1/(N m s)",
                "mu_perp": "1/(N m s)",
                "mu_t": "1/(N m s)",
            },
            "convention": (
                "mu_r is held at the tracks' own value; tracks determine the ratios "
                "mu_perp/mu_r and mu_t/mu_r only, because (m0, mu_r, mu_perp, mu_t) -> "
                "(m0/k, k mu_r, k mu_perp, k mu_t) leaves every trajectory unchanged"
            ),
            "start_parameters": dataclasses.asdict(self.start),
            "ratios": {r.name: r.to_dict() for r in self.ratios},
            "phases": self.phases,
            "shared_covariance": {"names": self.shared_names, "matrix": self.shared_covariance},
            "fit": {
                "chi2": self.chi2,
                "dof": self.dof,
                "chi2_per_dof": self.chi2_per_dof,
                "scale": self.scale,
                "threshold_delta_chi2": self.threshold,
                "n_particles": self.n_particles,
                "n_inliers": self.n_inliers,
            },
            "rounds": [dataclasses.asdict(r) for r in self.rounds],
            "particles": [dataclasses.asdict(p) for p in self.particles],
            "tracks": self.sources,
            "settings": dataclasses.asdict(self.settings),
            "warnings": self.warnings,
            "wall_time_s": self.wall_time_s,
            "command": self.command,
        }

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``calibration.json`` and ``calibration.png`` into the directory ``out``
        (atomically; never over one of the tracks directories it read). Returns ``out``."""
        from ._calibrate_figure import plot_calibration

        with atomic_directory(out, force=force, input_paths=read_files(self.sources)) as staging:
            write_json(staging / CALIBRATION_FILE, self.to_dict())
            plot_calibration(self, staging / FIGURE_FILE)
        return Path(out)


def read_ratio_covariance(
    path: str | os.PathLike[str],
) -> tuple[tuple[float, float], tuple[float, float]] | None:
    """The covariance of (ln μ_⊥/μ_r, ln μ̃_t/μ_r) in a ``calibrate --tracks``
    ``calibration.json``, or None for any other parameter file.

    Raises
    ------
    InputError
        For a ``calibrate --tracks`` file whose covariance is missing or malformed.
    """
    from reference_model import InputError

    from .._io import read_json

    payload = read_json(path, what="parameter file")
    if not isinstance(payload, dict) or payload.get("kind") != "mqr-discover calibrate --tracks":
        return None
    try:
        block = payload["shared_covariance"]
        names, matrix = block["names"], block["matrix"]
        if names[:2] != ["ln mu_perp/mu_r", "ln mu_t/mu_r"]:
            raise ValueError(f"names {names[:2]}")
        c = [[float(matrix[i][j]) for j in range(2)] for i in range(2)]
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise InputError(
            f"{path}: its shared_covariance of the ratios is missing or malformed ({exc})"
        ) from None
    off = 0.5 * (c[0][1] + c[1][0])  # symmetric to rounding: made exactly so
    return ((c[0][0], off), (off, c[1][1]))


def read_calibrated_orientations(path: str | os.PathLike[str]) -> tuple[CalibratedOrientation, ...]:
    """The recordings' orientations in a ``calibrate --tracks`` ``calibration.json`` (each
    with the digest of its table), or none for any other parameter file (or recordings
    analysed by a version that recorded no digest).

    Raises
    ------
    InputError
        For a ``calibrate --tracks`` file whose phases are malformed.
    """
    from reference_model import InputError

    from .._io import read_json

    payload = read_json(path, what="parameter file")
    if not isinstance(payload, dict) or payload.get("kind") != "mqr-discover calibrate --tracks":
        return ()
    out = []
    try:
        for ph in payload["phases"]:
            digest = ph.get("table_digest")
            if not isinstance(digest, str):
                continue
            err = ph["phase_err_deg"]
            if not (isinstance(err, float | int) and math.isfinite(err)):
                continue  # a phase the fit could not constrain: tracks fits it again
            out.append(
                CalibratedOrientation(digest, str(ph["y_axis"]), float(ph["phase_deg"]), err)
            )
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"{path}: its phases are missing or malformed ({exc})") from None
    return tuple(out)
