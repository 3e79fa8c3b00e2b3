"""``analyze_tracks``: label tracked rollers and, optionally, infer their hidden initial state."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import (
    LABEL_NAMES,
    RollerParameters,
    SimulationSettings,
    classify,
    simulate,
    stable_settings,
)

from .._io import atomic_directory, environment, package_version, utc_now
from ._infer import Fit, InferSettings, fit_track, state_columns
from ._label import LABEL_INTERVAL_S, label_track
from ._model import Drive, initial_conditions, to_field_frame, trajectory
from ._read import MIN_FRAMES, Skipped, Track, read_tracks_table, split_tracks
from ._velocity import estimate_noise, smooth

FloatArray = NDArray[np.float64]

TRACKS_FILE = "tracks.parquet"
SKIPPED_FILE = "skipped.csv"
MANIFEST_FILE = "manifest.json"
FIGURE_FILE = "tracks.png"


@dataclass(frozen=True)
class TracksSettings:
    """What the tracks are and how they are analysed.

    Attributes
    ----------
    frame_interval_s : float — time between frames [s]
    pixel_size_um : float — size of a pixel [µm]
    frequency_hz : float — frequency f of the clockwise rotating field [Hz]
    field_mT : float or None — field magnitude B0 [mT]; None takes the parameters' value
    field_phase_deg : float — phase φ of the field at each particle's first frame [deg]: the
        field is B0 (cos(ωt + φ), -sin(ωt + φ)) with t = 0 at the first frame
    mirror_y : bool — negate y (for image axes with y pointing down)
    infer : bool — also infer each particle's initial state
    fit : InferSettings — how (fitting window, starts)
    n_bootstrap : int — bootstrap replicates of θ̄
    confidence : float — coverage of the θ̄ interval
    label_threshold_deg : float — straightness threshold on θ̄ [deg]
    min_frames : int — particles with fewer frames are skipped
    figure_particles : tuple of int or None — particles drawn; None picks up to three
    seed : int — seeds the bootstrap and the starts
    """

    frame_interval_s: float
    pixel_size_um: float
    frequency_hz: float
    field_mT: float | None = None
    field_phase_deg: float = 0.0
    mirror_y: bool = False
    infer: bool = False
    fit: InferSettings = field(default_factory=InferSettings)
    n_bootstrap: int = 200
    confidence: float = 0.95
    label_threshold_deg: float = 0.01
    min_frames: int = MIN_FRAMES
    figure_particles: tuple[int, ...] | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("frame_interval_s", "pixel_size_um"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not (math.isfinite(self.frequency_hz) and self.frequency_hz >= 0):
            raise ValueError(f"frequency_hz must be >= 0, got {self.frequency_hz!r}")
        if self.field_mT is not None and not (math.isfinite(self.field_mT) and self.field_mT >= 0):
            raise ValueError(f"field_mT must be >= 0, got {self.field_mT!r}")
        if not math.isfinite(self.field_phase_deg):
            raise ValueError("field_phase_deg must be finite")
        if self.n_bootstrap < 0 or not 0 < self.confidence < 1:
            raise ValueError("n_bootstrap must be >= 0 and confidence in (0, 1)")
        if self.min_frames < MIN_FRAMES:
            raise ValueError(f"min_frames must be >= {MIN_FRAMES}")
        if self.label_threshold_deg < 0:
            raise ValueError("label_threshold_deg must be >= 0")


@dataclass(frozen=True, eq=False)
class Example:
    """One particle drawn in the figure: measured and (with inference) modelled series.

    Attributes
    ----------
    particle : int
    t_s : ndarray, shape (n,) — time from the first frame [s]
    xy_um : ndarray, shape (n, 2) — measured positions relative to the first frame [µm]
    speed_um_s : ndarray, shape (n,) — speed from the smoothed positions [µm/s]
    model_xy_um, model_speed_um_s : ndarray or None — the fitted model over the whole track
    fit_window_s : float or None — duration fitted [s]
    """

    particle: int
    t_s: FloatArray
    xy_um: FloatArray
    speed_um_s: FloatArray
    model_xy_um: FloatArray | None
    model_speed_um_s: FloatArray | None
    fit_window_s: float | None


@dataclass(frozen=True, eq=False)
class TracksResult:
    """Outcome of :func:`analyze_tracks`.

    Attributes
    ----------
    table : DataFrame
        One row per analysed particle (docs/tracks.md lists the columns); with inference it is
        also a valid initial-conditions file.
    skipped : list of Skipped
        Particles not analysed and why.
    examples : list of Example
        Particles for the figure.
    settings : TracksSettings
    params : RollerParameters
    wall_time_s : float
    """

    table: pd.DataFrame
    skipped: list[Skipped]
    examples: list[Example]
    settings: TracksSettings
    params: RollerParameters
    wall_time_s: float

    def summary(self) -> str:
        """A few lines: particles analysed and skipped, labels, fits."""
        t = self.table
        counts = t["label"].value_counts()
        lines = [
            f"{len(t)} particle(s) analysed, {len(self.skipped)} skipped; labels: "
            + ", ".join(f"{name} {int(counts.get(name, 0))}" for name in LABEL_NAMES)
            + f" ({int(t['label_uncertain'].sum())} uncertain at this noise)"
        ]
        for s in self.skipped[:10]:
            lines.append(f"  skipped particle {s.particle} ({s.n_frames} frames): {s.reason}")
        if len(self.skipped) > 10:
            lines.append(f"  … and {len(self.skipped) - 10} more (see {SKIPPED_FILE})")
        if "converged" in t:
            ok = t["converged"].to_numpy(bool)
            agree = (t["predicted_label"] == t["label"]).to_numpy(bool)
            lines.append(
                f"inference: {int(ok.sum())}/{len(t)} converged (rms <= "
                f"{self.settings.fit.converged_factor:g} x noise), median rms "
                f"{float(np.median(t['rms_um'])):.3g} um; predicted label = measured label for "
                f"{int(agree[ok].sum())}/{int(ok.sum())} converged"
            )
        lines.append(f"wall time {self.wall_time_s:.1f} s")
        return "\n".join(lines)

    def manifest(self) -> dict[str, Any]:
        """The content of ``manifest.json`` (JSON types)."""
        t = self.table
        out: dict[str, Any] = {
            "kind": "mqr-discover tracks",
            "version": package_version(),
            "created_utc": utc_now(),
            "parameters": dataclasses.asdict(self.params),
            "environment": environment(),
            "settings": dataclasses.asdict(self.settings),
            "label_interval_s": LABEL_INTERVAL_S,
            "n_analysed": len(t),
            "n_skipped": len(self.skipped),
            "skipped": [dataclasses.asdict(s) for s in self.skipped],
            "label_counts": {n: int((t["label"] == n).sum()) for n in LABEL_NAMES},
            "n_uncertain": int(t["label_uncertain"].sum()),
            "wall_time_s": self.wall_time_s,
        }
        if "converged" in t:
            out["n_converged"] = int(t["converged"].sum())
            out["median_rms_um"] = float(np.median(t["rms_um"]))
        return out

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``tracks.parquet``, ``skipped.csv``, ``manifest.json`` and ``tracks.png``
        into the directory ``out`` (atomically)."""
        from ._figure import plot_examples

        with atomic_directory(out, force=force) as staging:
            self.table.to_parquet(staging / TRACKS_FILE, index=False)
            skipped = pd.DataFrame(
                [dataclasses.asdict(s) for s in self.skipped],
                columns=["particle", "n_frames", "reason"],
            )
            skipped.to_csv(staging / SKIPPED_FILE, index=False)
            (staging / MANIFEST_FILE).write_text(json.dumps(self.manifest(), indent=2) + "\n")
            plot_examples(self.examples, self.table, staging / FIGURE_FILE)
        return Path(out)


