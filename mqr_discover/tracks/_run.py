"""``analyze_tracks``: label tracked rollers and, optionally, infer their hidden initial state.

One particle never decides the run: a particle whose positions, velocities or fit give
non-finite values, or whose fit fails, is that particle's outcome (``skipped.csv`` with its
reason); a fit stopped by its time budget keeps its best state and says so (``fit_status``).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import math
import os
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import (
    LABEL_NAMES,
    MAX_ROLLER_ID,
    MT_PER_T,
    InputError,
    RollerParameters,
    SimulationSettings,
    classify,
    simulate,
    stable_settings,
)

from ..modes._tracks import track_mode_columns
from . import _plausible as plausible
from ._diagnose import fits as fits_warning
from ._diagnose import fragments as fragments_warning
from ._diagnose import labels as labels_warning
from ._diagnose import orientation as orientation_warning
from ._example import Example
from ._infer import (
    STATUS_OK,
    Fit,
    FitFailedError,
    SharedUncertainty,
    fit_track,
    speed_bound,
    state_columns,
)
from ._label import LABEL_INTERVAL_S, label_track
from ._model import Drive, initial_conditions, to_field_frame, trajectory
from ._orient import Orientation, ProbeData, determine
from ._parallel import map_particles
from ._read import Skipped, Track, read_tracks_table, split_tracks
from ._result import TracksResult
from ._settings import TracksSettings
from ._streams import BOOTSTRAP, STARTS, stream
from ._velocity import Smoothed, noise_estimate, smooth

FloatArray = NDArray[np.float64]

#: ep and the track's own noise estimate agree when within this many standard errors of the
#: estimate (plus :data:`NOISE_AGREEMENT_REL`, the estimate's own bias from motion).
NOISE_AGREEMENT_Z = 3.0
NOISE_AGREEMENT_REL = 0.05
#: Smallest noise the labels assume [µm]: positions are never exact to better than rounding.
NOISE_FLOOR_UM = 1e-6


@dataclass(frozen=True, eq=False)
class _Prepared:
    """A track smoothed, with its noise decided (in the handedness ``y_axis = "up"``)."""

    track: Track
    filled: FloatArray
    smoothed: Smoothed
    noise_um: float
    noise_source: str
    noise_estimated_um: float
    noise_estimated_err_um: float
    speed: FloatArray


def _prepare(track: Track, dt: float) -> _Prepared:
    """Smooth a track and choose its noise: trackpy's ep unless the track's own estimate
    disagrees with it beyond its standard error."""
    filled = track.filled()
    observed = track.observed
    with np.errstate(all="ignore"):
        estimate, err = noise_estimate(filled, observed)
    noise, source = estimate, "estimate"
    if track.ep_um is not None:
        if abs(track.ep_um - estimate) <= NOISE_AGREEMENT_Z * err + NOISE_AGREEMENT_REL * estimate:
            noise, source = track.ep_um, "ep"
        else:
            source = "estimate (ep disagrees)"
    scale = float(np.max(np.abs(filled))) if filled.size else 0.0
    floor = NOISE_FLOOR_UM + 1e-12 * scale
    with np.errstate(all="ignore"):
        s = smooth(
            filled,
            dt,
            noise_um=max(noise, floor) if math.isfinite(noise) else noise,
            observed=observed,
        )
        speed = np.hypot(s.velocity_um_s[:, 0], s.velocity_um_s[:, 1])
    return _Prepared(track, filled, s, float(noise), source, float(estimate), float(err), speed)


def _bad_values(p: _Prepared) -> str | None:
    """Why a prepared track cannot be used (non-finite intermediate values), or None."""
    checks = (
        ("the smoothed positions", p.smoothed.position_um),
        ("the smoothed velocities", p.smoothed.velocity_um_s),
        ("the noise estimate", np.array([p.noise_estimated_um])),
    )
    for what, values in checks:
        if not np.all(np.isfinite(values)):
            return (
                f"{what} are not finite numbers (positions or the frame interval out of range): "
                "check the coordinates, --pixel-size-um and --frame-interval-s"
            )
    return None


def _mirrored(p: _Prepared, y_axis: str) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Measured, smoothed positions and velocities of a prepared track in a handedness."""
    flip = np.array([1.0, -1.0 if y_axis == "down" else 1.0])
    return (
        p.track.xy_um * flip,
        p.filled * flip,
        p.smoothed.position_um * flip,
        p.smoothed.velocity_um_s * flip,
    )


