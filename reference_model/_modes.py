"""Trajectory modes (the paper's Figs. 1, 3 and S1–S4) from the shape features that the
kernels stream over the label samples, and the same features from any sampled velocity series.

A mode refines the label (docs/modes.md): regular trajectories are ``circular``, ``helical`` or
``helical-wavy``; anomalous ones ``loop``, ``open-loop`` or ``wavy``; straight ones
``straight``. With P = 1/f the field period and the features of :data:`FEATURE_COLUMNS`:

- **wavy** (``helical-wavy`` when regular, ``wavy`` when anomalous): the curvature changes
  sign (the velocity turning one way, then the other, faster than a wiggle of
  ``WAVE_AMPLITUDE_DEG`` at the field frequency turns) at least ``WAVY_REVERSALS_PER_PERIOD``
  times per field period;
- regular, not wavy: **circular** when the drift over the whole field periods is at most
  ``CIRCULAR_DRIFT`` of the path over them (drift per period under ``CIRCULAR_DRIFT`` × π loop
  diameters for a path of loops), else **helical** (loops that translate);
- anomalous, not wavy: **loop** when the velocity turns through at least one full turn
  (``LOOP_TURN_DEG``) over the trajectory, else **open-loop** (an incomplete loop).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels
from ._errors import InputError
from ._parameters import Label

#: Columns of the streamed shape features (SI; :func:`series_features`).
FEATURE_COLUMNS: tuple[str, ...] = _kernels.FEATURE_COLUMNS

#: Mode names, in the order of their codes: regular, anomalous, straight.
MODE_NAMES: tuple[str, ...] = (
    "circular",
    "helical",
    "helical-wavy",
    "loop",
    "open-loop",
    "wavy",
    "straight",
)
#: The modes each label divides into.
MODES_OF_LABEL: dict[str, tuple[str, ...]] = {
    "regular": ("circular", "helical", "helical-wavy"),
    "anomalous": ("loop", "open-loop", "wavy"),
    "straight": ("straight",),
}

#: Smallest wiggle [deg] that makes a trajectory wavy: the sign of the curvature is decided
#: only when the velocity turns faster than 2π f × this (the turning rate of a wiggle of this
#: amplitude at the field frequency f), one way or the other; a change of that sign is a
#: reversal. Smaller wiggles leave the path a smooth arc to the eye.
WAVE_AMPLITUDE_DEG = 5.0
#: A speed minimum counts when the speed rises again by at least this much [µm/s].
SPEED_AMPLITUDE_UM_S = 10.0
#: A speed minimum below this is a stop [µm/s].
STOP_SPEED_UM_S = 10.0

#: Reversals of the turning direction per field period from which a trajectory is wavy (a
#: full wiggle per period reverses twice).
WAVY_REVERSALS_PER_PERIOD = 1.0
#: Largest drift over the whole field periods, relative to the path over them, of a circular
#: trajectory.
CIRCULAR_DRIFT = 0.05
#: Smallest total turning of an anomalous (closed) loop [deg].
LOOP_TURN_DEG = 360.0


def dead_band(frequency_hz: ArrayLike, interval_s: float) -> NDArray[np.float64]:
    """The curvature's dead band as the kernels use it: |sin| of the turn between samples
    ``interval_s`` apart at the rate 2π f × ``WAVE_AMPLITUDE_DEG``, shape of ``frequency_hz``."""
    rate = (
        2.0 * np.pi * np.asarray(frequency_hz, dtype=np.float64) * math.radians(WAVE_AMPLITUDE_DEG)
    )
    return np.sin(np.minimum(rate * interval_s, 0.5 * np.pi))


def classify_modes(
    features: ArrayLike,
    mean_turning_deg: ArrayLike,
    label: ArrayLike,
    frequency_hz: ArrayLike,
    duration_s: float,
    n_intervals: int,
) -> NDArray[np.int8]:
    """Mode codes (indices into :data:`MODE_NAMES`) from the streamed features.

    Parameters
    ----------
    features : array_like, shape (N, 7)
        :data:`FEATURE_COLUMNS` of each trajectory (SI).
    mean_turning_deg : array_like, shape (N,)
        θ̄ [deg] (the total turning is θ̄ times ``n_intervals``).
    label : array_like, shape (N,)
        :class:`~reference_model.Label` codes.
    frequency_hz : array_like, shape (N,)
        Field frequency f [Hz]; the number of field periods is f × ``duration_s``.
    duration_s : float
        Duration of the sampled trajectory [s].
    n_intervals : int
        Label sample intervals in it.

    Returns
    -------
    ndarray of int8, shape (N,)
    """
    feat = np.atleast_2d(np.asarray(features, dtype=np.float64))
    if feat.shape[-1] != len(FEATURE_COLUMNS):
        raise InputError(f"features must have {len(FEATURE_COLUMNS)} columns, got {feat.shape}")
    periods = np.maximum(np.asarray(frequency_hz, dtype=np.float64) * duration_s, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        drift = np.hypot(feat[:, 0], feat[:, 1]) / feat[:, 2]
    return mode_codes(
        label,
        feat[:, 3] / periods,
        np.where(feat[:, 2] > 0, drift, 0.0),
        np.asarray(mean_turning_deg, dtype=np.float64) * n_intervals,
    )


def mode_codes(
    label: ArrayLike,
    reversals_per_period: ArrayLike,
    drift_fraction: ArrayLike,
    total_turning_deg: ArrayLike,
) -> NDArray[np.int8]:
    """Mode codes from the columns of ``rollers.parquet`` (the rule of the module docstring).

    Parameters
    ----------
    label : array_like, shape (N,)
        :class:`~reference_model.Label` codes.
    reversals_per_period, drift_fraction, total_turning_deg : array_like, shape (N,)
        As in ``EXTRA_ROLLER_COLUMNS`` (drift over path over the whole periods; total turning
        [deg]).

    Returns
    -------
    ndarray of int8, shape (N,)
    """
    label = np.asarray(label)
    wavy = np.asarray(reversals_per_period, dtype=np.float64) >= WAVY_REVERSALS_PER_PERIOD
    circular = ~(np.asarray(drift_fraction, dtype=np.float64) > CIRCULAR_DRIFT)
    loop = np.abs(np.asarray(total_turning_deg, dtype=np.float64)) >= LOOP_TURN_DEG
    code = np.full(label.shape, MODE_NAMES.index("straight"), dtype=np.int8)
    regular = label == Label.REGULAR
    anomalous = label == Label.ANOMALOUS
    code[regular] = np.where(
        wavy,
        MODE_NAMES.index("helical-wavy"),
        np.where(circular, MODE_NAMES.index("circular"), MODE_NAMES.index("helical")),
    )[regular]
    code[anomalous] = np.where(
        wavy,
        MODE_NAMES.index("wavy"),
        np.where(loop, MODE_NAMES.index("loop"), MODE_NAMES.index("open-loop")),
    )[anomalous]
    return code


def mode_names(codes: ArrayLike) -> NDArray[np.object_]:
    """Mode names of mode codes."""
    return np.asarray(MODE_NAMES, dtype=object)[np.asarray(codes, dtype=np.int64)]


def series_features(
    velocity: ArrayLike,
    interval_s: float,
    frequency_hz: float,
    *,
    speed_unit_per_um_s: float = 1e-6,
) -> NDArray[np.float64]:
    """The shape features of one sampled velocity series, with the kernels' arithmetic.

    Parameters
    ----------
    velocity : array_like, shape (S, 2)
        Velocity samples, S >= 2, every ``interval_s``.
    interval_s : float
        Sample interval [s].
    frequency_hz : float
        Field frequency [Hz]: the whole field periods of the drift and path.
    speed_unit_per_um_s : float
        The velocity's unit in µm/s (1e-6 for m/s, as the kernels; 1 for µm/s): the speed
        amplitudes are converted to it, and the drift and path come out in that unit × s.

    Returns
    -------
    ndarray, shape (7,)
        :data:`FEATURE_COLUMNS`.
    """
    v = np.ascontiguousarray(np.asarray(velocity, dtype=np.float64))
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 2:
        raise InputError(f"velocity must have shape (S >= 2, 2), got {v.shape}")
    n = v.shape[0] - 1
    periods = math.floor(frequency_hz * n * interval_s * (1.0 + 1e-12))
    whole = n if periods < 1 else min(n, max(1, round(periods / frequency_hz / interval_s)))
    out = np.empty(len(FEATURE_COLUMNS))
    _kernels.series_features(
        v[:, 0].copy(),
        v[:, 1].copy(),
        whole,
        interval_s,
        float(dead_band(frequency_hz, interval_s)),
        SPEED_AMPLITUDE_UM_S * speed_unit_per_um_s,
        STOP_SPEED_UM_S * speed_unit_per_um_s,
        out,
    )
    return out