def _seed_sequence(seed: int, particle: int) -> np.random.SeedSequence:
    """The random stream of one particle: depends on the seed and its id only."""
    return np.random.SeedSequence(seed, spawn_key=(int(particle) & 0xFFFF_FFFF_FFFF_FFFF,))


def _analyze_one(
    track: Track, settings: TracksSettings, drive: Drive
) -> tuple[dict[str, Any], Fit | None, FloatArray]:
    """Row of the table, the fit (or None) and the smoothed speed of one track."""
    boot, starts = _seed_sequence(settings.seed, track.particle).spawn(2)
    dt = settings.frame_interval_s
    s = smooth(track.xy_um, dt, noise_um=track.ep_um)
    estimated = s.noise_um if track.ep_um is None else estimate_noise(track.xy_um)
    lab = label_track(
        s.position_um, s.velocity_um_s, s.window, s.noise_um, dt,
        threshold_deg=settings.label_threshold_deg, n_bootstrap=settings.n_bootstrap,
        confidence=settings.confidence, rng=np.random.default_rng(boot),
    )  # fmt: skip
    speed = np.hypot(s.velocity_um_s[:, 0], s.velocity_um_s[:, 1])
    row: dict[str, Any] = {
        "roller_id": track.particle,
        "particle": track.particle,
        "first_frame": track.first_frame,
        "n_frames": track.n_frames,
        "duration_s": (track.n_frames - 1) * dt,
        "frequency_hz": drive.frequency_hz,
        "field_mT": drive.field_mT,
        "field_phase_deg": drive.phase_deg,
        "noise_um": s.noise_um,
        "noise_from_ep": track.ep_um is not None,
        "noise_estimated_um": estimated,
        "smoothing_window": s.window,
        "mean_speed_um_s": float(speed.mean()),
        "mean_turning_deg": lab.mean_turning_deg,
        "mean_turning_low_deg": lab.low_deg,
        "mean_turning_high_deg": lab.high_deg,
        "label": LABEL_NAMES[lab.label],
        "label_uncertain": lab.uncertain,
    }
    fit = None
    if settings.infer:
        rng = np.random.default_rng(starts)
        fit = fit_track(track.xy_um, s.velocity_um_s[0], s.noise_um, drive, settings.fit, rng)
        row.update(state_columns(fit, drive.phase_deg))
        row.update(
            rms_um=fit.rms_um,
            converged=bool(fit.rms_um <= settings.fit.converged_factor * s.noise_um),
            fit_frames=fit.n_frames,
            n_starts=fit.n_starts,
        )
    return row, fit, speed