def _analyze_one(
    p: _Prepared, settings: TracksSettings, drive: Drive, orientation: Orientation
) -> tuple[dict[str, Any], Fit | None]:
    """Row of the table and the fit (or None) of one track.

    Raises
    ------
    FitFailedError
        When the fit could not evaluate any candidate (the caller skips the particle).
    """
    track = p.track
    dt = settings.frame_interval_s
    xy, filled, position, velocity = _mirrored(p, orientation.y_axis)
    noise_for_labels = max(p.noise_um, p.smoothed.noise_um)
    lab = label_track(
        filled,
        position,
        velocity,
        p.smoothed.window,
        noise_for_labels,
        dt,
        threshold_deg=settings.label_threshold_deg,
        n_bootstrap=settings.n_bootstrap,
        confidence=settings.confidence,
        rng=stream(settings.seed, BOOTSTRAP, track.particle),
    )
    start_phase = drive.start_phase_deg(orientation.field_phase_deg, track.first_frame)
    row: dict[str, Any] = {
        "roller_id": track.particle,
        "particle": track.particle,
        "first_frame": track.first_frame,
        "n_frames": track.n_frames,
        "n_missing_frames": track.n_missing,
        "duration_s": (track.span - 1) * dt,
        "frequency_hz": drive.frequency_hz,
        "field_mT": drive.field_mT,
        "field_phase_deg": orientation.field_phase_deg,
        "start_phase_deg": start_phase,
        "y_axis": orientation.y_axis,
        "noise_um": p.noise_um,
        "noise_source": p.noise_source,
        "noise_ep_um": math.nan if track.ep_um is None else track.ep_um,
        "n_ep_unknown": track.n_ep_unknown,
        "n_merged_cut": track.n_merged_cut,
        "noise_estimated_um": p.noise_estimated_um,
        "noise_estimated_err_um": p.noise_estimated_err_um,
        "smoothing_window": p.smoothed.window,
        "mean_speed_um_s": float(p.speed.mean()),
        "mean_turning_deg": lab.mean_turning_deg,
        "mean_turning_low_deg": lab.low_deg,
        "mean_turning_high_deg": lab.high_deg,
        "label": LABEL_NAMES[lab.label],
        "label_uncertain": lab.uncertain,
    }
    row.update(track_mode_columns(velocity, dt, drive.frequency_hz, row["label"]))  # docs/modes.md
    if not all(math.isfinite(row[k]) for k in ("mean_turning_deg", "mean_speed_um_s")):
        raise FitFailedError("the label's turning angle or speed is not a finite number")
    fit = None
    if settings.infer:
        rng = stream(settings.seed, STARTS, track.particle)
        window = settings.fit_frames(track.span)
        shared = SharedUncertainty(
            settings.ratio_covariance,
            orientation.phase_err_deg if orientation.phase_source != "given" else 0.0,
        )
        fit = fit_track(
            xy,
            track.frames,
            window,
            velocity[0],
            speed_bound(p.speed, drive),
            p.noise_um,
            drive,
            start_phase,
            settings.fit,
            rng,
            shared=shared,
        )
        row.update(state_columns(fit))
        bound = settings.fit.converged_factor
        converged = bool(fit.rms_um <= bound * p.noise_um)
        over_budget = fit.status != STATUS_OK
        status = fit.status
        if not over_budget and not converged:
            status = (
                f"poor fit: rms {fit.rms_um:.3g} um is {fit.rms_um / p.noise_um:.3g} x the noise "
                f"(bound {bound:g} x)"
            )
        row.update(
            rms_um=fit.rms_um,
            chi2_per_dof=fit.chi2_per_dof(p.noise_um),
            converged=converged,
            fit_status=status,
            fit_over_budget=over_budget,
            fit_frames=fit.n_frames,
            fit_window_frames=int(window),
            n_starts=fit.n_starts,
        )
    return row, fit


def _analyze_or_fail(
    p: _Prepared, settings: TracksSettings, drive: Drive, orientation: Orientation
) -> tuple[dict[str, Any] | None, Fit | None, str | None]:
    """:func:`_analyze_one`, with a failed fit returned as its reason (for a worker)."""
    try:
        row, fit = _analyze_one(p, settings, drive, orientation)
    except FitFailedError as exc:
        return None, None, str(exc)
    return row, fit, None


