"""The clockwise rotating field B(t) = B0 (cos ωt, −sin ωt, 0) (docs/model.md)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def rotating_field(
    t_s: ArrayLike, frequency_hz: ArrayLike, field_T: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Field and its rate of a clockwise rotating field B(t) = B0 (cos ωt, -sin ωt, 0).

    Parameters
    ----------
    t_s : array_like
        Times [s]; broadcast against the other arguments.
    frequency_hz : array_like
        Frequency f [Hz], ω = 2πf; at t = 0 the field points along +x.
    field_T : array_like
        Magnitude B0 [T].

    Returns
    -------
    B, dB_dt : ndarray, shape (..., 2)
        In-plane field [T] and its time derivative [T/s].
    """
    omega = 2.0 * np.pi * np.asarray(frequency_hz, dtype=np.float64)
    b0 = np.asarray(field_T, dtype=np.float64)
    phase = omega * np.asarray(t_s, dtype=np.float64)
    cos, sin = np.cos(phase), np.sin(phase)
    field = np.stack(np.broadcast_arrays(b0 * cos, -b0 * sin), axis=-1)
    rate = np.stack(np.broadcast_arrays(-b0 * omega * sin, -b0 * omega * cos), axis=-1)
    return field, rate
