"""Intervals and tests for a fraction of rollers: one method, used by every stage.

A label fraction is a binomial proportion k/n. The package uses the **Wilson score** interval
(:func:`fraction_interval`) and its test (:func:`score_z`): the interval is the set of p0 that
the score test does not reject, it never leaves [0, 1], it is not empty at k = 0 or k = n (where
the Wald interval collapses to a point), and its coverage stays near the nominal level for the
small counts of a rare class (3 % of rollers), where Clopper–Pearson is conservative. Two
fractions are compared with the pooled two-sample score test (:func:`two_sample_z`), and a
ratio of fractions (a fold) gets the Katz log interval (:func:`ratio_interval`).
"""

from __future__ import annotations

from statistics import NormalDist

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Coverage of every interval the toolkit reports.
CONFIDENCE = 0.95


def z_value(confidence: float) -> float:
    """Two-sided standard-normal quantile of ``confidence`` (1.96 at 0.95)."""
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    return NormalDist().inv_cdf(0.5 + confidence / 2)


def fraction_interval(
    k: ArrayLike, n: ArrayLike, confidence: float = 0.95
) -> tuple[FloatArray, FloatArray]:
    """Wilson score interval of the fraction k/n.

    Parameters
    ----------
    k, n : array_like of int
        Successes and trials (broadcast); ``n = 0`` gives the interval (0, 1).
    confidence : float
        Two-sided confidence level.

    Returns
    -------
    low, high : ndarray
        Bounds of the interval, as fractions.
    """
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    z = z_value(confidence)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = np.where(n > 0, k / n, 0.5)
        denom = 1 + z**2 / n
        centre = (p + z**2 / (2 * n)) / denom
        half = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / denom
    low = np.where(n > 0, np.clip(centre - half, 0.0, 1.0), 0.0)
    high = np.where(n > 0, np.clip(centre + half, 0.0, 1.0), 1.0)
    return low, high


def score_z(k: ArrayLike, n: ArrayLike, p0: ArrayLike) -> FloatArray:
    """Score-test z of the fraction k/n against the reference fraction ``p0``:
    (k/n − p0) / √(p0 (1 − p0) / n); the test whose inversion is :func:`fraction_interval`."""
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    p0 = np.asarray(p0, dtype=np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return (k / n - p0) / np.sqrt(p0 * (1 - p0) / n)


def two_sample_z(k1: ArrayLike, n1: ArrayLike, k2: ArrayLike, n2: ArrayLike) -> FloatArray:
    """Pooled two-sample score z of k1/n1 − k2/n2 (0 where both fractions are 0 or 1)."""
    k1, n1, k2, n2 = (np.asarray(a, dtype=np.float64) for a in (k1, n1, k2, n2))
    pooled = (k1 + k2) / (n1 + n2)
    se = np.sqrt(pooled * (1 - pooled) * (1 / n1 + 1 / n2))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(se > 0, (k1 / n1 - k2 / n2) / se, 0.0)


def ratio_interval(
    k1: ArrayLike, n1: ArrayLike, k2: ArrayLike, n2: ArrayLike, confidence: float = 0.95
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The ratio (k1/n1) / (k2/n2) of two fractions with its Katz log interval.

    Returns
    -------
    ratio, low, high : ndarray
        ``inf`` / ``nan`` where a count is zero (no finite interval exists there).
    """
    k1, n1, k2, n2 = (np.asarray(a, dtype=np.float64) for a in (k1, n1, k2, n2))
    z = z_value(confidence)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = (k1 / n1) / (k2 / n2)
        se = np.sqrt(1 / k1 - 1 / n1 + 1 / k2 - 1 / n2)
        low, high = ratio * np.exp(-z * se), ratio * np.exp(z * se)
    bad = (k1 == 0) | (k2 == 0)
    return ratio, np.where(bad, np.nan, low), np.where(bad, np.nan, high)