def _predict_labels(
    table: pd.DataFrame, fits: list[Fit], drive: Drive, settings: TracksSettings
) -> pd.DataFrame:
    """Label that each fitted state predicts over its track's duration (10 ms sampling).

    Each particle is simulated at its own largest stable step, so that its prediction does not
    depend on the other particles of the table; a state the simulator refuses predicts
    nothing (NaN, ``predicted_label`` empty).
    """
    theta = np.array([to_field_frame(f.theta[None], f.phase_deg)[0] for f in fits])
    initial = initial_conditions(theta, drive)
    n_samples = np.maximum(np.rint(table["duration_s"].to_numpy() / LABEL_INTERVAL_S), 1)
    steps = np.full(len(table), np.nan)
    for i in range(len(table)):
        sim = SimulationSettings(duration_s=float(n_samples[i]) * LABEL_INTERVAL_S)
        try:
            steps[i] = stable_settings(initial.take([i]), drive.params, sim).dt
        except ValueError:
            continue
    mean_turning = np.full(len(table), np.nan)
    for n, dt in {(n, dt) for n, dt in zip(n_samples, steps, strict=True) if np.isfinite(dt)}:
        rows = np.flatnonzero((n_samples == n) & (steps == dt))
        sim = SimulationSettings(
            dt_s=float(dt),
            duration_s=float(n) * LABEL_INTERVAL_S,
            sample_interval_s=LABEL_INTERVAL_S,
            label_threshold_deg=settings.label_threshold_deg,
        )
        mean_turning[rows] = simulate(
            initial.take(rows), drive.params, sim, n_threads=1
        ).mean_turning_deg
    codes = classify(mean_turning, settings.label_threshold_deg)
    names = np.asarray(LABEL_NAMES, dtype=object)[codes]
    names[~np.isfinite(mean_turning)] = ""
    return table.assign(predicted_mean_turning_deg=mean_turning, predicted_label=names)


def _pick_examples(table: pd.DataFrame, settings: TracksSettings) -> list[int]:
    """Particles for the figure: those asked for, else the longest of each label (up to 3)."""
    if settings.figure_particles is not None:
        unknown = sorted(set(settings.figure_particles) - set(table["particle"]))
        if unknown:
            raise InputError(
                f"--figure-particles: particle(s) {unknown[:5]} are not among those analysed"
            )
        return list(settings.figure_particles)
    chosen = []
    for name in ("anomalous", "regular", "straight"):
        rows = table[table["label"] == name]
        if len(rows):
            chosen.append(int(rows.sort_values("n_frames", ascending=False)["particle"].iloc[0]))
    return chosen


def _example(p: _Prepared, fit: Fit | None, drive: Drive, y_axis: str, dt: float) -> Example:
    track = p.track
    xy, _, _, _ = _mirrored(p, y_axis)
    xy = xy - xy[0]
    t = track.frames.astype(np.float64) * float(dt)
    speed_t = np.arange(track.span, dtype=np.float64) * float(dt)
    if fit is None:
        return Example(track.particle, t, xy, speed_t, p.speed, None, None, None, None)
    try:
        with np.errstate(all="ignore"):
            pos, vel = trajectory(fit.theta[None], track.span, drive, fit.phase_deg)
    except ValueError:
        return Example(track.particle, t, xy, speed_t, p.speed, None, None, None, None)
    keep = track.frames[: fit.n_frames]  # the frames fitted
    offset = (xy[: len(keep)] - pos[0, keep]).mean(axis=0)
    model_speed = np.hypot(vel[0, :, 0], vel[0, :, 1])
    fit_window = float(track.frames[fit.n_frames - 1]) * dt
    return Example(
        track.particle, t, xy, speed_t, p.speed, speed_t, pos[0] + offset, model_speed, fit_window
    )


def _probe_data(prepared: list[_Prepared], settings: TracksSettings) -> list[ProbeData]:
    """Probe candidates for the orientation: long, clearly turning tracks first."""
    out = []
    for p in prepared:
        s = p.smoothed
        a, b = s.velocity_um_s[:-1], s.velocity_um_s[1:]
        lab_sign = abs(float(np.sum(np.sign(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))))
        priority = min(p.track.span, settings.fit_frames(p.track.span)) + lab_sign / max(
            p.track.span, 1
        )
        out.append(
            ProbeData(
                p.track.particle,
                p.track.first_frame,
                p.track.frames,
                p.track.xy_um,
                s.velocity_um_s[0],
                p.speed,
                p.noise_um,
                p.track.span,
                float(priority),
            )
        )
    return out


def _frame_columns(
    table: pd.DataFrame, settings: TracksSettings
) -> tuple[Any, Any, FloatArray, str]:
    """Frames, particles and positions [µm] of a table already checked by split_tracks, and
    the table's digest (its positions as tracked, whatever the row order)."""
    from ._read import _numbers, _whole_numbers

    frame = _whole_numbers(table["frame"], "frame", 0, 2**63 - 1)
    particle = _whole_numbers(table["particle"], "particle", -MAX_ROLLER_ID, MAX_ROLLER_ID)
    pixels = np.column_stack([_numbers(table[c], c) for c in ("x", "y")])
    order = np.lexsort((frame, particle))
    h = hashlib.sha256()
    for column in (particle, frame, pixels[:, 0], pixels[:, 1]):
        h.update(np.ascontiguousarray(np.asarray(column)[order]).tobytes())
    with np.errstate(all="ignore"):
        xy = pixels * settings.pixel_size_um
    return frame, particle, xy, h.hexdigest()


