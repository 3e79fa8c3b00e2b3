"""The label rule (docs/model.md, Labels) on velocity series (a NumPy reference for the kernels)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._errors import InputError
from ._parameters import Label


def mean_turning_angle(velocity: ArrayLike) -> NDArray[np.float64]:
    """Mean signed turning angle θ̄ of sampled velocities [deg].

    Parameters
    ----------
    velocity : array_like, shape (..., S, 2)
        Velocity samples (any unit), S >= 2.

    Returns
    -------
    ndarray, shape (...)
        Mean over consecutive pairs of the signed angle from one velocity to the next, each
        wrapped to (-180°, 180°]; positive is counter-clockwise.
    """
    v = np.asarray(velocity, dtype=np.float64)
    if v.ndim < 2 or v.shape[-1] != 2 or v.shape[-2] < 2:
        raise InputError(f"velocity must have shape (..., S >= 2, 2), got {v.shape}")
    a, b = v[..., :-1, :], v[..., 1:, :]
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    return np.degrees(np.arctan2(cross, dot).mean(axis=-1))


def classify(mean_turning_deg: ArrayLike, threshold_deg: float = 0.01) -> NDArray[np.int8]:
    """Label codes from θ̄: anomalous if θ̄ > threshold, regular if θ̄ < -threshold, else straight.

    Parameters
    ----------
    mean_turning_deg : array_like
        Mean turning angles [deg].
    threshold_deg : float
        Straightness threshold [deg] (the paper's Fig. 4(a) uses 0.01°).

    Returns
    -------
    ndarray of int8
        :class:`Label` codes, same shape as the input.
    """
    theta = np.asarray(mean_turning_deg, dtype=np.float64)
    out = np.full(theta.shape, Label.STRAIGHT, dtype=np.int8)
    out[theta > threshold_deg] = Label.ANOMALOUS
    out[theta < -threshold_deg] = Label.REGULAR
    return out
