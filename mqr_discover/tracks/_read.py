"""Reading and checking trackpy tables: one :class:`Track` per usable particle, and the reasons
why the others were skipped."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Columns a tracks table must have (trackpy's names); ``ep`` is optional.
TRACK_COLUMNS = ("frame", "particle", "x", "y")

#: Fewest frames a particle needs to be analysed.
MIN_FRAMES = 10


@dataclass(frozen=True, eq=False)
class Track:
    """Positions of one particle at consecutive frames, in µm in a right-handed frame (z up).

    Attributes
    ----------
    particle : int
        trackpy's particle id.
    first_frame : int
        Frame number of the first position (t = 0).
    xy_um : ndarray, shape (n, 2)
        Positions [µm] at t = 0, Δt, …, (n - 1) Δt.
    ep_um : float or None
        Median localisation uncertainty from the table's ``ep`` column [µm], if there is one.
    """

    particle: int
    first_frame: int
    xy_um: FloatArray
    ep_um: float | None

    @property
    def n_frames(self) -> int:
        """Number of positions n."""
        return int(self.xy_um.shape[0])


@dataclass(frozen=True)
class Skipped:
    """A particle that was not analysed, and why."""

    particle: int
    n_frames: int
    reason: str


def read_tracks_table(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a CSV or Parquet tracks table (``.parquet``/``.pq`` are Parquet, anything else CSV).

    Raises
    ------
    ValueError
        For a missing or unreadable file.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"tracks file {path} does not exist")
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            return pd.read_parquet(path)
        return pd.read_csv(path)
    except Exception as exc:
        raise ValueError(f"cannot read tracks from {path}: {exc}") from exc


def split_tracks(
    table: pd.DataFrame,
    *,
    pixel_size_um: float,
    mirror_y: bool = False,
    min_frames: int = MIN_FRAMES,
) -> tuple[list[Track], list[Skipped]]:
    """Check a trackpy table and cut it into one :class:`Track` per particle.

    Parameters
    ----------
    table : DataFrame
        Columns ``frame, particle, x, y`` (pixels), optional ``ep`` (pixels); others ignored.
    pixel_size_um : float
        Size of a pixel [µm].
    mirror_y : bool
        Negate y, for image axes whose y points down (rows), so that x, y, z (up, along the
        electric field) is right-handed.
    min_frames : int
        Particles with fewer frames are skipped.

    Returns
    -------
    tracks : list of Track
        Usable particles, by increasing particle id.
    skipped : list of Skipped
        Particles with fewer than ``min_frames`` frames, a gap or a repeated frame, or a missing
        (NaN) or non-finite position.

    Raises
    ------
    ValueError
        For a missing column, non-numeric values, an empty table, or a non-positive pixel size.
    """
    if not (np.isfinite(pixel_size_um) and pixel_size_um > 0):
        raise ValueError(f"the pixel size must be positive, got {pixel_size_um!r}")
    missing = [c for c in TRACK_COLUMNS if c not in table.columns]
    if missing:
        raise ValueError(
            f"the tracks table lacks column(s) {', '.join(missing)} "
            f"(it needs {', '.join(TRACK_COLUMNS)}, as trackpy writes them)"
        )
    if len(table) == 0:
        raise ValueError("the tracks table has no rows")
    frame = _whole_numbers(table["frame"], "frame")
    particle = _whole_numbers(table["particle"], "particle")
    xy = np.column_stack([_numbers(table[c], c) for c in ("x", "y")]) * pixel_size_um
    if mirror_y:
        xy[:, 1] = -xy[:, 1]
    ep = _numbers(table["ep"], "ep") * pixel_size_um if "ep" in table.columns else None
    tracks: list[Track] = []
    skipped: list[Skipped] = []
    order = np.lexsort((frame, particle))
    ids, starts = np.unique(particle[order], return_index=True)
    for pid, rows in zip(ids, np.split(order, starts[1:]), strict=True):
        reason = _problem(frame[rows], xy[rows], min_frames)
        if reason is not None:
            skipped.append(Skipped(int(pid), len(rows), reason))
            continue
        ep_um = None
        if ep is not None and np.isfinite(ep[rows]).any():
            ep_um = float(np.nanmedian(ep[rows]))
        tracks.append(Track(int(pid), int(frame[rows[0]]), xy[rows], ep_um))
    return tracks, skipped


def _problem(frames: NDArray[np.int64], xy: FloatArray, min_frames: int) -> str | None:
    """Why a particle cannot be analysed, or None."""
    if len(frames) < min_frames:
        return f"only {len(frames)} frame(s), fewer than {min_frames}"
    steps = np.diff(frames)
    if np.any(steps == 0):
        return f"frame {int(frames[1:][steps == 0][0])} appears more than once"
    if np.any(steps > 1):
        where = int(np.argmax(steps > 1))
        return (
            f"gap in frames: {int(steps[steps > 1].sum() - (steps > 1).sum())} missing, first "
            f"after frame {int(frames[where])}"
        )
    bad = ~np.isfinite(xy).all(axis=1)
    if bad.any():
        return f"{int(bad.sum())} missing (NaN) position(s), first at frame {int(frames[bad][0])}"
    return None


def _numbers(column: pd.Series, name: str) -> FloatArray:
    values = pd.to_numeric(column, errors="coerce")
    text = column.notna() & values.isna()
    if text.any():
        raise ValueError(f"column {name} has non-numeric value(s), e.g. {column[text].iloc[0]!r}")
    return values.to_numpy(np.float64)


def _whole_numbers(column: pd.Series, name: str) -> NDArray[np.int64]:
    values = _numbers(column, name)
    if not np.all(np.isfinite(values)):
        raise ValueError(f"column {name} has {int((~np.isfinite(values)).sum())} missing value(s)")
    if not np.all(values == np.round(values)):
        raise ValueError(f"column {name} must hold whole numbers")
    return values.astype(np.int64)
