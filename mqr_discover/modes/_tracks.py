"""The mode of a tracked particle, from its smoothed velocity (the ``tracks`` table's columns)."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from reference_model import (
    LABEL_NAMES,
    MODE_NAMES,
    classify_modes,
    mean_turning_angle,
    series_features,
)


def track_mode_columns(
    velocity_um_s: ArrayLike, frame_interval_s: float, frequency_hz: float, label: str
) -> dict[str, Any]:
    """The mode and shape columns of one tracked particle.

    The features of the simulated rollers (:func:`reference_model.series_features`, the
    kernels' arithmetic) on the particle's velocity, every frame; the mode refines its label
    as for a simulated roller (docs/modes.md).

    Parameters
    ----------
    velocity_um_s : array_like, shape (S, 2)
        Smoothed velocity, one row per frame [µm/s].
    frame_interval_s : float
        Time between frames [s].
    frequency_hz : float
        Field frequency [Hz].
    label : str
        The particle's label (``regular`` | ``anomalous`` | ``straight``).

    Returns
    -------
    dict
        ``mode``, ``total_turning_deg``, ``drift_fraction``, ``reversals_per_period``,
        ``speed_minima``, ``stops``.
    """
    v = np.asarray(velocity_um_s, dtype=np.float64)
    n = len(v) - 1
    feat = series_features(v, frame_interval_s, frequency_hz, speed_unit_per_um_s=1.0)
    theta = float(mean_turning_angle(v))
    code = classify_modes(
        feat[None, :],
        [theta],
        [LABEL_NAMES.index(label)],
        [frequency_hz],
        n * frame_interval_s,
        n,
    )
    periods = max(frequency_hz * n * frame_interval_s, 1.0)
    return {
        "mode": MODE_NAMES[int(code[0])],
        "total_turning_deg": theta * n,
        "drift_fraction": float(np.hypot(feat[0], feat[1]) / feat[2]) if feat[2] > 0 else 0.0,
        "reversals_per_period": float(feat[3] / periods),
        "speed_minima": int(feat[4]),
        "stops": int(feat[5]),
    }
