"""Velocities from noisy positions: Savitzky–Golay smoothing with its window chosen from the data.

The window is the one of least leave-one-out error of the smoothed positions. A Savitzky–Golay
filter is linear, with weight w_0 on the centre sample, so the leave-one-out residual of an
interior sample is (x - x̂) / (1 - w_0) and needs no refit. The localisation noise follows from
the residuals of a short window: for white noise of standard deviation σ,
E (x - x̂)² = σ² (1 - 2 w_0 + Σ w²) plus the (small) smoothing bias.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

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


def _noise_residuals(
    xy_um: FloatArray, observed: NDArray[np.bool_] | None
) -> tuple[FloatArray, int, int]:
    """Interior residuals (2, m) of the short noise window at frames whose whole window was
    observed, and that window and order."""
    n = xy_um.shape[0]
    window = min(NOISE_WINDOW, n if n % 2 else n - 1)
    order = min(NOISE_POLYORDER, window - 1)
    half = window // 2
    last = np.ascontiguousarray(xy_um.T)
    resid = last - _savgol(last, window, order, 0, 1.0)
    if n <= window:
        return resid, window, order
    keep = np.ones(n, dtype=bool)
    keep[:half] = keep[n - half :] = False
    if observed is not None and not observed.all():
        # a residual is white-noise-like only where every sample of its window was measured
        missing = np.convolve((~observed).astype(np.float64), np.ones(window), mode="same") > 0
        keep &= ~missing
    return resid[:, keep], window, order


def estimate_noise(xy_um: FloatArray, observed: NDArray[np.bool_] | None = None) -> float:
    """Localisation noise σ of positions sampled at constant intervals [µm].

    Parameters
    ----------
    xy_um : ndarray, shape (n, 2)
        Positions [µm], n >= 5 (missing frames filled in).
    observed : ndarray of bool, shape (n,), optional
        Frames that were measured; residuals touching a filled-in frame are left out.
    """
    return noise_estimate(xy_um, observed)[0]


def noise_estimate(
    xy_um: FloatArray, observed: NDArray[np.bool_] | None = None
) -> tuple[float, float]:
    """σ̂ (see :func:`estimate_noise`) and its standard error for white Gaussian noise [µm].

    The interior residual r = x - x̂ is a moving average of the noise with weights a = e_0 - w,
    so E r² = σ² ρ(0) and var(Σ r²) = 2 σ⁴ Σ_ℓ (M - |ℓ|) ρ(ℓ)² with ρ(ℓ) = Σ_j a_j a_(j+ℓ) over
    the M residuals of each coordinate; the delta method gives SE(σ̂) = σ̂ sqrt(var) / (2 E Σ r²).
    """
    resid, window, order = _noise_residuals(xy_um, observed)
    w = savgol_coeffs(window, order)
    a = -w
    a[window // 2] += 1.0
    rho = np.correlate(a, a, mode="full")[window - 1 :]
    m = resid.shape[1]
    if m == 0:
        return math.nan, math.inf
    factor = float(rho[0])
    sigma = float(np.sqrt(np.mean(resid**2) / factor))
    lags = np.arange(len(rho))
    var_sum = 2.0 * float(np.sum(np.maximum(m - lags, 0) * rho**2 * np.where(lags, 2.0, 1.0)))
    # two coordinates, independent
    rel = np.sqrt(2.0 * var_sum) / (2.0 * 2.0 * m * factor)
    return sigma, sigma * float(rel)


def choose_window(
    xy_um: FloatArray, polyorder: int = POLYORDER, observed: NDArray[np.bool_] | None = None
) -> int:
    """Odd Savitzky–Golay window of least leave-one-out error of the smoothed positions.

    Parameters
    ----------
    xy_um : ndarray, shape (n, 2)
        Positions [µm], n > polyorder + 1.
    polyorder : int
        Polynomial order.
    observed : ndarray of bool, shape (n,), optional
        Frames that were measured; only those are scored.
    """
    n = xy_um.shape[0]
    largest = min(MAX_WINDOW, n if n % 2 else n - 1)
    best, best_score = polyorder + 2 if polyorder % 2 else polyorder + 1, np.inf
    half_max = largest // 2
    last = np.ascontiguousarray(xy_um.T)
    score_mask = np.zeros(n, dtype=bool)
    score_mask[half_max : n - half_max] = True
    if observed is not None:
        score_mask &= observed
    if not score_mask.any():
        score_mask[:] = True
    for window in range(best, largest + 1, 2):
        w0, _ = _residual_factor(window, polyorder)
        smooth = _savgol(last, window, polyorder, 0, 1.0)
        # same samples for every window, so the scores compare
        resid = (last - smooth)[:, score_mask] / (1.0 - w0)
        score = float(np.mean(resid**2))
        if score < best_score:
            best, best_score = window, score
    return best


@lru_cache(maxsize=64)
def _edge_weights(window: int, polyorder: int, deriv: int) -> FloatArray:
    """(half, window) weights giving the first ``half`` outputs of scipy's ``mode="interp"``: the
    polynomial fitted to the first window, evaluated (or differentiated) at those samples."""
    t = np.arange(window, dtype=np.float64)
    vander = np.vander(t, polyorder + 1, increasing=True)
    powers = np.arange(polyorder + 1)
    evaluate = np.zeros((window // 2, polyorder + 1))
    for k in range(deriv, polyorder + 1):
        coef = np.prod(np.arange(k - deriv + 1, k + 1)) if deriv else 1.0
        evaluate[:, k] = coef * t[: window // 2] ** (powers[k] - deriv)
    return evaluate @ np.linalg.pinv(vander)


def _savgol(last: FloatArray, window: int, polyorder: int, deriv: int, delta: float) -> FloatArray:
    """Savitzky–Golay along the last axis, ends as scipy's ``mode="interp"`` (but vectorised)."""
    out = savgol_filter(last, window, polyorder, deriv=deriv, delta=delta, mode="nearest")
    half = window // 2
    edge = _edge_weights(window, polyorder, deriv) / delta**deriv
    out[..., :half] = last[..., :window] @ edge.T
    # the far end is the near end of the reversed series; a derivative changes sign
    far = last[..., ::-1][..., :window] @ edge.T * (-1.0) ** deriv
    out[..., last.shape[-1] - half :] = far[..., ::-1]
    return out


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
    last = np.ascontiguousarray(np.swapaxes(xy_um, -1, -2))  # filters run along the last axis
    pos = _savgol(last, window, polyorder, 0, 1.0)
    vel = _savgol(last, window, polyorder, 1, frame_interval_s)
    return np.swapaxes(pos, -1, -2), np.swapaxes(vel, -1, -2)