def analyze_tracks(
    tracks: pd.DataFrame | str | os.PathLike[str],
    settings: TracksSettings,
    params: RollerParameters | None = None,
    *,
    progress: bool = False,
) -> TracksResult:
    """Label tracked rollers and, with ``settings.infer``, infer their hidden initial state.

    Parameters
    ----------
    tracks : DataFrame or path
        A trackpy table ``frame, particle, x, y`` [pixels] (optional ``ep`` [pixels]), or a CSV
        or Parquet file holding one.
    settings : TracksSettings
    params : RollerParameters, optional
        Model parameters (default: the calibrated defaults).
    progress : bool
        Show a progress bar over the particles.

    Returns
    -------
    TracksResult

    Raises
    ------
    InputError
        For an unreadable or malformed table, settings whose work would not fit in memory, or
        when no particle can be analysed. A problem of one particle is never raised: it is
        that particle's outcome.
    """
    start = time.perf_counter()
    params = params or RollerParameters()
    fixed = params.field_T
    given = settings.field_mT
    if given is not None and fixed is not None and not math.isclose(given, fixed * MT_PER_T):
        raise InputError(
            f"the parameters fix the field at {fixed * MT_PER_T:g} mT but --field-mT gives "
            f"{given:g} mT: give one or the other"
        )
    source = None if isinstance(tracks, pd.DataFrame) else os.fspath(tracks)
    table = tracks if isinstance(tracks, pd.DataFrame) else read_tracks_table(tracks)
    usable, skipped = split_tracks(
        table,
        pixel_size_um=settings.pixel_size_um,
        min_frames=settings.min_frames,
        max_gap_frames=settings.max_gap_frames,
        merged_mass=settings.merged_mass,
    )
    warnings: list[str] = [w for w in (plausible.field(settings.field_mT),) if w]
    jumped = [s for s in skipped if s.kind == "jump"]
    if jumped:
        others = (
            f" ({len(jumped) - 1} more particle(s) skipped for a jump)" if len(jumped) > 1 else ""
        )
        warnings.append(f"particle {jumped[0].particle} {jumped[0].reason}{others}")
    n_short = sum(s.n_frames < settings.min_frames for s in skipped)
    frame, particle, xy, digest = _frame_columns(table, settings)
    fragment_warning = fragments_warning(
        frame,
        particle,
        xy,
        n_short,
        min_frames=settings.min_frames,
        pixel_size_um=settings.pixel_size_um,
        frame_interval_s=settings.frame_interval_s,
    )
    if not usable:
        reasons = "; ".join(f"particle {s.particle}: {s.reason}" for s in skipped[:3])
        extra = f" ({fragment_warning})" if fragment_warning else ""
        raise InputError(f"no particle can be analysed ({len(skipped)} skipped; {reasons}){extra}")
    if fragment_warning:
        warnings.append(fragment_warning)
    speed_warning = plausible.speeds(
        usable, frame_interval_s=settings.frame_interval_s, pixel_size_um=settings.pixel_size_um
    )
    if speed_warning:
        warnings.append(speed_warning)
    settings.check_memory(max(t.span for t in usable))
    field_mT = settings.field_mT
    if field_mT is None:
        field_mT = params.default_field_mT
    drive = Drive(settings.frequency_hz, field_mT, settings.frame_interval_s, params)

    prepared: list[_Prepared] = []
    for track in usable:
        p = _prepare(track, settings.frame_interval_s)
        reason = _bad_values(p)
        if reason is None:
            prepared.append(p)
        else:
            skipped.append(Skipped(track.particle, track.n_frames, reason, "bad values"))
    orientation = _orientation(prepared, settings, drive, digest)
    fit_settings = settings
    few = _few_probes_converged(orientation)
    if settings.infer and few is not None and settings.fit.max_rounds > 1:
        # measured on the rendered movies of bench/tracks_video.py at the default mobilities:
        # further rounds of starts converged none of the particles the first round left out
        fit_settings = dataclasses.replace(
            settings, fit=dataclasses.replace(settings.fit, max_rounds=1)
        )
        warnings.append(
            f"only {few} orientation probes converged at these mobilities: each particle was "
            "fitted with one round of starts (more rounds do not converge a particle at "
            "mobilities that do not fit; calibrate --tracks fits the ratios and refits them)"
        )
    rows, fits, kept = [], [], []
    outcomes = map_particles(
        functools.partial(
            _analyze_or_fail, settings=fit_settings, drive=drive, orientation=orientation
        ),
        prepared,
        workers=settings.n_workers if settings.infer else 1,
        progress=progress,
    )
    for p, (row, fit, failure) in zip(prepared, outcomes, strict=True):
        if failure is not None:
            skipped.append(
                Skipped(p.track.particle, p.track.n_frames, f"fit failed: {failure}", "fit failed")
            )
            continue
        rows.append(row)
        fits.append(fit)
        kept.append(p)
    if not rows:
        reasons = "; ".join(f"particle {s.particle}: {s.reason}" for s in skipped[:3])
        raise InputError(f"no particle can be analysed ({len(skipped)} skipped; {reasons})")
    result_table = pd.DataFrame(rows)
    if settings.infer:
        result_table = _predict_labels(
            result_table, [f for f in fits if f is not None], drive, settings
        )
    warnings.extend(_outcome_warnings(result_table, settings, orientation))
    skipped.sort(key=lambda s: s.particle)
    index = {p.track.particle: i for i, p in enumerate(kept)}
    examples = [
        _example(
            kept[index[q]], fits[index[q]], drive, orientation.y_axis, settings.frame_interval_s
        )
        for q in _pick_examples(result_table, settings)
    ]
    positions = _positions_table(kept, orientation.y_axis) if settings.infer else None
    return TracksResult(
        table=result_table,
        skipped=skipped,
        examples=examples,
        settings=settings,
        params=params,
        orientation=orientation,
        warnings=warnings,
        positions=positions,
        source=source,
        wall_time_s=time.perf_counter() - start,
        table_digest=digest,
    )


