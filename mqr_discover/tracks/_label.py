"""The motion label of a track: mean turning angle normalised to the 10 ms convention, with a
bootstrap interval.

The simulator's θ̄ is the mean signed turning between velocity samples 10 ms apart, i.e. the
total signed turning × 0.01 s / T. Averaged per frame instead, θ̄ would grow in proportion
to the frame interval for the same motion; so a track's θ̄ is its total signed turning between
consecutive frames × 0.01 s / its duration, and the project's threshold applies as it is.

The total turning telescopes: it is set by the directions of the first and last velocities
(and the turns in between). There the Savitzky–Golay polynomial is extrapolated over a window
that, for a roller turning tens of degrees per frame with the field, spans a large part of a
turn, and its derivative's direction is biased by degrees — a bias that noise replicates do
not show (smoothing is linear). So the interval also holds a second estimator whose end
velocities use the shortest window (less bias, more noise), with an allowance for the bias
that remains (:func:`end_direction_error`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import savgol_coeffs

from reference_model import classify

from ._velocity import POLYORDER, smooth_track, velocity_noise

FloatArray = NDArray[np.float64]

#: The simulator's label sampling interval, to which θ̄ is normalised [s].
LABEL_INTERVAL_S = 0.01


#: A velocity sample slower than this many standard deviations of its own noise has no
#: direction: turning to or from it is not counted (a still particle is straight).
MIN_SPEED_SIGMAS = 5.0

#: The shortest Savitzky–Golay window of :data:`POLYORDER` [frames]: the end velocities of the
#: interval's second estimator.
END_WINDOW = POLYORDER + 2 if POLYORDER % 2 else POLYORDER + 3

#: In the second estimator, a sample slower than this many standard deviations (of the full
#: window's velocity noise) is skipped and the turning bridged across it, so that a roller that
#: slows down keeps the turns it makes while slow.
BRIDGE_SPEED_SIGMAS = 3.0

#: The second estimator smooths its ends over the longest window whose end velocities err by
#: at most this much for a uniform turn at the rate measured there [deg].
END_ERROR_DEG = 0.25


def _turn(a: FloatArray, b: FloatArray) -> FloatArray:
    """The signed angle [rad] from each velocity of ``a`` to the one of ``b`` (..., 2), in
    (-π, π]; positive is counter-clockwise."""
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    return np.arctan2(cross, dot)


def _per_label_interval(total_deg: Any, n: int, frame_interval_s: float) -> Any:
    """A total turning [deg] over ``n`` samples (an array or a number, kept so) as θ̄, per
    :data:`LABEL_INTERVAL_S`."""
    return total_deg * LABEL_INTERVAL_S / ((n - 1) * frame_interval_s)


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
    step = _turn(v[..., :-1, :], v[..., 1:, :])
    speed = np.hypot(v[..., 0], v[..., 1])
    floor = np.broadcast_to(np.asarray(min_speed, dtype=np.float64), (n,))
    moving = (speed[..., :-1] > floor[:-1]) & (speed[..., 1:] > floor[1:])
    total = np.degrees(np.where(moving, step, 0.0).sum(axis=-1))
    return _per_label_interval(total, n, frame_interval_s)


def bridged_turning(
    velocity: FloatArray, speed: FloatArray, floor: FloatArray, frame_interval_s: float
) -> FloatArray:
    """θ̄ of velocity series (..., n, 2) per 10 ms [deg], over the samples whose ``speed``
    (..., n) exceeds ``floor`` (n,): the turning between two such samples is counted whatever
    lies between them (unlike :func:`normalised_turning`, which drops the steps to and from a
    slow sample)."""
    v = np.asarray(velocity, dtype=np.float64)
    n = v.shape[-2]
    moving = speed > floor
    index = np.broadcast_to(np.arange(n), moving.shape)
    last = np.maximum.accumulate(np.where(moving, index, -1), axis=-1)
    previous = np.concatenate([np.full((*moving.shape[:-1], 1), -1), last[..., :-1]], axis=-1)
    counted = moving & (previous >= 0)
    a = np.take_along_axis(v, np.maximum(previous, 0)[..., None], axis=-2)
    total = np.degrees(np.where(counted, _turn(a, v), 0.0).sum(axis=-1))
    return _per_label_interval(total, n, frame_interval_s)


def end_direction_error(turn_per_frame_rad: float, at_end: bool, window: int = END_WINDOW) -> float:
    """Direction error [rad] of the Savitzky–Golay velocity over ``window`` frames at the first
    (``at_end`` False) or last sample of a motion turning uniformly by ``turn_per_frame_rad``
    per frame: |arg(Σ c_k e^{iΩk} / (iΩ e^{iΩj}))|, c the filter's weights, j the sample."""
    omega = float(turn_per_frame_rad)
    if omega == 0.0 or not np.isfinite(omega):
        return 0.0
    pos = window - 1 if at_end else 0
    c = savgol_coeffs(window, POLYORDER, deriv=1, pos=pos, use="dot")
    k = np.arange(window)
    estimate = np.sum(c * np.exp(1j * omega * k))
    return float(abs(np.angle(estimate / (1j * omega * np.exp(1j * omega * pos)))))