def smooth(
    xy_um: FloatArray,
    frame_interval_s: float,
    noise_um: float | None = None,
    observed: NDArray[np.bool_] | None = None,
) -> Smoothed:
    """Smooth a track with the window of least leave-one-out error.

    Parameters
    ----------
    xy_um : ndarray, shape (n, 2)
        Positions [µm] at constant intervals, n >= 5 (missing frames filled in).
    frame_interval_s : float
        Time between frames [s].
    noise_um : float, optional
        Known localisation noise [µm]; estimated when not given.
    observed : ndarray of bool, shape (n,), optional
        Frames that were measured (see :func:`choose_window`, :func:`estimate_noise`).
    """
    window = choose_window(xy_um, observed=observed)
    pos, vel = smooth_track(xy_um, frame_interval_s, window)
    noise = estimate_noise(xy_um, observed) if noise_um is None else float(noise_um)
    return Smoothed(pos, vel, window, noise)


def velocity_noise(noise_um: float, window: int, frame_interval_s: float, n: int) -> FloatArray:
    """Standard deviation of one smoothed velocity coordinate at each of ``n`` samples from
    white position noise of ``noise_um`` alone [µm/s]: σ ‖w'‖ / Δt, w' the derivative weights
    of that sample (larger at the ends, where the polynomial is extrapolated)."""
    centre = float(np.linalg.norm(savgol_coeffs(window, POLYORDER, deriv=1, delta=1.0)))
    gain = np.full(n, centre)
    half = min(window // 2, n // 2)
    edge = np.linalg.norm(_edge_weights(window, POLYORDER, 1), axis=1)[:half]
    gain[:half] = edge
    gain[n - half :] = edge[::-1]
    return noise_um * gain / frame_interval_s
