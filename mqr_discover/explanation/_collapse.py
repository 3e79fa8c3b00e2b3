"""Collapse of the anomalous rate onto one curve of Π_ω: rates per (block, Π_ω bin) with their
Wilson intervals, and the spread between blocks measured against binomial noise."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy import stats

from reference_model import InputError

from .._stats import fraction_interval


@dataclass(frozen=True)
class CollapseCurves:
    """Anomalous rate of each block in each bin of a variable x.

    Attributes
    ----------
    edges : ndarray of shape (n_bins + 1,)
        Bin edges of x (log-spaced).
    blocks : DataFrame
        One row per block (its key columns, in order of ``k`` and ``n`` rows).
    k, n : ndarray of shape (n_blocks, n_bins)
        Anomalous and non-straight rollers of each block in each bin.
    """

    edges: NDArray[np.float64]
    blocks: pd.DataFrame
    k: NDArray[np.int64]
    n: NDArray[np.int64]

    @property
    def rate(self) -> NDArray[np.float64]:
        """k / n (NaN where n = 0), shape (n_blocks, n_bins)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.n > 0, self.k / np.maximum(self.n, 1), np.nan)

    def interval(self, confidence: float = 0.68) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Wilson score interval of each rate (``mqr_discover._stats.fraction_interval``),
        (low, high), each (n_blocks, n_bins); NaN where a block has no rollers in a bin."""
        low, high = fraction_interval(self.k, self.n, confidence)
        return np.where(self.n > 0, low, np.nan), np.where(self.n > 0, high, np.nan)


def log_edges(x: NDArray[np.float64], n_bins: int) -> NDArray[np.float64]:
    """``n_bins`` log-spaced bins over the finite positive range of ``x``."""
    finite = x[np.isfinite(x) & (x > 0)]
    if finite.size == 0:
        raise InputError("no finite positive values to bin")
    lo, hi = float(finite.min()), float(finite.max())
    if hi <= lo:
        hi = lo * (1.0 + 1e-9)
    edges = np.geomspace(lo, hi, n_bins + 1)
    edges[-1] = np.nextafter(hi, np.inf)
    return edges


def collapse_curves(
    x: NDArray[np.float64],
    anomalous: NDArray[np.bool_],
    blocks: pd.DataFrame,
    edges: NDArray[np.float64],
) -> CollapseCurves:
    """Count anomalous rollers per block and bin.

    Parameters
    ----------
    x : ndarray of shape (n,)
        The variable against which rates are plotted (e.g. Π_ω).
    anomalous : ndarray of bool, shape (n,)
        Label of each (non-straight) roller.
    blocks : DataFrame with n rows
        Key columns; rollers with equal keys form a block.
    edges : ndarray
        Bin edges; rollers outside them are not counted.
    """
    keys = blocks.reset_index(drop=True)
    codes, uniques = pd.MultiIndex.from_frame(keys).factorize()
    n_bins = len(edges) - 1
    b = np.searchsorted(edges, x, side="right") - 1
    inside = (b >= 0) & (b < n_bins)
    flat = codes[inside] * n_bins + b[inside]
    size = len(uniques) * n_bins
    n = np.bincount(flat, minlength=size).reshape(len(uniques), n_bins)
    k = np.bincount(flat, weights=anomalous[inside], minlength=size).reshape(n.shape)
    table = pd.DataFrame(list(uniques), columns=list(keys.columns))
    return CollapseCurves(
        edges=np.asarray(edges, float), blocks=table, k=k.astype(np.int64), n=n.astype(np.int64)
    )


@dataclass(frozen=True)
class CollapseSpread:
    """How far the block curves are from one curve, against binomial noise.

    In each bin the blocks with at least ``min_n`` rollers are compared with their pooled rate
    p̄ by Pearson's statistic Σ (k − n p̄)² / (n p̄ (1 − p̄)); summed over bins it has ``dof``
    = Σ (blocks − 1) degrees of freedom when the rate depends on x alone.

    Attributes
    ----------
    dispersion : float
        chi2 / dof: about 1 (within ±sqrt(2 / dof)) for curves that collapse, larger when they
        do not.
    chi2 : float
    dof : int
    p_value : float
        Upper tail of chi2 with ``dof`` degrees of freedom.
    excess_relative_sd : float
        Between-block standard deviation of the rate beyond binomial noise, relative to the
        pooled rate (method of moments per bin, averaged over bins weighted by rollers).
    n_bins_used : int
        Bins with at least two blocks and a pooled rate strictly between 0 and 1.
    """

    dispersion: float
    chi2: float
    dof: int
    p_value: float
    excess_relative_sd: float
    n_bins_used: int

    def consistent(self, z: float) -> bool:
        """Whether the dispersion is within ``z`` standard deviations of collapse."""
        return self.dof > 0 and self.dispersion <= 1.0 + z * np.sqrt(2.0 / self.dof)


def collapse_spread(curves: CollapseCurves, min_n: int = 30) -> CollapseSpread:
    """Measure the spread between the block curves (see :class:`CollapseSpread`)."""
    chi2, dof, used = 0.0, 0, 0
    tau_rel, weights = [], []
    for j in range(curves.n.shape[1]):
        keep = curves.n[:, j] >= min_n
        k, n = curves.k[keep, j].astype(float), curves.n[keep, j].astype(float)
        if len(n) < 2:
            continue
        p = k.sum() / n.sum()
        if not 0.0 < p < 1.0:
            continue
        w = n / (p * (1.0 - p))
        q = float(np.sum(w * (k / n - p) ** 2))
        chi2 += q
        dof += len(n) - 1
        used += 1
        denom = w.sum() - np.sum(w**2) / w.sum()
        tau2 = max(0.0, (q - (len(n) - 1)) / denom)
        tau_rel.append(np.sqrt(tau2) / p)
        weights.append(n.sum())
    if dof == 0:
        return CollapseSpread(np.nan, 0.0, 0, np.nan, np.nan, 0)
    return CollapseSpread(
        dispersion=chi2 / dof,
        chi2=chi2,
        dof=dof,
        p_value=float(stats.chi2.sf(chi2, dof)),
        excess_relative_sd=float(np.average(tau_rel, weights=weights)),
        n_bins_used=used,
    )


def joint_curves(
    columns: list[NDArray[np.float64]],
    log: list[bool],
    n_bins: tuple[int, ...],
    anomalous: NDArray[np.bool_],
    blocks: pd.DataFrame,
) -> CollapseCurves:
    """Rates per block in the cells of a grid over several variables (flattened, so that
    :func:`collapse_spread` compares blocks cell by cell).

    Parameters
    ----------
    columns : list of ndarray of shape (n,)
        The variables (e.g. Π_ω, Π_v, sin² elevation).
    log : list of bool
        Log-spaced (True) or even (False) bins for each variable.
    n_bins : tuple of int
        Bins per variable.
    anomalous, blocks
        As for :func:`collapse_curves`.

    Returns
    -------
    CollapseCurves
        ``edges`` are the cell numbers 0 … prod(n_bins) (no physical axis).
    """
    code = np.zeros(len(anomalous), dtype=np.int64)
    for x, is_log, nb in zip(columns, log, n_bins, strict=True):
        if is_log:
            edges = log_edges(x, nb)
        else:
            edges = np.linspace(np.min(x), np.nextafter(np.max(x), np.inf), nb + 1)
        b = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, nb - 1)
        code = code * nb + b
    cells = int(np.prod(n_bins))
    return collapse_curves(
        (code + 0.5).astype(np.float64), anomalous, blocks, np.arange(cells + 1, dtype=float)
    )


@dataclass(frozen=True)
class Collapse:
    """Rate curves of every (dataset, field, frequency) block.

    Attributes
    ----------
    pi_omega : CollapseCurves
        Against Π_ω.
    moment : CollapseCurves
        Against ‖m0‖ [pA m²] (the same rollers without the group's scaling): the baseline.
    spread, spread_moment : CollapseSpread
        Between-block spread of each.
    spread_fields : CollapseSpread
        Against Π_ω with one curve per (dataset, field), pooling frequencies.
    joint, joint_fields : CollapseSpread
        Blocks (and fields) compared cell by cell of a grid over all three groups.
    """

    pi_omega: CollapseCurves
    moment: CollapseCurves
    spread: CollapseSpread
    spread_moment: CollapseSpread
    spread_fields: CollapseSpread
    joint: CollapseSpread
    joint_fields: CollapseSpread
