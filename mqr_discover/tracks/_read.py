"""Reading and checking trackpy tables: one :class:`Track` per usable particle, and the reasons
why the others were skipped.

Particle ids and frame numbers are kept exact (int64). Particle ids obey the one id rule of
every roller table, :data:`reference_model.MAX_ROLLER_ID` (within ±2^53, what a float64 holds
exactly), so that ``tracks.parquet``, whose ``roller_id`` is the particle id, is always a valid
initial-conditions file; ids beyond it are refused rather than merged.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import MAX_ROLLER_ID, InputError, numeric_values

from .._io import read_table
from ._settings import MAX_GAP_FRAMES, MERGED_MASS, MIN_FRAMES

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Columns a tracks table must have (trackpy's names); ``ep`` is optional.
TRACK_COLUMNS = ("frame", "particle", "x", "y")
#: Largest frame number accepted (a year of frames at 30 per second).
MAX_FRAME = 10**9
#: A step between frames this many times the particle's median step is a jump (two particles
#: linked as one, or a spot lost to a neighbour): the particle is skipped, the jump named.
JUMP_FACTOR = 20.0
#: Largest |position| accepted [µm] (1 km): beyond it the model's arithmetic loses meaning.
MAX_POSITION_UM = 1e9


@dataclass(frozen=True, eq=False)
class Track:
    """Positions of one particle, in µm in a right-handed frame (z up).

    Attributes
    ----------
    particle : int
        trackpy's particle id.
    first_frame : int
        Frame number of the first position (the particle's t = 0).
    frames : ndarray of int64, shape (n,)
        Frame of each position relative to ``first_frame`` (0 first, increasing; a gap is a
        missing number).
    xy_um : ndarray, shape (n, 2)
        Positions [µm] at t = frames × Δt.
    ep_um : float or None
        Median localisation uncertainty from the table's known ``ep`` values [µm], if there
        are any.
    n_ep_unknown : int
        Positions whose ``ep`` is negative or missing: trackpy writes a negative ``ep`` where
        its background estimate exceeds the spot's signal, i.e. the uncertainty is unknown.
    n_merged_cut : int
        Positions of the particle left out because merged spots (``MERGED_MASS``) cut it:
        the merged ones and the pieces other than the longest, which is this track.
    """

    particle: int
    first_frame: int
    frames: IntArray
    xy_um: FloatArray
    ep_um: float | None
    n_ep_unknown: int = 0
    n_merged_cut: int = 0

    @property
    def n_frames(self) -> int:
        """Number of positions n (frames that exist)."""
        return int(self.xy_um.shape[0])

    @property
    def span(self) -> int:
        """Frames from the first to the last, gaps included."""
        return int(self.frames[-1]) + 1

    @property
    def n_missing(self) -> int:
        """Frames missing inside the track (bridged gaps)."""
        return self.span - self.n_frames

    @property
    def observed(self) -> NDArray[np.bool_]:
        """Mask (span,) of the frames that exist."""
        mask = np.zeros(self.span, dtype=bool)
        mask[self.frames] = True
        return mask

    def filled(self) -> FloatArray:
        """Positions (span, 2) at every frame, the missing ones interpolated (cubic spline)."""
        if self.n_missing == 0:
            return self.xy_um
        from scipy.interpolate import CubicSpline

        t = self.frames.astype(np.float64)
        spline = CubicSpline(t, self.xy_um, axis=0, bc_type="natural")
        out = spline(np.arange(self.span, dtype=np.float64))
        out[self.frames] = self.xy_um
        return out


@dataclass(frozen=True)
class Skipped:
    """A particle that was not analysed (or whose analysis failed), and why.

    ``kind`` is what a program reads: ``"short"``, ``"repeated frame"``, ``"gap"``,
    ``"missing position"``, ``"out of range"``, ``"jump"``, ``"merged"`` (no piece between
    its merged spots long enough), ``"bad values"`` (non-finite smoothed values) or
    ``"fit failed"``; ``reason`` is the sentence for a reader.
    """

    particle: int
    n_frames: int
    reason: str
    kind: str = "other"


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def read_tracks_table(path: str | os.PathLike[str]) -> pd.DataFrame:
    """Read a CSV or Parquet tracks table (``.parquet``/``.pq`` are Parquet, anything else CSV).

    The file must be a regular file (a FIFO or a device is refused) of bounded size.

    Raises
    ------
    InputError
        For a missing, unreadable or malformed file, on one line naming it.
    """
    return read_table(path, what="tracks table")


def _numbers(column: pd.Series, name: str) -> FloatArray:
    """A column as float64, NaN where a value is missing (an integer beyond float64: ±inf)."""
    values = numeric_values(column, name, "the tracks table")
    text = column.notna().to_numpy() & np.isnan(values)
    if text.any():
        raise InputError(
            f"column {name} of the tracks table has non-numeric value(s), e.g. "
            f"{column[text].iloc[0]!r}"
        )
    return values


def _whole_numbers(column: pd.Series, name: str, low: int, high: int, why: str = "") -> IntArray:
    """An exact int64 column with values in [low, high] (``why``: said of a value outside)."""
    what = f"column {name} of the tracks table"
    if column.dtype == bool:
        raise InputError(f"{what} holds booleans; give whole numbers")
    if pd.api.types.is_integer_dtype(column.dtype) and column.hasnans:
        raise InputError(f"{what} has {int(column.isna().sum())} missing value(s)")
    if pd.api.types.is_integer_dtype(column.dtype):
        if column.dtype == np.uint64 and len(column) and int(column.max()) > high:
            raise InputError(
                f"{what} has {int(column.max())}, outside the accepted {low} to {high}"
            )
        values = column.to_numpy(np.int64)
    else:
        if column.dtype == object:
            # strings of digits (too long for int64 in a CSV): parse exactly, then bound
            try:
                exact = [int(v) if isinstance(v, int | str) else v for v in column]
            except ValueError:
                exact = None
            if exact is not None and all(isinstance(v, int) for v in exact):
                worst = max(exact, key=lambda v: max(v - high, low - v))
                if not low <= worst <= high:
                    raise InputError(
                        f"{what} has {str(worst)[:25]}, outside the accepted {low} to {high}{why}"
                    )
                return np.array(exact, dtype=np.int64)
        floats = _numbers(column, name)
        if not np.all(np.isfinite(floats)):
            raise InputError(f"{what} has {int((~np.isfinite(floats)).sum())} missing value(s)")
        if not np.all(floats == np.round(floats)):
            raise InputError(f"{what} must hold whole numbers")
        if np.any(np.abs(floats) >= MAX_ROLLER_ID):  # 2^53 + 1 reads as 2^53
            raise InputError(
                f"{what} has values of 2^53 or more written as floating point, which cannot "
                "hold them exactly (ids would merge)"
            )
        values = floats.astype(np.int64)
    if len(values) and (values.min() < low or values.max() > high):
        bad = values[(values < low) | (values > high)][0]
        raise InputError(f"{what} has {int(bad)}, outside the accepted {low} to {high}{why}")
    return values


def split_tracks(
    table: pd.DataFrame,
    *,
    pixel_size_um: float,
    mirror_y: bool = False,
    min_frames: int = MIN_FRAMES,
    max_gap_frames: int = MAX_GAP_FRAMES,
    merged_mass: float = MERGED_MASS,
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
    max_gap_frames : int
        Longest run of missing frames bridged inside a particle; longer gaps skip it.
    merged_mass : float
        With a ``mass`` column (trackpy's), a spot brighter than this × its particle's median
        mass is two rollers in one spot: the particle is cut at such spots and the longest
        piece between them analysed (``Track.n_merged_cut`` counts what is left out).

    Returns
    -------
    tracks : list of Track
        Usable particles, by increasing particle id.
    skipped : list of Skipped
        Particles with fewer than ``min_frames`` frames, a long gap, a repeated frame, or a
        missing (NaN) or out-of-range position, or a jump between frames (``JUMP_FACTOR``;
        the reason names the frame), or no piece of ``min_frames`` between merged spots, each
        with its kind and reason.

    Raises
    ------
    InputError
        For a missing column, non-numeric values, ids or frames that cannot be held exactly,
        or an empty table. A negative or missing ``ep`` is that position's uncertainty unknown
        (counted in the track's ``n_ep_unknown``), never an error.
    """
    missing = [c for c in TRACK_COLUMNS if c not in table.columns]
    if missing:
        raise InputError(
            f"the tracks table lacks column(s) {', '.join(missing)} "
            f"(it needs {', '.join(TRACK_COLUMNS)}, as trackpy writes them)"
        )
    if len(table) == 0:
        raise InputError("the tracks table has no rows")
    frame = _whole_numbers(table["frame"], "frame", 0, MAX_FRAME)
    particle = _whole_numbers(
        table["particle"],
        "particle",
        -MAX_ROLLER_ID,
        MAX_ROLLER_ID,
        " (+-2^53, the roller ids of every table: tracks.parquet is an initial-conditions file)",
    )
    raw = np.column_stack([_numbers(table[c], c) for c in ("x", "y")])
    with np.errstate(over="ignore", invalid="ignore"):
        xy = raw * float(pixel_size_um)
    if mirror_y:
        xy[:, 1] = -xy[:, 1]
    ep = None
    if "ep" in table.columns:
        # trackpy's own table, as it writes it: a negative ep (background estimate above the
        # signal) or a missing one says "unknown" for that localisation
        ep_px = _numbers(table["ep"], "ep")
        with np.errstate(over="ignore", invalid="ignore"):
            ep = np.where(ep_px >= 0, ep_px * float(pixel_size_um), np.nan)
    mass = _numbers(table["mass"], "mass") if "mass" in table.columns else None
    tracks: list[Track] = []
    skipped: list[Skipped] = []
    order = np.lexsort((frame, particle))
    ids, starts = np.unique(particle[order], return_index=True)
    for pid, rows in zip(ids, np.split(order, starts[1:]), strict=True):
        n_all, n_cut = len(rows), 0
        problem = None
        if mass is not None and n_all >= min_frames:
            rows, problem = _unmerged(rows, frame, mass, merged_mass, min_frames)
            n_cut = n_all - len(rows)
        problem = problem or _problem(frame[rows], raw[rows], xy[rows], min_frames, max_gap_frames)
        if problem is not None:
            skipped.append(Skipped(int(pid), n_all, problem[1], problem[0]))
            continue
        ep_um, n_unknown = None, 0
        if ep is not None:
            known = np.isfinite(ep[rows])
            n_unknown = int((~known).sum())
            if known.any():
                ep_um = float(np.median(ep[rows][known]))
        first = int(frame[rows[0]])
        tracks.append(
            Track(int(pid), first, frame[rows] - first, xy[rows], ep_um, n_unknown, n_cut)
        )
    return tracks, skipped


def _unmerged(
    rows: IntArray, frame: IntArray, mass: FloatArray, factor: float, min_frames: int
) -> tuple[IntArray, tuple[str, str] | None]:
    """A particle's rows (sorted by frame) without its merged spots: the longest piece
    between them, or a problem when no piece has ``min_frames`` rows."""
    m = mass[rows]
    finite = np.isfinite(m)
    if not finite.any():
        return rows, None
    typical = float(np.median(m[finite]))
    if not typical > 0:  # not a brightness this rule can read
        return rows, None
    merged = finite & (m > factor * typical)
    if not merged.any():
        return rows, None
    cuts = np.flatnonzero(merged)
    pieces = [piece[1:] if k else piece for k, piece in enumerate(np.split(rows, cuts))]
    longest = max(pieces, key=len)
    if len(longest) >= min_frames:
        return longest, None
    return rows, (
        "merged",
        f"{len(cuts)} spot(s) brighter than {factor:g} x its median mass (two rollers in one "
        f"spot, first at frame {int(frame[rows[cuts[0]]])}): no piece between them has "
        f"{min_frames} frames (--merged-mass)",
    )


def _problem(
    frames: IntArray, raw: FloatArray, xy: FloatArray, min_frames: int, max_gap: int
) -> tuple[str, str] | None:
    """Why a particle cannot be analysed, as (kind, reason), or None."""
    if len(frames) < min_frames:
        return "short", f"only {len(frames)} frame(s), fewer than {min_frames}"
    steps = np.diff(frames)
    if np.any(steps == 0):
        return "repeated frame", f"frame {int(frames[1:][steps == 0][0])} appears more than once"
    if np.any(steps > max_gap + 1):
        where = int(np.argmax(steps > max_gap + 1))
        return "gap", (
            f"gap of {int(steps[where] - 1)} missing frames after frame {int(frames[where])}, "
            f"longer than the {max_gap} bridged (--max-gap-frames)"
        )
    nan = np.isnan(raw).any(axis=1)
    if nan.any():
        return "missing position", (
            f"{int(nan.sum())} missing (NaN) position(s), first at frame {int(frames[nan][0])}"
        )
    huge = ~(np.abs(xy) <= MAX_POSITION_UM).all(axis=1)
    if huge.any():
        value = float(np.max(np.abs(xy[huge])))
        return "out of range", (
            f"{int(huge.sum())} position(s) beyond {MAX_POSITION_UM:g} um (x, y times the pixel "
            f"size), e.g. {value:.3g} um at frame {int(frames[huge][0])}: check the coordinates "
            "and --pixel-size-um"
        )
    jump = _jump(frames, xy)
    return None if jump is None else ("jump", jump)


def _jump(frames: IntArray, xy: FloatArray) -> str | None:
    """The first jump inside a track (``JUMP_FACTOR``), or None."""
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1) / np.diff(frames)
    typical = float(np.median(step)) if len(step) else 0.0
    if not typical > 0:
        return None
    jumps = np.flatnonzero(step > JUMP_FACTOR * typical)
    if not len(jumps):
        return None
    k = int(jumps[0])
    return (
        f"jumps {step[k] * (frames[k + 1] - frames[k]):.3g} um at frame {int(frames[k + 1])}, "
        f"{step[k] / typical:.0f} times its median step: two particles linked as one? (skipped "
        f"whole; relink, or split the track there; {len(jumps)} jump(s))"
    )
