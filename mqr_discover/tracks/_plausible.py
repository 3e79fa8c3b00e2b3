"""Whether the options of ``tracks`` are plausible for the data: the speeds the frame interval
and the pixel size give, and the field. Each check returns a warning line naming the likely
slip (a frame rate typed as the interval, nanometres as micrometres, gauss as millitesla), or
None; the run goes on either way."""

from __future__ import annotations

import numpy as np

from reference_model import field_slip_mT

from ._read import Track

#: Median speeds of Quincke rollers [µm/s] this side of which the frame interval or the pixel
#: size is likely wrong (the paper's speeds are 20 to 200 µm/s; a factor 10 either way).
PLAUSIBLE_SPEED_UM_S = (2.0, 2000.0)


def median_speed(tracks: list[Track], frame_interval_s: float) -> float:
    """Median over the particles of each one's median speed between frames [µm/s]."""
    per_particle = []
    for track in tracks:
        steps = np.linalg.norm(np.diff(track.xy_um, axis=0), axis=1)
        frames = np.diff(track.frames)
        if len(steps):
            per_particle.append(float(np.median(steps / (frames * frame_interval_s))))
    return float(np.median(per_particle)) if per_particle else float("nan")


def speeds(tracks: list[Track], *, frame_interval_s: float, pixel_size_um: float) -> str | None:
    """Warn when the particles' median speed is implausible for rollers, naming the likely slip.

    Parameters
    ----------
    tracks : list of Track
        The usable particles (positions in µm).
    frame_interval_s, pixel_size_um : float
        The options the speeds follow from.
    """
    speed = median_speed(tracks, frame_interval_s)
    low, high = PLAUSIBLE_SPEED_UM_S
    if not np.isfinite(speed) or low <= speed <= high:
        return None
    text = (
        f"the particles' median speed is {speed:.3g} um/s at --frame-interval-s "
        f"{frame_interval_s:g} and --pixel-size-um {pixel_size_um:g}, outside the {low:g} to "
        f"{high:g} um/s of rollers"
    )
    fps = speed * frame_interval_s**2  # the speed if the interval were 1 / frame_interval_s
    if frame_interval_s >= 1 and low <= fps <= high:
        return (
            f"{text}: is {frame_interval_s:g} the frame rate? (--fps {frame_interval_s:g} gives "
            f"{fps:.3g} um/s)"
        )
    for factor, unit in ((1e-3, "nm"), (1e3, "mm")):
        if low <= speed * factor <= high:
            return (
                f"{text}: is the pixel size in {unit}? (--pixel-size-um "
                f"{pixel_size_um * factor:g} gives {speed * factor:.3g} um/s)"
            )
    return f"{text}: check both"


def field(field_mT: float | None) -> str | None:
    """Warn when ``--field-mT`` lies outside the plausible fields, naming the likely slip."""
    slip = None if field_mT is None else field_slip_mT(field_mT)
    return None if slip is None else f"--field-mT {slip}"
