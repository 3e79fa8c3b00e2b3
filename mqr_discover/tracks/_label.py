"""The motion label of a track: mean turning angle normalised to the 10 ms convention, with a
bootstrap interval.

The simulator's θ̄ is the mean signed turning between velocity samples 10 ms apart, i.e. the
total signed turning × 0.01 s / T. Averaged per frame instead, θ̄ would grow in proportion
to the frame interval for the same motion; so a track's θ̄ is its total signed turning between
consecutive frames × 0.01 s / its duration, and the project's threshold applies as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reference_model import classify

from ._velocity import smooth_track, velocity_noise

FloatArray = NDArray[np.float64]

#: The simulator's label sampling interval, to which θ̄ is normalised [s].
LABEL_INTERVAL_S = 0.01


#: A velocity sample slower than this many standard deviations of its own noise has no
#: direction: turning to or from it is not counted (a still particle is straight).
MIN_SPEED_SIGMAS = 5.0


def normalised_turning(
    velocity: FloatArray, frame_interval_s: float, min_speed: float | FloatArray = 0.0
) -> FloatArray:
    """θ̄ of velocity series (..., n, 2) sampled every ``frame_interval_s``, per 10 ms [deg].

    Turning between two samples is counted only when both are faster than ``min_speed``
    (the speed that the localisation noise alone gives; one value or one per sample): the
    direction of a velocity below the noise is noise, and rounding alone can turn a still
    particle's by 45°.
    """
    v = np.asarray(velocity, dtype=np.float64)
    n = v.shape[-2]
    a, b = v[..., :-1, :], v[..., 1:, :]
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    step = np.arctan2(cross, dot)
    speed = np.hypot(v[..., 0], v[..., 1])
    floor = np.broadcast_to(np.asarray(min_speed, dtype=np.float64), (n,))
    moving = (speed[..., :-1] > floor[:-1]) & (speed[..., 1:] > floor[1:])
    total = np.degrees(np.where(moving, step, 0.0).sum(axis=-1))
    return total * LABEL_INTERVAL_S / ((n - 1) * frame_interval_s)


@dataclass(frozen=True)
class TrackLabel:
    """Label of one track and how sure it is.

    Attributes
    ----------
    mean_turning_deg : float — θ̄ per 10 ms [deg]
    low_deg, high_deg : float — bootstrap interval of θ̄ [deg]
    label : int — :class:`~reference_model.Label` code of θ̄
    uncertain : bool — the interval reaches another label
    """

    mean_turning_deg: float
    low_deg: float
    high_deg: float
    label: int
    uncertain: bool


def label_track(
    position_um: FloatArray,
    velocity_um_s: FloatArray,
    window: int,
    noise_um: float,
    frame_interval_s: float,
    *,
    threshold_deg: float,
    n_bootstrap: int,
    confidence: float,
    rng: np.random.Generator,
) -> TrackLabel:
    """Label a smoothed track; the interval comes from a parametric bootstrap.

    Each bootstrap replicate is the smoothed track plus fresh Gaussian noise of the estimated
    level, smoothed again with the same window: the spread of its θ̄ is the spread that the
    localisation noise gives the measurement.

    Parameters
    ----------
    position_um, velocity_um_s : ndarray, shape (n, 2)
        Smoothed positions [µm] and velocities [µm/s].
    window : int
        Savitzky–Golay window used [frames].
    noise_um : float
        Localisation noise per coordinate [µm]; velocities slower than
        :data:`MIN_SPEED_SIGMAS` times the noise it gives them have no direction.
    frame_interval_s : float
        Time between frames [s].
    threshold_deg : float
        Straightness threshold on θ̄ [deg].
    n_bootstrap : int
        Replicates (0: no interval, it is θ̄ itself).
    confidence : float
        Coverage of the interval, e.g. 0.95.
    rng : numpy Generator
        Draws the replicate noise.
    """
    min_speed = MIN_SPEED_SIGMAS * velocity_noise(
        noise_um, window, frame_interval_s, len(velocity_um_s)
    )
    theta = float(normalised_turning(velocity_um_s, frame_interval_s, min_speed))
    low = high = theta
    if n_bootstrap > 0:
        noise = noise_um * rng.standard_normal((n_bootstrap, *position_um.shape))
        _, vel = smooth_track(position_um[None] + noise, frame_interval_s, window)
        replicates = normalised_turning(vel, frame_interval_s, min_speed)
        tail = 50.0 * (1.0 - confidence)
        low, high = (float(q) for q in np.percentile(replicates, [tail, 100.0 - tail]))
        low, high = min(low, theta), max(high, theta)
    codes = classify(np.array([theta, low, high]), threshold_deg)
    return TrackLabel(theta, low, high, int(codes[0]), bool(len(set(codes.tolist())) > 1))
