"""Velocities from noisy positions: Savitzky–Golay smoothing with its window chosen from the data.

The window is the one of least leave-one-out error of the smoothed positions. A Savitzky–Golay
filter is linear, with weight w_0 on the centre sample, so the leave-one-out residual of an
interior sample is (x - x̂) / (1 - w_0) and needs no refit. The localisation noise follows from
the residuals of a short window: for white noise of standard deviation σ,
E (x - x̂)² = σ² (1 - 2 w_0 + Σ w²) plus the (small) smoothing bias.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.signal import savgol_coeffs, savgol_filter

FloatArray = NDArray[np.float64]

#: Polynomial order of the smoothing.
POLYORDER = 3
#: Longest window tried [frames].
MAX_WINDOW = 31
#: Window [frames] and polynomial order of the noise estimate: short, so its bias stays small.
NOISE_WINDOW, NOISE_POLYORDER = 7, 4


@dataclass(frozen=True, eq=False)
class Smoothed:
    """A smoothed track.

    Attributes
    ----------
    position_um : ndarray, shape (n, 2)
        Smoothed positions [µm].
    velocity_um_s : ndarray, shape (n, 2)
        Their time derivative [µm/s].
    window : int
        Savitzky–Golay window [frames] (odd).
    noise_um : float
        Localisation noise estimated from the positions [µm], per coordinate.
    """

    position_um: FloatArray
    velocity_um_s: FloatArray
    window: int
    noise_um: float


def _residual_factor(window: int, polyorder: int) -> tuple[float, float]:
    """Centre weight w_0 and 1 - 2 w_0 + Σ w² of a smoothing window."""
    w = savgol_coeffs(window, polyorder)
    w0 = float(w[window // 2])
    return w0, 1.0 - 2.0 * w0 + float(np.sum(w * w))


def estimate_noise(xy_um: FloatArray) -> float:
    """Localisation noise σ of positions sampled at constant intervals [µm].

    Parameters
    ----------
    xy_um : ndarray, shape (n, 2)
        Positions [µm], n >= 5.
    """
    n = xy_um.shape[0]
    window = min(NOISE_WINDOW, n if n % 2 else n - 1)
    order = min(NOISE_POLYORDER, window - 1)
    half = window // 2
    resid = xy_um - savgol_filter(xy_um, window, order, axis=0, mode="interp")
    inner = resid[half : n - half] if n > window else resid
    _, factor = _residual_factor(window, order)
    return float(np.sqrt(np.mean(inner**2) / factor))


def choose_window(xy_um: FloatArray, polyorder: int = POLYORDER) -> int:
    """Odd Savitzky–Golay window of least leave-one-out error of the smoothed positions.

    Parameters
    ----------
    xy_um : ndarray, shape (n, 2)
        Positions [µm], n > polyorder + 1.
    polyorder : int
        Polynomial order.
    """
    n = xy_um.shape[0]
    largest = min(MAX_WINDOW, n if n % 2 else n - 1)
    best, best_score = polyorder + 2 if polyorder % 2 else polyorder + 1, np.inf
    half_max = largest // 2
    for window in range(best, largest + 1, 2):
        w0, _ = _residual_factor(window, polyorder)
        smooth = savgol_filter(xy_um, window, polyorder, axis=0, mode="interp")
        # same interior samples for every window, so the scores compare
        resid = (xy_um - smooth)[half_max : n - half_max] / (1.0 - w0)
        score = float(np.mean(resid**2))
        if score < best_score:
            best, best_score = window, score
    return best


def smooth_track(
    xy_um: FloatArray, frame_interval_s: float, window: int, polyorder: int = POLYORDER
) -> tuple[FloatArray, FloatArray]:
    """Savitzky–Golay positions and velocities, of one track (n, 2) or a batch (..., n, 2).

    Returns
    -------
    position_um, velocity_um_s : ndarray
        Same shape as ``xy_um`` [µm] and [µm/s]; the ends use the polynomial fitted to the first
        and last window.
    """
    kw = {"axis": -2, "mode": "interp"}
    pos = savgol_filter(xy_um, window, polyorder, **kw)
    vel = savgol_filter(xy_um, window, polyorder, deriv=1, delta=frame_interval_s, **kw)
    return pos, vel


def smooth(xy_um: FloatArray, frame_interval_s: float, noise_um: float | None = None) -> Smoothed:
    """Smooth a track with the window of least leave-one-out error.

    Parameters
    ----------
    xy_um : ndarray, shape (n, 2)
        Positions [µm] at constant intervals, n >= 5.
    frame_interval_s : float
        Time between frames [s].
    noise_um : float, optional
        Known localisation noise [µm] (e.g. trackpy's ``ep``); estimated when not given.
    """
    window = choose_window(xy_um)
    pos, vel = smooth_track(xy_um, frame_interval_s, window)
    noise = estimate_noise(xy_um) if noise_um is None else float(noise_um)
    return Smoothed(pos, vel, window, noise)
