"""What a run's outcome says about its options: broken linking, fits that mostly fail, labels
that are mostly anomalous. Each check returns a warning line, or None when nothing is wrong."""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


def fragments(
    frame: NDArray[np.int64],
    particle: NDArray[np.int64],
    xy_um: FloatArray,
    n_short: int,
    *,
    min_frames: int,
    pixel_size_um: float,
    frame_interval_s: float,
) -> str | None:
    """Warn when most particles are fragments (fewer than ``min_frames`` frames).

    A particle linked too strictly ends where it moved further than trackpy's search range in
    one frame, and a new particle starts near there in the next frame. The distance from each
    fragment's last position to the nearest first position one frame later is the step the
    data imply; the linking needs a search range above its upper tail.

    Parameters
    ----------
    frame, particle : ndarray of int64, shape (N,)
        The table's frames and particle ids.
    xy_um : ndarray, shape (N, 2)
        Positions [µm].
    n_short : int
        Particles skipped for having fewer than ``min_frames`` frames.
    min_frames : int
    pixel_size_um, frame_interval_s : float
    """
    ok = np.isfinite(xy_um).all(axis=1)
    frame, particle, xy_um = frame[ok], particle[ok], xy_um[ok]
    table = pd.DataFrame({"frame": frame, "particle": particle, "x": xy_um[:, 0], "y": xy_um[:, 1]})
    groups = table.sort_values("frame").groupby("particle", sort=False)
    n_total = groups.ngroups
    if n_total == 0 or n_short * 2 <= n_total:
        return None
    first, last = groups.head(1), groups.tail(1)
    from scipy.spatial import cKDTree

    steps = []
    starts = {k: g[["x", "y"]].to_numpy() for k, g in first.groupby("frame")}
    for k, ends in last.groupby("frame"):
        later = starts.get(int(k) + 1)
        if later is None or len(later) == 0:
            continue
        distance, _ = cKDTree(later).query(ends[["x", "y"]].to_numpy())
        steps.append(distance)
    message = (
        f"most particles are fragments: {n_short} of {n_total} have fewer than {min_frames} "
        "frames, so the linking probably broke the tracks"
    )
    if not steps:
        return message + "; link again with a larger search_range"
    d = np.concatenate(steps)
    typical, high = float(np.median(d)), float(np.percentile(d, 95))
    return (
        f"{message}: a fragment's end and the nearest particle starting one frame later are "
        f"{typical / pixel_size_um:.3g} px apart (median; {typical / frame_interval_s:.3g} um/s), "
        f"{high / pixel_size_um:.3g} px at the 95th percentile; link again with trackpy's "
        f"search_range of at least {1.25 * high / pixel_size_um:.3g} px"
    )


def fits(n_converged: int, n_fitted: int, y_axis: str, phase: str) -> str | None:
    """Warn when most fits did not converge, naming the options to check."""
    if n_fitted == 0 or 2 * n_converged >= n_fitted:
        return None
    return (
        f"most fits did not converge ({n_converged} of {n_fitted}): the model does not reproduce "
        f"these tracks as given; check --y-axis (used: {y_axis}), --field-phase-deg (used: "
        f"{phase}), --frequency-hz, --field-mT, --frame-interval-s, --pixel-size-um and the "
        "mobilities (--parameters; calibrate --tracks fits them); --y-axis auto and "
        "--field-phase-deg auto fit the first two"
    )


def labels(n_anomalous: int, n_turning: int, y_axis: str) -> str | None:
    """Warn when most turning particles are anomalous: rollers mostly turn with the field."""
    if n_turning < 3 or 2 * n_anomalous <= n_turning:
        return None
    return (
        f"most labels are anomalous ({n_anomalous} of {n_turning} turning particles): rollers "
        f"mostly turn with the field; check --y-axis (used: {y_axis}; image rows point down: "
        "--y-axis down, or auto) and that the field turns clockwise seen from +z"
    )


def orientation(
    determined: bool,
    y_axis_fitted: bool,
    phase_fitted: bool,
    converged: dict[str, int],
    n_probes: int,
) -> str | None:
    """Warn when an ``auto`` orientation or phase was decided weakly or not at all: too few
    probes converged, or nearly as many in the other handedness."""
    if determined or not (y_axis_fitted or phase_fitted):
        return None
    what = " and ".join(
        w for w, on in (("the y axis", y_axis_fitted), ("the field phase", phase_fitted)) if on
    )
    counts = ", ".join(f"{k} {v}" for k, v in converged.items())
    return (
        f"{what} decided weakly: of {n_probes} probe particle(s) fitted, converged {counts} "
        "(a decision needs 3, and 3 times as many as the other handedness); the values used may "
        "be wrong: give more --orientation-particles, check --frequency-hz, --field-mT and the "
        "mobilities, or give --y-axis and --field-phase-deg"
    )
