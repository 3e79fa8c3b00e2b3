"""The recording's handedness (``--y-axis auto``) and field phase (``--field-phase-deg auto``),
fitted jointly over a few of its particles.

A mirror image of a roller's track is the track of a roller in a field turning the other way,
which the model (a clockwise field) cannot reproduce: fits converge in the right handedness only.
The phase φ at frame 0 is common to the recording; each probe particle first seen at frame k is
fitted with the phase at its own first frame free, and φ_k − ω k Δt estimates φ. The model is
unchanged by (m, B) → (−m, −B), so φ and φ + 180° fit equally well: φ is known modulo 180° and
reported in [0°, 180°) (the moments then have the sign that goes with that choice).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._infer import FitFailedError, fit_track, speed_bound
from ._model import Drive
from ._parallel import map_particles
from ._settings import TracksSettings
from ._streams import ORIENTATION, stream

FloatArray = NDArray[np.float64]

#: Fewest converged probes that decide the y axis or the phase; the other handedness may have
#: at most a third as many (a nearly straight roller can converge in both).
MIN_DECISIVE_PROBES = 3
DECISIVE_FACTOR = 3

#: What the reports say about the phase's ambiguity.
AMBIGUITY = (
    "the model is unchanged by (m, B) -> (-m, -B): a phase phi and phi + 180 deg fit equally "
    "well, with opposite moments; the phase is reported in [0, 180) deg"
)


@dataclass(frozen=True)
class Probe:
    """One particle's fit in one handedness.

    Attributes
    ----------
    particle : int
    y_axis : str
    rms_ratio : float — rms residual / noise
    converged : bool
    phase_deg : float — recording phase at frame 0 that the fit implies [deg] (nan if given)
    """

    particle: int
    y_axis: str
    rms_ratio: float
    converged: bool
    phase_deg: float


@dataclass(frozen=True)
class Orientation:
    """The handedness and field phase used for a recording, and how they were found.

    Attributes
    ----------
    y_axis : {"up", "down"}
    y_axis_source : {"given", "fitted", "calibrated"}
    field_phase_deg : float — phase of the field at frame 0 [deg]
    phase_source : {"given", "fitted", "calibrated"} — "calibrated": fitted by
        ``calibrate --tracks`` for this very table
    phase_err_deg : float — spread of the probes' phases / sqrt(n), or the calibrated phase's
        standard error [deg] (0 when given)
    converged : dict — probes converged per handedness tried
    probes : list of Probe
    determined : bool — the fit found a clear answer (always True when both are given)
    """

    y_axis: str
    y_axis_source: str
    field_phase_deg: float
    phase_source: str
    phase_err_deg: float = 0.0
    converged: dict[str, int] = field(default_factory=dict)
    probes: list[Probe] = field(default_factory=list)
    determined: bool = True

    def to_dict(self) -> dict[str, Any]:
        """JSON types, for the manifest."""
        return {
            "y_axis": self.y_axis,
            "y_axis_source": self.y_axis_source,
            "field_phase_deg": self.field_phase_deg,
            "phase_source": self.phase_source,
            "phase_err_deg": self.phase_err_deg,
            "phase_ambiguity": AMBIGUITY,
            "determined": self.determined,
            "probes_converged": dict(self.converged),
            "n_probes": len({p.particle for p in self.probes}),
            "probes": [p.__dict__ for p in self.probes],
        }


@dataclass(frozen=True, eq=False)
class ProbeData:
    """What a probe fit needs of one track, in the handedness ``y_axis = "up"``."""

    particle: int
    first_frame: int
    frames: NDArray[np.int64]
    xy_um: FloatArray
    v_start_um_s: FloatArray
    speed_um_s: FloatArray
    noise_um: float
    span: int
    priority: float


def circular_mean_180(phases_deg: FloatArray) -> tuple[float, float]:
    """Mean of angles known modulo 180° (doubled-angle mean), in [0, 180), and the standard
    error of that mean [deg]."""
    doubled = np.radians(2.0 * np.asarray(phases_deg))
    c, s = np.cos(doubled).mean(), np.sin(doubled).mean()
    mean = float(np.degrees(np.arctan2(s, c)) / 2.0 % 180.0)
    r = min(float(np.hypot(c, s)), 1.0)
    spread = np.degrees(np.sqrt(max(-2.0 * np.log(max(r, 1e-300)), 0.0))) / 2.0
    return mean, float(spread / np.sqrt(len(phases_deg)))


def _probe(job: tuple[str, ProbeData], settings: TracksSettings, drive: Drive, seed: int) -> Probe:
    """One probe particle fitted in one handedness (one round of starts: a probe in the wrong
    handedness never converges, and more rounds would only make it cost more; a probe that
    does not converge is simply not counted)."""
    axis, p = job
    fit_phase = settings.phase_is_fitted
    given_phase = 0.0 if fit_phase else float(settings.field_phase_deg)
    flip = np.array([1.0, -1.0 if axis == "down" else 1.0])
    start_phase = None if fit_phase else drive.start_phase_deg(given_phase, p.first_frame)
    try:
        fit = fit_track(
            p.xy_um * flip,
            p.frames,
            settings.fit_frames(p.span),
            p.v_start_um_s * flip,
            speed_bound(p.speed_um_s, drive),
            p.noise_um,
            drive,
            start_phase,
            dataclasses.replace(settings.fit, max_rounds=1),
            stream(seed, ORIENTATION, p.particle),
            n_starts=settings.fit.n_starts * (2 if fit_phase else 1),
        )
    except FitFailedError:
        return Probe(p.particle, axis, np.inf, False, np.nan)
    ratio = fit.rms_um / p.noise_um if p.noise_um > 0 else np.inf
    recording = np.nan
    if fit_phase:
        recording = (fit.phase_deg - drive.start_phase_deg(0.0, p.first_frame)) % 360.0
    return Probe(
        p.particle,
        axis,
        float(ratio),
        bool(ratio <= settings.fit.converged_factor),
        float(recording),
    )


def determine(
    probes: list[ProbeData], settings: TracksSettings, drive: Drive, seed: int
) -> Orientation:
    """Fit the handedness and/or the phase that ``settings`` leave ``"auto"``.

    Parameters
    ----------
    probes : list of ProbeData
        Candidate particles (the best ``settings.orientation_particles`` are fitted).
    settings : TracksSettings
    drive : Drive
    seed : int
        Seeds the starts.
    """
    axes = ["up", "down"] if settings.y_axis == "auto" else [settings.y_axis]
    fit_phase = settings.phase_is_fitted
    given_phase = 0.0 if fit_phase else float(settings.field_phase_deg)
    chosen = sorted(probes, key=lambda p: -p.priority)[: settings.orientation_particles]
    jobs = [(axis, p) for axis in axes for p in chosen]
    results: list[Probe] = map_particles(
        functools.partial(_probe, settings=settings, drive=drive, seed=seed),
        jobs,
        workers=settings.n_workers,
    )
    converged = {a: sum(r.converged for r in results if r.y_axis == a) for a in axes}

    def score(axis: str) -> tuple[int, float]:
        ratios = [r.rms_ratio for r in results if r.y_axis == axis]
        return converged[axis], -float(np.median(ratios)) if ratios else -np.inf

    best = max(axes, key=score)
    # a decision needs several probes, and far fewer converging the other way
    determined = converged[best] >= min(MIN_DECISIVE_PROBES, len(chosen)) and (
        len(axes) == 1
        or converged[best] >= DECISIVE_FACTOR * max(converged[a] for a in axes if a != best)
    )
    phase, phase_err = given_phase, 0.0
    if fit_phase:
        good = [r.phase_deg for r in results if r.y_axis == best and r.converged]
        if len(good) < min(MIN_DECISIVE_PROBES, len(chosen)):
            determined = False
        if not good:
            good = [r.phase_deg for r in results if r.y_axis == best and np.isfinite(r.phase_deg)]
            determined = False
        if good:
            phase, phase_err = circular_mean_180(np.array(good))
        else:
            phase, phase_err, determined = 0.0, np.inf, False
    return Orientation(
        y_axis=best,
        y_axis_source="fitted" if settings.y_axis == "auto" else "given",
        field_phase_deg=float(phase),
        phase_source="fitted" if fit_phase else "given",
        phase_err_deg=float(phase_err),
        converged=converged,
        probes=results,
        determined=bool(determined),
    )
