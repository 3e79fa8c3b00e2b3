"""A ``tracks --infer`` output directory read back as one recording of the joint fit: its drive,
its particles' positions and fitted states, and whether its field phase was fitted."""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reference_model import PAM2_PER_AM2, InputError, RollerParameters

from .._inputs import read_parameters
from .._io import read_json, read_table, verify_files
from ._infer import MOMENT_BOUND_PAM2, speed_bound
from ._joint import JointParticle
from ._model import Drive, rotation
from ._result import MANIFEST_FILE, POSITIONS_FILE, TABLE_FILES, TRACKS_FILE

#: Fewest positions of a particle in the joint fit.
MIN_POSITIONS = 8
#: A particle's state read back is kept this far inside the fit's bounds (relative).
INSIDE_BOUNDS = 0.999
_STATE = ("m0_x_Am2", "m0_y_Am2", "m0_z_Am2")
_NEEDED = (
    "particle",
    "first_frame",
    "noise_um",
    "start_phase_deg",
    "field_mT",
    "fit_window_frames",
    "mean_speed_um_s",
    *_STATE,
    "v0_um_s",
    "psi_deg",
)


@dataclass(eq=False)
class Recording:
    """One recording: its drive and particles.

    Attributes
    ----------
    path : str — the tracks directory
    drive : Drive
    params : RollerParameters — the parameters it was analysed with
    phase_fitted : bool — its field phase was fitted (``--field-phase-deg auto``), so the joint
        fit corrects it
    phase_deg : float — its field phase at frame 0 [deg]
    digest : str — SHA-256 of the positions analysed (one recording given twice is refused)
    y_axis : {"up", "down"} — the y axis of its table
    table_digest : str or None — the digest ``tracks`` recorded of its table (None from an
        older version)
    particles : list of JointParticle
    window_frames : int — the longest fitting window [frames]
    """

    path: str
    drive: Drive
    params: RollerParameters
    phase_fitted: bool
    phase_deg: float
    digest: str
    y_axis: str = "down"
    table_digest: str | None = None
    particles: list[JointParticle] = field(default_factory=list)
    window_frames: int = 0


def _digest(pos: pd.DataFrame) -> str:
    """Content of the positions, whatever their row order."""
    ordered = pos.sort_values(["particle", "frame"])
    h = hashlib.sha256()
    for column in ("particle", "frame", "x_um", "y_um"):
        h.update(np.ascontiguousarray(ordered[column].to_numpy()).tobytes())
    return h.hexdigest()


def read_recording(path: str | os.PathLike[str], index: int) -> Recording:
    """Read one ``tracks --infer`` output directory.

    Parameters
    ----------
    path : path
        The directory.
    index : int
        Its place among the recordings (the first element of each particle's key).

    Raises
    ------
    InputError
        For a directory that is not a ``tracks --infer`` output, or that holds no particle
        with a fit and its positions.
    """
    base = Path(path)
    where = f"--tracks {base}"
    if not base.is_dir():
        raise InputError(f"{where}: not a directory (give a tracks --infer output directory)")
    manifest = read_json(base / MANIFEST_FILE, what="tracks manifest")
    if not isinstance(manifest, dict) or manifest.get("kind") != "mqr-discover tracks":
        raise InputError(f"{where}: manifest.json is not that of mqr-discover tracks")
    try:
        params = read_parameters(base / MANIFEST_FILE)
        settings = manifest["settings"]
        dt = float(settings["frame_interval_s"])
        frequency = float(settings["frequency_hz"])
        orientation = manifest["orientation"]
        # a phase calibrated earlier is an estimate too: calibrated again, it is free
        phase_fitted = orientation["phase_source"] in ("fitted", "calibrated")
        y_axis = str(orientation["y_axis"])
        table_digest = manifest.get("table_digest")
        phase = float(orientation["field_phase_deg"])
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{where}: manifest.json lacks the tracks settings ({exc})") from exc
    verify_files(base, manifest, TABLE_FILES, what="tracks output")
    if not (base / POSITIONS_FILE).exists():
        raise InputError(f"{where} has no {POSITIONS_FILE}: run tracks with --infer (this version)")
    table = read_table(base / TRACKS_FILE, what="tracks table")
    pos = read_table(base / POSITIONS_FILE, what="positions table")
    missing = sorted(set(_NEEDED) - set(table.columns))
    if missing or not {"particle", "frame", "x_um", "y_um"} <= set(pos.columns):
        raise InputError(
            f"{where}: {TRACKS_FILE} lacks {', '.join(missing) or 'nothing'} or "
            f"{POSITIONS_FILE} its columns: run tracks with --infer"
        )
    fields = table["field_mT"].to_numpy(np.float64)
    if len(table) == 0 or not np.all(fields == fields[0]):
        raise InputError(f"{where}: no particle, or more than one field, in {TRACKS_FILE}")
    drive = Drive(frequency, float(fields[0]), dt, params)
    rec = Recording(
        str(base),
        drive,
        params,
        phase_fitted,
        phase,
        _digest(pos),
        y_axis,
        table_digest if isinstance(table_digest, str) else None,
    )
    groups = dict(tuple(pos.groupby("particle")))
    for row in table.itertuples(index=False):
        particle = _particle(row, groups.get(int(row.particle)), index, drive)
        if particle is not None:
            rec.particles.append(particle)
            rec.window_frames = max(rec.window_frames, particle.span)
    if not rec.particles:
        raise InputError(f"{where}: no particle with a fit and its positions")
    return rec