def _orientation(
    prepared: list[_Prepared], settings: TracksSettings, drive: Drive, digest: str
) -> Orientation:
    if settings.y_axis != "auto" and not settings.phase_is_fitted:
        return Orientation(
            settings.y_axis,
            "given",
            float(settings.field_phase_deg),
            "given",
        )
    for c in settings.calibrated:
        if c.table_digest == digest and settings.y_axis in ("auto", c.y_axis):
            fitted = settings.phase_is_fitted
            return Orientation(
                c.y_axis,
                "calibrated" if settings.y_axis == "auto" else "given",
                c.field_phase_deg if fitted else float(settings.field_phase_deg),
                "calibrated" if fitted else "given",
                c.phase_err_deg if fitted else 0.0,
            )
    return determine(_probe_data(prepared, settings), settings, drive, settings.seed)


def _few_probes_converged(orientation: Orientation) -> str | None:
    """ "k of n" when fewer than half the probes of the y axis chosen converged (None when
    there were no probes, or enough converged)."""
    probes = [p for p in orientation.probes if p.y_axis == orientation.y_axis]
    n = len(probes)
    k = sum(p.converged for p in probes)
    if n == 0 or 2 * k >= n:
        return None
    return f"{k} of {n}"


def _outcome_warnings(
    table: pd.DataFrame, settings: TracksSettings, orientation: Orientation
) -> list[str]:
    phase = f"{orientation.field_phase_deg:.4g}" + (
        " fitted" if orientation.phase_source == "fitted" else ""
    )
    y_axis = orientation.y_axis + (" fitted" if orientation.y_axis_source == "fitted" else "")
    out = [
        orientation_warning(
            orientation.determined,
            orientation.y_axis_source == "fitted",
            orientation.phase_source == "fitted",
            orientation.converged,
            len({p.particle for p in orientation.probes}),
        ),
        labels_warning(
            int((table["label"] == "anomalous").sum()),
            int((table["label"] != "straight").sum()),
            y_axis,
        ),
    ]
    if "converged" in table:
        out.append(fits_warning(int(table["converged"].sum()), len(table), y_axis, phase))
    return [w for w in out if w]


def _positions_table(prepared: list[_Prepared], y_axis: str) -> pd.DataFrame:
    """The positions that were analysed, in the right-handed frame [µm] (for calibrate)."""
    parts = []
    for p in prepared:
        xy, _, _, _ = _mirrored(p, y_axis)
        parts.append(
            pd.DataFrame(
                {
                    "particle": np.full(p.track.n_frames, p.track.particle, dtype=np.int64),
                    "frame": p.track.first_frame + p.track.frames,
                    "x_um": xy[:, 0],
                    "y_um": xy[:, 1],
                }
            )
        )
    return pd.concat(parts, ignore_index=True)