def _short_ends(
    track_um: FloatArray,
    position_um: FloatArray,
    velocity_um_s: FloatArray,
    window: int,
    dt: float,
    end_window: int,
) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities (..., n, 2) with the first and last ``window // 2`` samples
    taken from the ``end_window`` smoothing of ``track_um``."""
    half = window // 2
    if half == 0 or window <= end_window:
        return position_um, velocity_um_s
    pos_e, vel_e = smooth_track(track_um, dt, end_window)
    pos, vel = position_um.copy(), velocity_um_s.copy()
    for out, ends in ((pos, pos_e), (vel, vel_e)):
        out[..., :half, :] = ends[..., :half, :]
        out[..., -half:, :] = ends[..., -half:, :]
    return pos, vel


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
    track_um: FloatArray,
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
    localisation noise gives the measurement. The interval is the hull of that interval and
    of the second estimator's (end velocities over the longest window, from
    :data:`END_WINDOW` frames, that errs by at most :data:`END_ERROR_DEG` for a uniform turn
    at the rate measured there; turning bridged across slow samples; replicates from the same
    noise draws), the latter widened by the direction error of its end velocities for that
    turn (:func:`end_direction_error`); θ̄ itself is the first estimator's.

    Parameters
    ----------
    track_um : ndarray, shape (n, 2)
        The measured positions (missing frames filled in) [µm].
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
    n = len(velocity_um_s)
    min_speed = MIN_SPEED_SIGMAS * velocity_noise(noise_um, window, frame_interval_s, n)
    dt = frame_interval_s
    theta = float(normalised_turning(velocity_um_s, dt, min_speed))
    low = high = theta
    if n_bootstrap > 0:
        noise = noise_um * rng.standard_normal((n_bootstrap, *position_um.shape))
        tail = 50.0 * (1.0 - confidence)
        _, vel = smooth_track(position_um[None] + noise, dt, window)
        replicates = normalised_turning(vel, dt, min_speed)
        low, high = (float(q) for q in np.percentile(replicates, [tail, 100.0 - tail]))
        low_s, high_s = _short_end_interval(
            track_um, position_um, velocity_um_s, window, dt, min_speed, noise, tail
        )
        low, high = min(low, theta, low_s), max(high, theta, high_s)
    codes = classify(np.array([theta, low, high]), threshold_deg)
    return TrackLabel(theta, low, high, int(codes[0]), bool(len(set(codes.tolist())) > 1))


def _short_end_interval(
    track_um: FloatArray,
    position_um: FloatArray,
    velocity_um_s: FloatArray,
    window: int,
    dt: float,
    min_speed: FloatArray,
    noise: FloatArray,
    tail: float,
) -> tuple[float, float]:
    """The second estimator's interval [deg]: its value and its replicates' percentiles
    (``tail`` and ``100 - tail``, replicates from the same ``noise`` draws, shape
    (n_bootstrap, n, 2)), widened by its end allowance; a still track's is 0."""
    n = len(velocity_um_s)
    floor = np.broadcast_to(min_speed * (BRIDGE_SPEED_SIGMAS / MIN_SPEED_SIGMAS), (n,))
    end_window = _end_window(velocity_um_s, window)
    pos_s, vel_s = _short_ends(track_um, position_um, velocity_um_s, window, dt, end_window)
    speed = np.hypot(velocity_um_s[:, 0], velocity_um_s[:, 1])
    moves = float(_moves(speed, min_speed))
    theta_s = float(bridged_turning(vel_s, speed, floor, dt)) * moves
    rep = pos_s[None] + noise
    rep_pos, rep_full = smooth_track(rep, dt, window)
    _, rep_vel = _short_ends(rep, rep_pos, rep_full, window, dt, end_window)
    rep_speed = np.hypot(rep_full[..., 0], rep_full[..., 1])
    rep_s = bridged_turning(rep_vel, rep_speed, floor, dt) * _moves(rep_speed, min_speed)
    low_s, high_s = (float(q) for q in np.percentile(rep_s, [tail, 100.0 - tail]))
    allowance = _end_allowance(vel_s, dt, end_window) * moves
    return min(low_s, theta_s) - allowance, max(high_s, theta_s) + allowance


def _moves(speed: FloatArray, min_speed: float | FloatArray) -> FloatArray:
    """1 where a speed series (..., n) exceeds ``min_speed`` at two consecutive samples, else
    0: a track that never does is still, and turns by nothing in either estimator."""
    fast = speed > np.broadcast_to(min_speed, speed.shape[-1:])
    return np.asarray((fast[..., :-1] & fast[..., 1:]).any(axis=-1), dtype=np.float64)


def _end_rates(velocity_um_s: FloatArray) -> tuple[float, float]:
    """The median turn per frame [rad] of the first and of the last few steps."""
    steps = _turn(velocity_um_s[:-1], velocity_um_s[1:])
    k = min(END_WINDOW - 1, len(steps))
    if k == 0:
        return 0.0, 0.0
    return float(np.median(steps[:k])), float(np.median(steps[-k:]))


def _end_window(velocity_um_s: FloatArray, window: int) -> int:
    """The longest odd window, from :data:`END_WINDOW` up to ``window``, whose end velocities
    err by at most :data:`END_ERROR_DEG` for a uniform turn at the rate measured at the ends."""
    first, last = _end_rates(velocity_um_s)
    best = END_WINDOW
    for w in range(END_WINDOW, window + 1, 2):
        worst = max(end_direction_error(first, False, w), end_direction_error(last, True, w))
        if np.degrees(worst) > END_ERROR_DEG:
            break
        best = w
    return best


def _end_allowance(
    velocity_um_s: FloatArray, frame_interval_s: float, window: int = END_WINDOW
) -> float:
    """θ̄ [deg] that the end velocities' direction errors (smoothed over ``window`` frames)
    give for a uniform turn at the rate of the first and last few steps (their median turn
    per frame)."""
    first, last = _end_rates(velocity_um_s)
    error = end_direction_error(first, False, window) + end_direction_error(last, True, window)
    return float(_per_label_interval(np.degrees(error), len(velocity_um_s), frame_interval_s))