def _particle(
    row: Any, positions: pd.DataFrame | None, index: int, drive: Drive
) -> JointParticle | None:
    """One particle of a tracks table with its positions in the fitting window, or None."""
    if positions is None:
        return None
    g = positions.sort_values("frame")
    first = int(row.first_frame)
    window = int(row.fit_window_frames)
    noise = float(row.noise_um)
    frames = g["frame"].to_numpy(np.int64) - first
    keep = frames < window
    data = g[["x_um", "y_um"]].to_numpy(np.float64)[keep]
    if keep.sum() < MIN_POSITIONS or not np.all(np.isfinite(data)) or not noise > 0:
        return None
    psi = np.radians(float(row.psi_deg))
    v0 = float(row.v0_um_s)
    field_frame = np.array(
        [*(getattr(row, c) * PAM2_PER_AM2 for c in _STATE), v0 * np.cos(psi), v0 * np.sin(psi)],
        dtype=np.float64,
    )
    if not np.all(np.isfinite(field_frame)):
        return None
    start_phase = float(row.start_phase_deg)
    back = rotation(-start_phase)
    theta = field_frame.copy()
    theta[0:2] = back @ field_frame[0:2]
    theta[3:5] = back @ field_frame[3:5]
    speed = float(row.mean_speed_um_s)
    v_bound = speed_bound(np.array([3.0 * speed]), drive)
    limit = INSIDE_BOUNDS * np.array([MOMENT_BOUND_PAM2] * 3 + [v_bound] * 2)
    return JointParticle(
        (index, int(row.particle)),
        data,
        frames[keep],
        window,
        noise,
        start_phase,
        np.clip(theta, -limit, limit),
        v_bound,
    )


def read_recordings(paths: list[str | os.PathLike[str]]) -> list[Recording]:
    """Read every directory; refuse one recording given twice (by content, whatever its path)
    and recordings analysed with different radii or μ_r.

    Raises
    ------
    InputError
        Naming both directories.
    """
    if not paths:
        raise InputError("--tracks: give at least one tracks --infer output directory")
    recordings: list[Recording] = []
    for i, path in enumerate(paths):
        rec = read_recording(path, i)
        for other in recordings:
            if other.digest == rec.digest:
                raise InputError(
                    f"--tracks {rec.path} holds the same positions as --tracks {other.path}: one "
                    "recording given twice would count its particles twice"
                )
        first = recordings[0].params if recordings else rec.params
        if not (
            np.isclose(rec.params.mu_r, first.mu_r, rtol=1e-12)
            and np.isclose(rec.params.radius_m, first.radius_m, rtol=1e-12)
        ):
            raise InputError(
                f"--tracks {rec.path} was analysed with mu_r {rec.params.mu_r:g}, radius "
                f"{rec.params.radius_m:g} m; --tracks {recordings[0].path} with mu_r "
                f"{first.mu_r:g}, radius {first.radius_m:g} m: the ratios need one convention"
            )
        recordings.append(rec)
    return recordings
