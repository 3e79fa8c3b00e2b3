"""The onset Π_ω*: the smallest Π_ω at which a roller moves against the field."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reference_model import InputError


@dataclass(frozen=True)
class OnsetThreshold:
    """Π_ω* and how stable it is.

    Attributes
    ----------
    value : float
        The smallest Π_ω of an anomalous roller in the sample it was measured on.
    low, high : float
        Bootstrap percentile interval of that minimum (resampling the anomalous rollers).
    confidence : float
        Coverage of the interval (e.g. 0.95).
    n_boot : int
        Bootstrap replicates.
    n_anomalous : int
        Anomalous rollers it was measured on.
    n_rollers : int
        Non-straight rollers it was measured on.
    n_below : int
        Of those, the rollers below ``value`` (all regular by construction).
    """

    value: float
    low: float
    high: float
    confidence: float
    n_boot: int
    n_anomalous: int
    n_rollers: int
    n_below: int


def onset_threshold(
    pi_omega: NDArray[np.float64],
    anomalous: NDArray[np.bool_],
    rng: np.random.Generator,
    *,
    n_boot: int = 2000,
    confidence: float = 0.95,
) -> OnsetThreshold:
    """Measure Π_ω*, below which no roller of the sample is anomalous.

    Parameters
    ----------
    pi_omega : ndarray of shape (n,)
        Π_ω of non-straight rollers.
    anomalous : ndarray of bool, shape (n,)
    rng : Generator
        Draws the bootstrap resamples.
    n_boot : int
        Bootstrap replicates: each draws the anomalous rollers with replacement (their number
        fixed) and takes the smallest Π_ω.
    confidence : float
        Coverage of the percentile interval.

    Raises
    ------
    InputError
        Without anomalous rollers.
    """
    x = np.sort(np.asarray(pi_omega, float)[np.asarray(anomalous, bool)])
    if x.size == 0:
        raise InputError("no anomalous roller: the onset of anomalous motion is not measurable")
    if not 0.0 < confidence < 1.0 or n_boot < 1:
        raise InputError("confidence must be in (0, 1) and n_boot >= 1")
    k = x.size
    # The minimum of a resample is x[j] for the smallest index drawn; draw it directly: the
    # smallest of k uniform indices, in chunks to bound memory.
    mins = np.empty(n_boot, dtype=np.intp)
    chunk = max(1, 2_000_000 // k)
    for start in range(0, n_boot, chunk):
        stop = min(n_boot, start + chunk)
        mins[start:stop] = rng.integers(0, k, size=(stop - start, k)).min(axis=1)
    boot = x[mins]
    tail = (1.0 - confidence) / 2.0
    return OnsetThreshold(
        value=float(x[0]),
        low=float(np.quantile(boot, tail)),
        high=float(np.quantile(boot, 1.0 - tail)),
        confidence=confidence,
        n_boot=n_boot,
        n_anomalous=k,
        n_rollers=int(np.size(pi_omega)),
        n_below=int(np.sum(np.asarray(pi_omega) < x[0])),
    )


def fraction_below(
    pi_omega: NDArray[np.float64], anomalous: NDArray[np.bool_], threshold: float
) -> tuple[int, int]:
    """(anomalous rollers below ``threshold``, anomalous rollers) of a sample."""
    a = np.asarray(anomalous, bool)
    return int(np.sum(np.asarray(pi_omega)[a] < threshold)), int(a.sum())
