"""``mqr-discover calibrate --tracks``: the mobility ratios μ_⊥/μ_r and μ̃_t/μ_r from tracked
rollers, fitted jointly with every particle's initial state, with profile intervals.

Tracks fix ratios only. The model is unchanged by (m0, μ_r, μ_⊥, μ̃_t) → (m0/k, k μ_r, k μ_⊥,
k μ̃_t): the same trajectories, with moments k times smaller. The convention here holds μ_r at
the value the tracks were analysed with (their manifest's parameters); the calibrated
``parameters`` then give the same trajectories as any other μ_r with the moments rescaled, so
labels and fits do not depend on the convention, and only the moments' scale does.

The fit (``mqr_discover.tracks._joint``): the ratios start at the tracks' own parameters and
are moved by Levenberg–Marquardt steps on the ratios and every state together (a Schur
complement for the ratios), over windows that double up to ``window_fraction`` of the tracks'
fitting window (continuation: short windows have a wide basin); at each window the particles
that the model does not fit within 1.5 x their noise are fitted again from random starts at the
current ratios, and only the particles it fits inform the ratios. The final fit uses the
particles whose χ² is below its 99.9 % quantile. The profiled χ² (every state fitted on its own
at given ratios) is then minimised by Newton steps on quadratic models through points where it
was evaluated; each ratio's interval is where it stays within χ²₁(0.95) x max(1, χ²/dof) of the
minimum, the other ratio re-fitted, each end evaluated and corrected by one secant step.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2 as chi2_dist

from reference_model import InputError, RollerParameters

from .._inputs import read_parameters
from .._io import (
    atomic_directory,
    package_version,
    read_json,
    read_table,
    utc_now,
    write_json,
)
from ..tracks._infer import FitFailedError, fit_track, speed_bound
from ..tracks._joint import (
    RATIO_NAMES,
    Group,
    JointParticle,
    chi2_per_particle,
    lm,
    margin_steps,
    ratio_params,
    refine_states,
)
from ..tracks._model import Drive, rotation
from ..tracks._settings import InferSettings

FloatArray = NDArray[np.float64]

CALIBRATION_FILE = "calibration.json"
#: Coverage of the profile intervals.
CONFIDENCE = 0.95
#: Rounds of (joint fit, particles fitted again) per window at most.
MAX_SWEEPS = 3
#: The final fit's particles: χ² below this quantile of its distribution for their residuals.
FINAL_QUANTILE = 0.999
#: Newton steps on the profiled χ² at most.
POLISH_ROUNDS = 6
#: A sweep that moves no ln ratio by more than this, and improves no particle, ends a window.
RATIO_TOLERANCE = 1e-3
_STATE = ("m0_x_Am2", "m0_y_Am2", "m0_z_Am2")


@dataclass(frozen=True)
class TracksCalibrationSettings:
    """How the ratios are fitted.

    Attributes
    ----------
    inlier_factor : float — particles with rms <= this x noise inform the ratios
    window_fraction : float — the ratios are fitted over this fraction of each particle's
        fitting window (default a half: 1.5 s of the default 3 s). Over longer windows the
        likelihood of the chaotic particles becomes rugged (a 0.3 % change of a ratio can throw
        a particle out of its basin), which pins the ratios to the basins found: measured on
        180 rollers (bench/tracks_calibrate.py), μ_⊥/μ_r came out 0.2 % high over 3 s, outside
        its interval, and within it over 1.5 s
    n_windows : int — continuation windows, doubling up to ``window_fraction``
    n_starts : int — random starts when a particle is fitted again at new ratios
    max_particles : int — particles used at most (the longest first)
    seed : int — seeds the starts
    max_seconds : float — time budget [s]: past it the fit stops where it is and says so
    """

    inlier_factor: float = 1.5
    window_fraction: float = 0.5
    n_windows: int = 2
    n_starts: int = 64
    max_particles: int = 2000
    seed: int = 0
    max_seconds: float = 3600.0

    def __post_init__(self) -> None:
        if not 0.05 <= self.window_fraction <= 1.0:
            raise InputError(
                f"window_fraction must be from 0.05 to 1, got {self.window_fraction!r}"
            )
        if not 1.0 <= self.inlier_factor <= 100.0:
            raise InputError(f"inlier_factor must be from 1 to 100, got {self.inlier_factor!r}")
        for name, low, high in (
            ("n_windows", 1, 6), ("n_starts", 1, 4096),
            ("max_particles", 1, 100_000),
        ):  # fmt: skip
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise InputError(
                    f"{name} must be a whole number from {low} to {high}, got {value!r}"
                )
        if not 0 < self.max_seconds <= 1e6:
            raise InputError(f"max_seconds must be in (0, 1e6] s, got {self.max_seconds!r}")


@dataclass(frozen=True)
class RatioEstimate:
    """One ratio's estimate and profile.

    Attributes
    ----------
    name : str — ``"mu_perp/mu_r"`` or ``"mu_t/mu_r"``
    value : float
    low, high : float — profile interval at :data:`CONFIDENCE`
    profile_values : list of float — ratios of the profile
    profile_delta_chi2 : list of float — χ² above the best, re-fitted at each
    bounded : bool — the interval is wider than given (reserved; always False here)
    """

    name: str
    value: float
    low: float
    high: float
    profile_values: list[float]
    profile_delta_chi2: list[float]
    bounded: bool


@dataclass(frozen=True, eq=False)
class TracksCalibrationResult:
    """Outcome of :func:`calibrate_from_tracks`.

    Attributes
    ----------
    parameters : RollerParameters — calibrated (μ_r held, the ratios fitted)
    start : RollerParameters — the tracks' parameters
    ratios : list of RatioEstimate
    chi2, dof, scale : float — χ² of the informing particles, its degrees of freedom,
        max(1, χ²/dof) (the intervals' inflation)
    n_particles, n_inliers : int
    per_recording : list of dict — per tracks directory: path, frequency, particles, inliers
    per_particle : list of dict — recording, particle, χ², number of residuals n, inlier
    sources : list of str — the tracks directories
    settings : TracksCalibrationSettings
    stopped : str or None — why the fit stopped early (time budget), else None
    wall_time_s : float
    """

    parameters: RollerParameters
    start: RollerParameters
    ratios: list[RatioEstimate]
    chi2: float
    dof: int
    scale: float
    n_particles: int
    n_inliers: int
    per_recording: list[dict[str, Any]]
    per_particle: list[dict[str, Any]]
    sources: list[str]
    settings: TracksCalibrationSettings
    stopped: str | None
    wall_time_s: float
    command: str | None = None

    def summary(self) -> str:
        """The lines the command line prints."""
        lines = [
            f"calibrated from {self.n_particles} tracked particle(s) in {len(self.sources)} "
            f"recording(s); the {self.n_inliers} whose fit is consistent with their noise "
            f"(chi2 below its {100 * FINAL_QUANTILE:g} % quantile) inform the ratios "
            f"(chi2/dof {self.chi2 / max(self.dof, 1):.3g})"
        ]
        for r in self.ratios:
            lines.append(
                f"  {r.name} = {r.value:.4g}  ({100 * CONFIDENCE:g} % profile interval "
                f"{r.low:.4g} - {r.high:.4g}{'; wider: the profile ends inside it' if r.bounded else ''})"
            )
        p = self.parameters
        lines.append(
            f"  mu_r held at {p.mu_r:.4g} (the tracks' own; tracks fix ratios only: "
            f"(m0, mu_r, mu_perp, mu_t) -> (m0/k, k mu_r, k mu_perp, k mu_t) changes nothing) -> "
            f"mu_perp {p.mu_perp:.4g}, mu_t {p.mu_t:.4g} 1/(N m s)"
        )
        if self.stopped:
            lines.append(f"warning: {self.stopped}")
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
            "ratios": {
                r.name: {
                    "value": r.value,
                    "interval": [r.low, r.high],
                    "confidence": CONFIDENCE,
                    "interval_reaches_profile_end": r.bounded,
                    "profile": {"values": r.profile_values, "delta_chi2": r.profile_delta_chi2},
                }
                for r in self.ratios
            },
            "fit": {
                "chi2": self.chi2,
                "dof": self.dof,
                "scale": self.scale,
                "threshold_delta_chi2": float(chi2_dist.ppf(CONFIDENCE, 1)) * self.scale,
                "n_particles": self.n_particles,
                "n_inliers": self.n_inliers,
                "per_recording": self.per_recording,
                "per_particle": self.per_particle,
            },
            "tracks": self.sources,
            "settings": dataclasses.asdict(self.settings),
            "stopped": self.stopped,
            "wall_time_s": self.wall_time_s,
            "command": self.command,
        }

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``calibration.json`` into the directory ``out`` (atomically; never over one of
        the tracks directories it read). Returns ``out``."""
        inputs = [
            Path(s) / name
            for s in self.sources
            for name in ("manifest.json", "tracks.parquet", "positions.parquet")
        ]
        with atomic_directory(out, force=force, input_paths=inputs) as staging:
            write_json(staging / CALIBRATION_FILE, self.to_dict())
        return Path(out)


@dataclass(eq=False)
class _Recording:
    path: str
    drive: Drive
    particles: list[JointParticle] = field(default_factory=list)
    window_frames: int = 0


def _read_recording(
    path: str | os.PathLike[str], index: int
) -> tuple[_Recording, RollerParameters]:
    """One ``tracks --infer`` output directory."""
    base = Path(path)
    where = f"--tracks {base}"
    if not base.is_dir():
        raise InputError(f"{where}: not a directory (give a tracks --infer output directory)")
    manifest = read_json(base / "manifest.json", what="tracks manifest")
    if not isinstance(manifest, dict) or manifest.get("kind") != "mqr-discover tracks":
        raise InputError(f"{where}: manifest.json is not that of mqr-discover tracks")
    try:
        params = read_parameters(base / "manifest.json")
        settings = manifest["settings"]
        dt = float(settings["frame_interval_s"])
        frequency = float(settings["frequency_hz"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: manifest.json lacks the tracks settings ({exc})") from exc
    positions_path = base / "positions.parquet"
    if not positions_path.exists():
        raise InputError(
            f"{where} has no positions.parquet: run tracks with --infer (this version)"
        )
    table = read_table(base / "tracks.parquet", what="tracks table")
    pos = read_table(positions_path, what="positions table")
    needed = {
        "particle", "first_frame", "noise_um", "start_phase_deg", "field_mT", "fit_window_frames",
        "mean_speed_um_s", *_STATE, "v0_um_s", "psi_deg",
    }  # fmt: skip
    missing = sorted(needed - set(table.columns))
    if missing or not {"particle", "frame", "x_um", "y_um"} <= set(pos.columns):
        raise InputError(
            f"{where}: tracks.parquet lacks {', '.join(missing) or 'nothing'} or positions.parquet its columns: run tracks with --infer"
        )
    fields = table["field_mT"].to_numpy(np.float64)
    if len(table) == 0 or not np.all(fields == fields[0]):
        raise InputError(f"{where}: no particle, or more than one field, in tracks.parquet")
    drive = Drive(frequency, float(fields[0]), dt, params)
    rec = _Recording(str(base), drive)
    groups = dict(tuple(pos.groupby("particle")))
    for row in table.itertuples(index=False):
        pid = int(row.particle)
        if pid not in groups:
            continue
        g = groups[pid].sort_values("frame")
        frames = g["frame"].to_numpy(np.int64) - int(row.first_frame)
        window = int(row.fit_window_frames)
        keep = frames < window
        data = g[["x_um", "y_um"]].to_numpy(np.float64)[keep]
        if (
            keep.sum() < 8
            or not np.all(np.isfinite(data))
            or not np.isfinite(row.noise_um)
            or row.noise_um <= 0
        ):
            continue
        field_frame = np.array(
            [row.m0_x_Am2, row.m0_y_Am2, row.m0_z_Am2, row.v0_um_s * np.cos(np.radians(row.psi_deg)),
             row.v0_um_s * np.sin(np.radians(row.psi_deg))], dtype=np.float64,
        )  # fmt: skip
        field_frame[:3] *= 1e12  # pA m²
        back = rotation(-float(row.start_phase_deg))
        theta = field_frame.copy()
        theta[0:2] = back @ field_frame[0:2]
        theta[3:5] = back @ field_frame[3:5]
        v_bound = speed_bound(np.array([3.0 * float(row.mean_speed_um_s)]), drive)
        rec.particles.append(
            JointParticle(
                (index, pid),
                data,
                frames[keep],
                window,
                float(row.noise_um),
                float(row.start_phase_deg),
                np.clip(
                    theta,
                    -0.999 * np.array([100, 100, 100, v_bound, v_bound]),
                    0.999 * np.array([100, 100, 100, v_bound, v_bound]),
                ),
                v_bound,
            )
        )
        rec.window_frames = max(rec.window_frames, window)
    if not rec.particles:
        raise InputError(f"{where}: no particle with a fit and its positions")
    return rec, params


def _ratios(params: RollerParameters) -> FloatArray:
    return np.log(np.array([params.mu_perp / params.mu_r, params.mu_t / params.mu_r]))


def calibrate_from_tracks(
    tracks: Sequence[str | os.PathLike[str]],
    settings: TracksCalibrationSettings | None = None,
    *,
    progress: Callable[[str], object] | None = None,
    command: str | None = None,
) -> TracksCalibrationResult:
    """Fit μ_⊥/μ_r and μ̃_t/μ_r to tracked rollers (module docstring).

    Parameters
    ----------
    tracks : sequence of path
        ``tracks --infer`` output directories (each with its frequency, field and
        orientation), analysed with the same radius and μ_r.
    settings : TracksCalibrationSettings, optional
    progress : callable, optional
        Called with a line per stage.
    command : str, optional
        The command line, recorded.

    Returns
    -------
    TracksCalibrationResult

    Raises
    ------
    InputError
        For a directory that is not a ``tracks --infer`` output, or recordings analysed with
        different radii or μ_r.
    """
    start_time = time.perf_counter()
    settings = settings or TracksCalibrationSettings()
    if not tracks:
        raise InputError("--tracks: give at least one tracks --infer output directory")
    say = progress or (lambda _m: None)
    recordings, base = [], None
    for i, path in enumerate(tracks):
        rec, params = _read_recording(path, i)
        if base is None:
            base = params
        elif not (
            np.isclose(params.mu_r, base.mu_r, rtol=1e-12)
            and np.isclose(params.radius_m, base.radius_m, rtol=1e-12)
        ):
            raise InputError(
                f"--tracks {path} was analysed with mu_r {params.mu_r:g}, radius {params.radius_m:g} m; "
                f"the first with mu_r {base.mu_r:g}, radius {base.radius_m:g} m: the ratios need one convention"
            )
        recordings.append(rec)
    assert base is not None
    particles = [p for r in recordings for p in r.particles]
    if len(particles) > settings.max_particles:
        particles.sort(key=lambda p: -len(p.index))
        keep = {p.key for p in particles[: settings.max_particles]}
        for r in recordings:
            r.particles = [p for p in r.particles if p.key in keep]
    base = base.replace(field_T=None)
    q = _ratios(base)
    deadline_at = time.monotonic() + settings.max_seconds
    stopped = None

    def deadline() -> bool:
        return time.monotonic() > deadline_at

    # a particle fitted again at new ratios: one round of starts, the best two refined
    fit_settings = InferSettings(n_stages=2, max_rounds=1, n_refine=2, max_seconds=30.0)
    rng = np.random.default_rng(settings.seed)
    fractions = [
        settings.window_fraction * 2.0 ** -(settings.n_windows - 1 - k)
        for k in range(settings.n_windows)
    ]
    for stage, fraction in enumerate(fractions):
        groups = _windowed(recordings, fraction)
        flat = [p for g in groups for p in g.particles]
        owner = [g for g in groups for _ in g.particles]
        n_dof = np.array([p.data.size for p in flat])
        for sweep in range(MAX_SWEEPS):
            chi = chi2_per_particle(groups, base, q)
            inliers = chi <= settings.inlier_factor**2 * n_dof
            if inliers.sum() < 2:
                inliers = chi <= np.sort(chi / n_dof)[min(len(chi) - 1, 4)] * n_dof
            before = q.copy()
            q, _, n_iter = lm(groups, base, q, (0, 1), inliers, max_iter=100, deadline=deadline)
            chi = chi2_per_particle(groups, base, q)
            bad = np.flatnonzero(~(chi <= settings.inlier_factor**2 * n_dof)).tolist()
            say(
                f"window {stage + 1}/{len(fractions)} ({100 * fraction:g} %), sweep {sweep + 1}: "
                f"{int(inliers.sum())} of {len(flat)} particles inform the ratios; {n_iter} LM "
                f"steps -> {_fmt(q)}; fitting {len(bad)} again"
            )
            params = ratio_params(base, q)
            improved = 0
            for i in bad:
                if deadline():
                    break
                p, g = flat[i], owner[i]
                try:
                    fit = fit_track(
                        p.data, p.index, p.span, _v_start(p, g.drive.frame_interval_s),
                        p.v_bound_um_s, p.noise_um, g.drive, p.phase_deg, fit_settings, rng,
                        params=params, n_starts=settings.n_starts,
                    )  # fmt: skip
                except FitFailedError:
                    continue
                trial = JointParticle(
                    p.key, p.data, p.index, p.span, p.noise_um, p.phase_deg, fit.theta,
                    p.v_bound_um_s,
                )  # fmt: skip
                if _chi(g, trial, base, q) < chi[i]:
                    p.theta = fit.theta
                    improved += 1
            _write_back(recordings, groups)
            if deadline():
                stopped = (
                    f"time budget of {settings.max_seconds:g} s exceeded; the result is where "
                    "the fit had got to"
                )
                break
            if np.max(np.abs(q - before)) < RATIO_TOLERANCE and improved == 0:
                break
        if stopped:
            break
    groups = _windowed(recordings, settings.window_fraction)
    flat = [p for g in groups for p in g.particles]
    n_dof = np.array([p.data.size for p in flat])
    # one integration step per recording for the final fit and every profile point, so that
    # their χ² compare
    steps = margin_steps(groups, base, q)
    chi = chi2_per_particle(groups, base, q, steps)
    inliers = chi <= settings.inlier_factor**2 * n_dof
    q, _, _ = lm(groups, base, q, (0, 1), inliers, max_iter=100, deadline=deadline, steps=steps)
    # the final fit: only particles whose fit is consistent with their noise (χ² below its
    # 99.9 % quantile) inform the ratios; a particle fitted in a wrong basin biases them
    chi = chi2_per_particle(groups, base, q, steps)
    inliers = chi <= chi2_dist.ppf(FINAL_QUANTILE, np.maximum(n_dof - 7, 1))
    q, best_chi2, _ = lm(
        groups, base, q, (0, 1), inliers, max_iter=100, deadline=deadline, steps=steps
    )
    profiled = _Profiled(groups, base, inliers, steps)
    q, best_chi2 = profiled.minimise(q, deadline, say)
    dof = int(np.sum(n_dof[inliers]) - 7 * inliers.sum() - 2)
    scale = max(1.0, best_chi2 / max(dof, 1))
    say(f"intervals ({int(inliers.sum())} particles, chi2/dof {best_chi2 / max(dof, 1):.3g})")
    estimates = profiled.intervals(q, best_chi2, float(chi2_dist.ppf(CONFIDENCE, 1)) * scale)
    _write_back(recordings, groups)
    final_chi = chi2_per_particle(groups, base, q, steps)
    per_particle = [
        {
            "recording": p.key[0],
            "particle": p.key[1],
            "chi2": float(c),
            "n": int(n),
            "inlier": bool(i),
        }
        for p, c, n, i in zip(flat, final_chi, n_dof, inliers, strict=True)
    ]
    per_recording = []
    for r in recordings:
        keys = {p.key for p in r.particles}
        mask = np.array([p.key in keys for p in flat])
        per_recording.append(
            {
                "path": r.path, "frequency_hz": r.drive.frequency_hz, "field_mT": r.drive.field_mT,
                "n_particles": int(mask.sum()), "n_inliers": int((mask & inliers).sum()),
            }
        )  # fmt: skip
    return TracksCalibrationResult(
        parameters=ratio_params(base, q), start=base, ratios=estimates, chi2=best_chi2, dof=dof,
        scale=scale, n_particles=len(flat), n_inliers=int(inliers.sum()),
        per_recording=per_recording, per_particle=per_particle, sources=[r.path for r in recordings], settings=settings,
        stopped=stopped, wall_time_s=time.perf_counter() - start_time, command=command,
    )  # fmt: skip


def _fmt(q: FloatArray) -> str:
    return ", ".join(f"{n} {np.exp(v):.4g}" for n, v in zip(RATIO_NAMES, q, strict=True))


def _v_start(p: JointParticle, dt: float) -> FloatArray:
    """Initial velocity from the first frames (a line through the first five positions)."""
    n = min(5, len(p.index))
    t = p.index[:n] * dt
    return np.array([np.polyfit(t, p.data[:n, k], 1)[0] for k in range(2)])


def _chi(group: Group, p: JointParticle, base: RollerParameters, q: FloatArray) -> float:
    return float(chi2_per_particle([Group(group.drive, [p])], base, q)[0])


def _windowed(recordings: list[_Recording], fraction: float) -> list[Group]:
    groups = []
    for r in recordings:
        span = max(12, round(r.window_frames * fraction))
        groups.append(Group(r.drive, [p.window(span) for p in r.particles]))
    return groups


def _write_back(recordings: list[_Recording], groups: list[Group]) -> None:
    for r, g in zip(recordings, groups, strict=True):
        for full, part in zip(r.particles, g.particles, strict=True):
            full.theta = part.theta


class _Profiled:
    """The profiled χ²: at given ratios, every particle's state fitted on its own to
    convergence (:func:`~mqr_discover.tracks._joint.refine_states`), from the best states so
    far. Its minimum and intervals come from quadratic models through points where it was
    evaluated exactly; each interval end is then evaluated and corrected by one secant step."""

    def __init__(
        self, groups: list[Group], base: RollerParameters, inliers: NDArray[np.bool_],
        steps: list[float],
    ) -> None:  # fmt: skip
        self.groups, self.base, self.inliers, self.steps = groups, base, inliers, steps
        self.best_states = [p.theta.copy() for g in groups for p in g.particles]
        self.points: list[tuple[FloatArray, float]] = []

    def value(self, q: FloatArray) -> tuple[float, list[FloatArray]]:
        _restore(self.groups, self.best_states)
        chi = refine_states(self.groups, self.base, q, self.steps)
        value = float(np.sum(chi[self.inliers]))
        self.points.append((q.copy(), value))
        return value, [p.theta.copy() for g in self.groups for p in g.particles]

    def _quadratic(self, q: FloatArray, f0: float, h: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Gradient and Hessian of the profiled χ² at ``q`` from 5 more points."""
        e = np.eye(2)
        f = {}
        for key, d in (("+0", h[0] * e[0]), ("-0", -h[0] * e[0]), ("+1", h[1] * e[1]),
                       ("-1", -h[1] * e[1]), ("++", h[0] * e[0] + h[1] * e[1])):  # fmt: skip
            f[key] = self.value(q + d)[0]
        grad = np.array([(f["+0"] - f["-0"]) / (2 * h[0]), (f["+1"] - f["-1"]) / (2 * h[1])])
        h00 = (f["+0"] + f["-0"] - 2 * f0) / h[0] ** 2
        h11 = (f["+1"] + f["-1"] - 2 * f0) / h[1] ** 2
        h01 = (f["++"] - f["+0"] - f["+1"] + f0) / (h[0] * h[1])
        return grad, np.array([[h00, h01], [h01, h11]])

    def minimise(
        self, q: FloatArray, deadline: Callable[[], bool], say: Callable[[str], object]
    ) -> tuple[FloatArray, float]:
        f0, states = self.value(q)
        self.best_states = states
        h = np.array([1e-3, 1e-3])
        self.hessian = np.diag(1.0 / h**2)
        for _ in range(POLISH_ROUNDS):
            if deadline():
                break
            grad, hess = self._quadratic(q, f0, h)
            self.hessian = hess
            if np.all(np.linalg.eigvalsh(hess) > 0):
                step = -np.linalg.solve(hess, grad)
                sd = np.sqrt(np.diag(np.linalg.inv(hess)) * 2.0)
                h = np.clip(sd, 1e-5, 0.05)
            else:
                step = -np.sign(grad) * h
                sd = h
            step = np.clip(step, -5 * h, 5 * h)
            trial, states = self.value(q + step)
            say(f"  profiled chi2 {f0:.7g} at {_fmt(q)}; step to {_fmt(q + step)}: {trial:.7g}")
            if trial < f0:
                q, f0, self.best_states = q + step, trial, states
            if np.all(np.abs(step) < 0.2 * sd):
                break
        _restore(self.groups, self.best_states)
        return q, f0

    def intervals(self, q: FloatArray, best: float, threshold: float) -> list[RatioEstimate]:
        """Each ratio's interval where the profiled χ² is within ``threshold`` of ``best``."""
        hess = self.hessian
        out = []
        for j in (0, 1):
            o = 1 - j
            ends = []
            for sign in (-1.0, 1.0):
                # on the profile line: the other ratio at its conditional minimum
                inv = (
                    np.linalg.inv(hess)
                    if np.all(np.linalg.eigvalsh(hess) > 0)
                    else np.diag(1 / np.maximum(np.diag(hess), 1e-300))
                )
                delta = sign * np.sqrt(2.0 * threshold * inv[j, j])
                d = np.zeros(2)
                d[j] = delta
                d[o] = -hess[o, j] / hess[o, o] * delta if hess[o, o] > 0 else 0.0
                rise = self.value(q + d)[0] - best
                if rise > 0:  # one secant step on a profile taken as quadratic
                    delta *= np.sqrt(threshold / rise)
                ends.append(q[j] + delta)
            values = sorted((pt[0][j], pt[1] - best) for pt in self.points)
            out.append(
                RatioEstimate(
                    RATIO_NAMES[j],
                    float(np.exp(q[j])),
                    float(np.exp(min(ends))),
                    float(np.exp(max(ends))),
                    [float(np.exp(v[0])) for v in values],
                    [float(v[1]) for v in values],
                    False,
                )
            )
        _restore(self.groups, self.best_states)
        return out


def _restore(groups: list[Group], saved: list[FloatArray]) -> None:
    for p, theta in zip((p for g in groups for p in g.particles), saved, strict=True):
        p.theta = theta.copy()


def _crossings(
    t: FloatArray, d: FloatArray, threshold: float, centre: float
) -> tuple[float, float]:
    """Where the profile crosses ``threshold`` each side of ``centre`` (linear interpolation);
    the profile's end when it does not."""
    i0 = int(np.argmin(np.abs(t - centre)))
    low = t[0]
    for i in range(i0, 0, -1):
        if d[i - 1] > threshold >= d[i]:
            low = t[i] + (threshold - d[i]) / (d[i - 1] - d[i]) * (t[i - 1] - t[i])
            break
    high = t[-1]
    for i in range(i0, len(t) - 1):
        if d[i + 1] > threshold >= d[i]:
            high = t[i] + (threshold - d[i]) / (d[i + 1] - d[i]) * (t[i + 1] - t[i])
            break
    return float(low), float(high)