def _predict_labels(
    table: pd.DataFrame, fits: list[Fit], drive: Drive, settings: TracksSettings
) -> pd.DataFrame:
    """Label that each fitted state predicts over its track's duration (10 ms sampling)."""
    theta = to_field_frame(np.array([f.theta for f in fits]), drive.phase_deg)
    initial = initial_conditions(theta, drive)
    n_samples = np.maximum(np.rint(table["duration_s"].to_numpy() / LABEL_INTERVAL_S), 1)
    mean_turning = np.empty(len(table))
    for n in np.unique(n_samples):
        rows = np.flatnonzero(n_samples == n)
        sim = SimulationSettings(
            duration_s=float(n) * LABEL_INTERVAL_S,
            sample_interval_s=LABEL_INTERVAL_S,
            label_threshold_deg=settings.label_threshold_deg,
        )
        part = initial.take(rows)
        sim = stable_settings(part, drive.params, sim)
        mean_turning[rows] = simulate(part, drive.params, sim).mean_turning_deg
    codes = classify(mean_turning, settings.label_threshold_deg)
    return table.assign(
        predicted_mean_turning_deg=mean_turning,
        predicted_label=np.asarray(LABEL_NAMES, dtype=object)[codes],
    )


def _pick_examples(table: pd.DataFrame, settings: TracksSettings) -> list[int]:
    """Particles for the figure: those asked for, else the longest of each label (up to 3)."""
    if settings.figure_particles is not None:
        unknown = sorted(set(settings.figure_particles) - set(table["particle"]))
        if unknown:
            raise ValueError(f"figure particle(s) {unknown[:5]} are not among those analysed")
        return list(settings.figure_particles)
    chosen = []
    for name in ("anomalous", "regular", "straight"):
        rows = table[table["label"] == name]
        if len(rows):
            chosen.append(int(rows.sort_values("n_frames", ascending=False)["particle"].iloc[0]))
    return chosen


def _example(track: Track, speed: FloatArray, fit: Fit | None, drive: Drive, dt: float) -> Example:
    xy = track.xy_um - track.xy_um[0]
    t = np.arange(track.n_frames, dtype=np.float64) * float(dt)
    if fit is None:
        return Example(track.particle, t, xy, speed, None, None, None)
    pos, vel = trajectory(fit.theta[None], track.n_frames, drive)
    offset = (xy[: fit.n_frames] - pos[0, : fit.n_frames]).mean(axis=0)
    model_speed = np.hypot(vel[0, :, 0], vel[0, :, 1])
    return Example(
        track.particle, t, xy, speed, pos[0] + offset, model_speed, (fit.n_frames - 1) * dt
    )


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
    ValueError
        For an unreadable or malformed table, or when no particle can be analysed.
    """
    start = time.perf_counter()
    params = params or RollerParameters()
    table = tracks if isinstance(tracks, pd.DataFrame) else read_tracks_table(tracks)
    usable, skipped = split_tracks(
        table, pixel_size_um=settings.pixel_size_um, mirror_y=settings.mirror_y,
        min_frames=settings.min_frames,
    )  # fmt: skip
    if not usable:
        reasons = "; ".join(f"particle {s.particle}: {s.reason}" for s in skipped[:3])
        raise ValueError(f"no particle can be analysed ({len(skipped)} skipped; {reasons})")
    field_mT = settings.field_mT
    if field_mT is None:
        field_mT = params.default_field_mT
    drive = Drive(
        settings.frequency_hz, field_mT, settings.field_phase_deg, settings.frame_interval_s,
        params,
    )  # fmt: skip
    from tqdm.auto import tqdm

    rows, fits, speeds = [], [], []
    for track in tqdm(usable, desc="tracks", unit="particle", disable=not progress):
        row, fit, speed = _analyze_one(track, settings, drive)
        rows.append(row)
        fits.append(fit)
        speeds.append(speed)
    result_table = pd.DataFrame(rows)
    if settings.infer:
        result_table = _predict_labels(
            result_table, [f for f in fits if f is not None], drive, settings
        )
    index = {t.particle: i for i, t in enumerate(usable)}
    examples = [
        _example(
            usable[index[p]], speeds[index[p]], fits[index[p]], drive, settings.frame_interval_s
        )
        for p in _pick_examples(result_table, settings)
    ]
    return TracksResult(
        result_table, skipped, examples, settings, params, time.perf_counter() - start
    )
