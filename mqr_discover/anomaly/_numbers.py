"""The numbers of the paper comparison: for each Fig. 4 statement, what a campaign's rollers
show, read two ways, and what the classifier says.

The paper's Fig. 4 draws **counts** of anomalous rollers in bins of each quantity; its words
call them likelihoods. Counts in a bin are rates only where the campaign drew its rollers
uniformly in the plotted quantity (its frequencies, v0, ψ and the azimuth always; ‖m0‖ unless
drawn log-uniformly; the elevation only when the orientation is drawn uniformly in angle). So
each statement is measured both ways: ``counts`` (what the figure shows: anomalous rollers per
bin of equal width in the plotted quantity) and ``rates`` (anomalous over simulated rollers).

Every function is a pure function of a ``rollers.parquet`` table (and the classifier's outputs)
returning JSON-ready numbers; intervals and tests of fractions come from
:mod:`mqr_discover._stats` (Wilson interval, score test, pooled two-sample test, Katz ratio).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.stats import chi2_contingency, chisquare, spearmanr

from reference_model import PAM2_PER_AM2

from .._stats import fraction_interval, ratio_interval, score_z, two_sample_z
from ..features import POSITIVE, STRAIGHT
from ._eval import PartialDependence
from ._paper import PaperReported
from ._settings import CELL_GRIDS, Tolerances

Numbers = dict[str, Any]
BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]


def anomalous_mask(rollers: pd.DataFrame) -> BoolArray:
    """Which rollers are anomalous."""
    return rollers["label"].astype(str).to_numpy() == POSITIVE


def binary_mask(rollers: pd.DataFrame) -> BoolArray:
    """Which rollers are not straight."""
    return rollers["label"].astype(str).to_numpy() != STRAIGHT


def bin_index(x: FloatArray, lo: float, hi: float, n: int) -> NDArray[np.intp]:
    """Bin of each value among ``n`` equal bins of [lo, hi] (the last bin closed)."""
    if not hi > lo:
        return np.zeros(len(x), dtype=np.intp)
    return np.clip(np.floor((x - lo) / (hi - lo) * n).astype(np.intp), 0, n - 1)


def _count(mask: BoolArray, anom: BoolArray) -> tuple[int, int]:
    """(anomalous, all) rollers in ``mask``."""
    return int(anom[mask].sum()), int(mask.sum())


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else float("inf") if a > 0 else float("nan")


def _interval(k: int, n: int, confidence: float) -> list[float]:
    lo, hi = fraction_interval(k, n, confidence)
    return [100 * float(lo), 100 * float(hi)]


def _katz(k1: float, n1: float, k2: float, n2: float, confidence: float) -> list[float]:
    _, lo, hi = ratio_interval(k1, n1, k2, n2, confidence)
    return [float(lo), float(hi)]


# --- overall, per frequency ------------------------------------------------------------------


def overall(r: pd.DataFrame, paper: PaperReported, tol: Tolerances) -> Numbers:
    """The anomalous fraction of all rollers against the paper's."""
    anom = anomalous_mask(r)
    k, n = int(anom.sum()), len(r)
    k0, n0 = paper.n_anomalous, paper.n_simulated
    return {
        "n_anomalous": k,
        "n": n,
        "pct": 100 * k / n,
        "pct_interval": _interval(k, n, tol.confidence),
        "paper_pct": 100 * k0 / n0,
        "z_vs_paper": float(two_sample_z(k, n, k0, n0)),
        "relative_difference": _ratio(k / n, k0 / n0) - 1,
    }


def by_frequency(r: pd.DataFrame, tol: Tolerances) -> list[Numbers]:
    """Anomalous rollers, rollers, percent and its Wilson interval at each frequency."""
    anom = anomalous_mask(r)
    f = r["frequency_hz"].to_numpy()
    rows = []
    for v in np.unique(f):
        k, n = _count(f == v, anom)
        rows.append(
            {
                "frequency_hz": float(v),
                "n_anomalous": k,
                "n": n,
                "pct": 100 * k / n,
                "pct_interval": _interval(k, n, tol.confidence),
            }
        )
    return rows


def peak(r: pd.DataFrame, paper: PaperReported, tol: Tolerances) -> Numbers:
    """The frequency of the most anomalous rollers (counts) and of the highest rate, each with
    its rate against the paper's peak and against the rate at the paper's peak frequency."""
    rows = by_frequency(r, tol)
    k = np.array([row["n_anomalous"] for row in rows], dtype=np.float64)
    n = np.array([row["n"] for row in rows], dtype=np.float64)
    freqs = [row["frequency_hz"] for row in rows]
    at_paper = [i for i, v in enumerate(freqs) if np.isclose(v, paper.peak_frequency_hz)]
    j = at_paper[0] if at_paper else None
    out: Numbers = {
        "paper_peak_hz": paper.peak_frequency_hz,
        "paper_peak_pct": 100 * paper.peak_n_anomalous / paper.peak_n_simulated,
        "pct_at_paper_peak": None if j is None else 100 * k[j] / n[j],
        "equal_rollers_per_frequency": bool(np.all(n == n[0])),
        "by_frequency": rows,
    }
    for reading, i in (("counts", int(np.argmax(k))), ("rates", int(np.argmax(k / n)))):
        out[reading] = {
            "peak_hz": freqs[i],
            "n_anomalous": int(k[i]),
            "n": int(n[i]),
            "pct": 100 * k[i] / n[i],
            "z_vs_paper_peak_hz": None
            if j is None
            else float(two_sample_z(k[i], n[i], k[j], n[j])),
            "z_vs_paper": float(
                two_sample_z(k[i], n[i], paper.peak_n_anomalous, paper.peak_n_simulated)
            ),
            "relative_difference": _ratio(
                k[i] / n[i], paper.peak_n_anomalous / paper.peak_n_simulated
            )
            - 1,
        }
    return out


def all_frequencies(r: pd.DataFrame, paper: PaperReported, tol: Tolerances) -> Numbers:
    """Frequencies without anomalous rollers (with the upper end of the Wilson interval of
    their rate) and whether the campaign spans the paper's frequency range."""
    rows = by_frequency(r, tol)
    freqs = [row["frequency_hz"] for row in rows]
    lo, hi = min(freqs), max(freqs)
    p_lo, p_hi = paper.frequency_range_hz
    fewest = min(rows, key=lambda row: row["pct"])
    return {
        "n_frequencies": len(rows),
        "frequency_range_hz": [lo, hi],
        "paper_frequency_range_hz": [p_lo, p_hi],
        "covers_paper_range": bool(
            (lo <= p_lo or np.isclose(lo, p_lo)) and (hi >= p_hi or np.isclose(hi, p_hi))
        ),
        "without_anomalous": [
            {"frequency_hz": row["frequency_hz"], "n": row["n"], "pct_high": row["pct_interval"][1]}
            for row in rows
            if row["n_anomalous"] == 0
        ],
        "fewest_hz": fewest["frequency_hz"],
        "fewest_n_anomalous": fewest["n_anomalous"],
        "fewest_pct": fewest["pct"],
    }


# --- orientation ---------------------------------------------------------------------------


def _cells(
    az: FloatArray, el: FloatArray, anom: BoolArray, tol: Tolerances, *, reading: str
) -> Numbers:
    """Max/min and p90/p10 between the cells of an orientation map, on the finest grid of
    ``CELL_GRIDS`` whose every cell holds ``min_anomalous_per_cell`` anomalous rollers.

    ``counts``: anomalous rollers in cells equal in azimuth and elevation angle (the map of
    Fig. 4(d)). ``rates``: the anomalous rate in cells equal in azimuth and sin(elevation)
    (equal-area cells: on a campaign uniform on the sphere each holds as many rollers).
    The interval is the Katz interval of the two extreme cells' ratio, at the confidence of
    ``z_noise``, as if those cells had been chosen in advance.
    """
    total = len(az)
    for n_az, n_el in CELL_GRIDS:
        az_e = np.linspace(-180.0, 180.0, n_az + 1)
        if reading == "counts":
            el_e = np.linspace(-90.0, 90.0, n_el + 1)
        else:
            el_e = np.degrees(np.arcsin(np.linspace(-1.0, 1.0, n_el + 1)))
        n, _, _ = np.histogram2d(az, el, bins=(az_e, el_e))
        k, _, _ = np.histogram2d(az[anom], el[anom], bins=(az_e, el_e))
        if k.min() < tol.min_anomalous_per_cell:
            continue
        k_cell, n_cell = k.ravel(), n.ravel()
        value = k_cell if reading == "counts" else k_cell / n_cell
        hi, lo = int(np.argmax(value)), int(np.argmin(value))
        p10, p90 = np.quantile(value, [0.1, 0.9])
        if reading == "counts":
            interval = _katz(k_cell[hi], total, k_cell[lo], total, tol.noise_confidence)
        else:
            interval = _katz(k_cell[hi], n_cell[hi], k_cell[lo], n_cell[lo], tol.noise_confidence)
        return {
            "grid": [n_az, n_el],
            "max_over_min": float(value[hi] / value[lo]),
            "max_over_min_interval": interval,
            "p90_over_p10": float(p90 / p10),
            "fewest_anomalous": int(k_cell.min()),
        }
    return {
        "grid": None,
        "max_over_min": None,
        "max_over_min_interval": [None, None],
        "p90_over_p10": None,
        "fewest_anomalous": None,
    }


def cell_ratios(
    azimuth_deg: FloatArray,
    elevation_deg: FloatArray,
    anomalous: BoolArray,
    tol: Tolerances,
    reading: str = "rates",
) -> Numbers:
    """Ratios between the cells of the orientation map (see :func:`_cells`)."""
    return _cells(azimuth_deg, elevation_deg, anomalous, tol, reading=reading)


def elevation(r: pd.DataFrame, paper: PaperReported, tol: Tolerances) -> Numbers:
    """the absolute elevation above the paper's threshold against below it, in counts per degree and in
    rates; the counts and rates in equal elevation bands; the map's cell ratios."""
    anom = anomalous_mask(r)
    el, az = r["m0_elevation_deg"].to_numpy(), r["m0_azimuth_deg"].to_numpy()
    thr, total = paper.elevation_threshold_deg, len(r)
    high = np.abs(el) > thr
    (k1, n1), (k2, n2) = _count(high, anom), _count(~high, anom)
    k3, n3 = _count(np.abs(el) < tol.in_plane_deg, anom)
    share_high = (90.0 - thr) / 90.0  # of the elevation angles
    bands = tol.elevation_bands
    b = bin_index(el, -90.0, 90.0, bands)
    kb = np.bincount(b, weights=anom, minlength=bands)
    nb = np.bincount(b, minlength=bands).astype(np.float64)
    edges = np.linspace(-90.0, 90.0, bands + 1)
    k_polar, n_polar, k_eq, n_eq = kb[0] + kb[-1], nb[0] + nb[-1], kb[bands // 2], nb[bands // 2]
    return {
        "threshold_deg": thr,
        "n_anomalous_high": k1,
        "n_high": n1,
        "n_anomalous_low": k2,
        "n_low": n2,
        "counts": {
            "ratio": _ratio(k1 / (90.0 - thr), k2 / thr),
            "ratio_interval": _katz(
                k1, total * share_high, k2, total * (1 - share_high), tol.noise_confidence
            ),
            "z": float(score_z(k1, k1 + k2, share_high)),
            "polar_over_equator": _ratio(k_polar / 2, k_eq),
            "polar_over_equator_interval": _katz(k_polar, 2 * total, k_eq, total, tol.confidence),
            "cells": _cells(az, el, anom, tol, reading="counts"),
        },
        "rates": {
            "ratio": _ratio(k1 / max(n1, 1), k2 / max(n2, 1)),
            "ratio_interval": _katz(k1, n1, k2, n2, tol.noise_confidence),
            "z": float(two_sample_z(k1, n1, k2, n2)),
            "polar_over_equator": _ratio(k_polar / max(n_polar, 1), k_eq / max(n_eq, 1)),
            "polar_over_equator_interval": _katz(k_polar, n_polar, k_eq, n_eq, tol.confidence),
            "cells": _cells(az, el, anom, tol, reading="rates"),
        },
        "ratio_vs_in_plane": _ratio(k1 / max(n1, 1), k3 / max(n3, 1)),
        "in_plane_deg": tol.in_plane_deg,
        "bands": [
            {
                "low_deg": float(edges[i]),
                "high_deg": float(edges[i + 1]),
                "n_anomalous": int(kb[i]),
                "n": int(nb[i]),
                "pct": 100 * float(kb[i] / nb[i]) if nb[i] else None,
            }
            for i in range(bands)
        ],
        "paper_fold_range": list(paper.elevation_fold_range),
    }


# --- speed, angles, moment -------------------------------------------------------------------


def speed(r: pd.DataFrame, tol: Tolerances) -> Numbers:
    """The fastest against the slowest ``speed_share`` of the v0 range, in counts (equal widths)
    and in rates; counts and rates in equal v0 bins with their Spearman ρ against the bin."""
    anom = anomalous_mask(r)
    v = r["v0_um_s"].to_numpy()
    lo, hi = float(v.min()), float(v.max())
    width = hi - lo
    (k1, n1) = _count(v >= hi - tol.speed_share * width, anom)
    (k2, n2) = _count(v <= lo + tol.speed_share * width, anom)
    nbins = tol.speed_bins
    b = bin_index(v, lo, hi, nbins)
    kb = np.bincount(b, weights=anom, minlength=nbins)
    nb = np.bincount(b, minlength=nbins).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        rates = kb / nb
    return {
        "range_um_s": [lo, hi],
        "share": tol.speed_share,
        "counts": {
            "ratio": _ratio(k1, k2),
            "z": float(score_z(k1, k1 + k2, 0.5)),
            "spearman_binned": _spearman(kb.astype(np.float64)),
        },
        "rates": {
            "ratio": _ratio(k1 / max(n1, 1), k2 / max(n2, 1)),
            "z": float(two_sample_z(k1, n1, k2, n2)),
            "spearman_binned": _spearman(rates),
        },
        "bins": [{"n_anomalous": int(kb[i]), "n": int(nb[i])} for i in range(nbins)],
    }


def _spearman(values: FloatArray) -> float:
    seen = np.isfinite(values)
    if seen.sum() < 3 or np.nanmax(values) == np.nanmin(values):
        return float("nan")  # no rank correlation is defined
    return float(spearmanr(np.arange(len(values))[seen], values[seen])[0])


def flatness(x: FloatArray, anom: BoolArray, lo: float, hi: float, tol: Tolerances) -> Numbers:
    """Is the anomalous rate (``rates``: χ² test of independence of label and bin) or count
    (``counts``: χ² goodness of fit to equal counts per bin of equal width) flat over an angle?
    As many equal bins as keep ``min_expected_per_bin`` anomalous rollers expected in each."""
    k = int(min(tol.max_angle_bins, anom.sum() // tol.min_expected_per_bin))
    if k < 2:
        empty = {"p_value": float("nan"), "max_over_min": float("nan")}
        return {"n_bins": k, "counts": dict(empty), "rates": dict(empty)}
    b = bin_index(x, lo, hi, k)
    ka = np.bincount(b, weights=anom, minlength=k)
    kn = np.bincount(b, weights=~anom, minlength=k)
    seen = (ka + kn) > 0  # an angle bin without rollers tells nothing
    table = np.array([ka[seen], kn[seen]])
    rates = table[0] / table.sum(axis=0)
    return {
        "n_bins": k,
        "counts": {
            "p_value": float(chisquare(ka).pvalue),
            "max_over_min": _ratio(float(ka.max()), float(ka.min())),
        },
        "rates": {
            "p_value": float(chi2_contingency(table)[1]),
            "max_over_min": _ratio(float(rates.max()), float(rates.min())),
        },
    }


def direction(r: pd.DataFrame, tol: Tolerances) -> Numbers:
    """Flatness in ψ (wrapped to [0°, 360°))."""
    return flatness(np.mod(r["psi_deg"].to_numpy(), 360.0), anomalous_mask(r), 0.0, 360.0, tol)


def azimuth(r: pd.DataFrame, tol: Tolerances) -> Numbers:
    """Flatness in the moment's azimuth."""
    return flatness(r["m0_azimuth_deg"].to_numpy(), anomalous_mask(r), -180.0, 180.0, tol)


def relative_azimuth(r: pd.DataFrame, tol: Tolerances) -> Numbers:
    """A moment within 45° of the velocity axis against one across it (rates)."""
    anom = anomalous_mask(r)
    rel = np.radians(r["m0_azimuth_deg"].to_numpy() - r["psi_deg"].to_numpy())
    along = np.abs(np.cos(rel)) > np.sqrt(0.5)
    (k1, n1), (k2, n2) = _count(along, anom), _count(~along, anom)
    return {
        "ratio_along_vs_across": _ratio(k1 / max(n1, 1), k2 / max(n2, 1)),
        "ratio_interval": _katz(k1, n1, k2, n2, tol.confidence),
        "z": float(two_sample_z(k1, n1, k2, n2)),
    }


def moment(r: pd.DataFrame, paper: PaperReported, tol: Tolerances) -> Numbers:
    """The central ``moment_mass`` of the ‖m0‖ of anomalous rollers (``counts``: their own
    distribution; ``rates``: the anomalous rate as a density over ‖m0‖, i.e. what a campaign
    uniform in ‖m0‖ would count), and the rate in equal ‖m0‖ bins."""
    anom = anomalous_mask(r)
    m = r["m0_norm_Am2"].to_numpy() * PAM2_PER_AM2
    tail = (1.0 - tol.moment_mass) / 2.0
    lo, hi = float(m.min()), float(m.max())
    nbins = tol.moment_bins
    b = bin_index(m, lo, hi, nbins)
    kb = np.bincount(b, weights=anom, minlength=nbins)
    nb = np.bincount(b, minlength=nbins).astype(np.float64)
    edges = np.linspace(lo, hi, nbins + 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rates = np.where(nb > 0, kb / nb, 0.0)
    counts: Numbers = {"low_pAm2": None, "high_pAm2": None}
    by_rate: Numbers = {"low_pAm2": None, "high_pAm2": None}
    if anom.any():
        q = np.quantile(m[anom], [tail, 1.0 - tail])
        counts = {"low_pAm2": float(q[0]), "high_pAm2": float(q[1])}
        cdf = np.concatenate(([0.0], np.cumsum(rates))) / rates.sum()
        by_rate = {
            "low_pAm2": float(np.interp(tail, cdf, edges)),
            "high_pAm2": float(np.interp(1.0 - tail, cdf, edges)),
        }
    top = int(np.argmax(rates))
    return {
        "mass": tol.moment_mass,
        "counts": counts,
        "rates": by_rate,
        "range_pAm2": [lo, hi],
        "peak_bin_pAm2": [float(edges[top]), float(edges[top + 1])],
        "peak_bin_pct": 100 * float(rates[top]),
        "bins": [
            {"low_pAm2": float(edges[i]), "n_anomalous": int(kb[i]), "n": int(nb[i])}
            for i in range(nbins)
        ],
        "paper_range_pAm2": list(paper.moment_range_pAm2),
    }


def simulation_numbers(
    r: pd.DataFrame, paper: PaperReported, tol: Tolerances
) -> dict[str, Numbers]:
    """Every statement's numbers for one campaign (keys of ``STATEMENT_KEYS``)."""
    if len(r) == 0:
        raise ValueError("the comparison needs at least one roller")
    return {
        "overall": overall(r, paper, tol),
        "peak": peak(r, paper, tol),
        "all_frequencies": all_frequencies(r, paper, tol),
        "elevation": elevation(r, paper, tol),
        "speed": speed(r, tol),
        "direction": direction(r, tol),
        "azimuth": azimuth(r, tol),
        "relative_azimuth": relative_azimuth(r, tol),
        "moment": moment(r, paper, tol),
    }


#: The statements, in the order of the report.
STATEMENT_KEYS = (
    "overall",
    "peak",
    "all_frequencies",
    "elevation",
    "speed",
    "direction",
    "azimuth",
    "relative_azimuth",
    "moment",
)


# --- the classifier --------------------------------------------------------------------------


def _pd_range(pd_result: PartialDependence, name: str) -> float:
    p = pd_result.one_d[name][1]
    return float((p.max() - p.min()) / p.mean()) if p.mean() > 0 else float("nan")


def _held_out_fold(held_out: pd.DataFrame, mask: BoolArray) -> float:
    keep, p = binary_mask(held_out), held_out["p_anomalous"].to_numpy()
    return _ratio(float(p[keep & mask].mean()), float(p[keep & ~mask].mean()))


def _first_below(grid: FloatArray, p: FloatArray, share: float) -> float | None:
    """First grid value after the peak where ``p`` falls below ``share`` of its peak."""
    small = np.nonzero(p < share * p.max())[0]
    small = small[small > int(np.argmax(p))]
    return float(grid[small[0]]) if len(small) else None


def classifier_numbers(
    held_out: pd.DataFrame,
    pd_result: PartialDependence,
    metrics: dict[str, Any],
    paper: PaperReported,
    tol: Tolerances,
) -> dict[str, Numbers]:
    """Per statement, what the classifier says (rates among non-straight rollers): its
    partial dependence (PD), its mean prediction on held-out rollers, its importances."""
    one = pd_result.one_d
    grid, p = one["frequency_hz"]
    g_el, p_el = one["m0_elevation_deg"]  # the grid is spaced as the campaign drew elevations
    g_v, p_v = one["v0_um_s"]
    g_m, p_m = one["m0_norm_pAm2"]
    imp = metrics["permutation_importance"]
    thr = paper.elevation_threshold_deg
    ho_el = np.abs(held_out["m0_elevation_deg"].to_numpy())
    rel = np.abs(np.cos(np.radians(held_out["m0_azimuth_deg"] - held_out["psi_deg"]))).to_numpy()
    fast = g_v >= g_v.max() - tol.speed_share * (g_v.max() - g_v.min())
    slow = g_v <= g_v.min() + tol.speed_share * (g_v.max() - g_v.min())
    return {
        "overall": {
            "mean_p_pct_held_out": 100 * metrics["mean_p_anomalous"],
            "pct_held_out_non_straight": 100 * metrics["prevalence"],
            "n_held_out": int(metrics["n_test"]),
        },
        "peak": {
            "pd_peak_hz": float(grid[int(np.argmax(p))]),
            "pd_peak_pct": 100 * float(p.max()),
            "pd_pct_by_frequency": [
                {"frequency_hz": float(g), "pct": 100 * float(v)}
                for g, v in zip(grid, p, strict=True)
            ],
        },
        "all_frequencies": {
            "pd_min_pct": 100 * float(p.min()),
            "pd_min_hz": float(grid[int(np.argmin(p))]),
        },
        "elevation": {
            "pd_ratio": _ratio(p_el[np.abs(g_el) > thr].mean(), p_el[np.abs(g_el) <= thr].mean()),
            "pd_ratio_vs_in_plane": _ratio(
                p_el[np.abs(g_el) > thr].mean(), p_el[np.abs(g_el) < tol.in_plane_deg].mean()
            ),
            "held_out_ratio": _held_out_fold(held_out, ho_el > thr),
        },
        "speed": {
            "pd_ratio": _ratio(p_v[fast].mean(), p_v[slow].mean()),
            "pd_spearman": float(spearmanr(g_v, p_v)[0]),
        },
        "direction": {
            "pd_relative_range": _pd_range(pd_result, "psi_deg"),
            "importance_share": imp["psi_deg"]["relative_to_largest"],
        },
        "azimuth": {
            "pd_relative_range": _pd_range(pd_result, "m0_azimuth_deg"),
            "importance_share": imp["m0_azimuth_deg"]["relative_to_largest"],
        },
        "relative_azimuth": {
            "held_out_ratio_along_vs_across": _held_out_fold(held_out, rel > np.sqrt(0.5)),
        },
        "moment": {
            "pd_peak_pAm2": float(g_m[int(np.argmax(p_m))]),
            "pd_gone_above_pAm2": _first_below(g_m, p_m, tol.pd_share_small),
            "pd_share_small": tol.pd_share_small,
        },
    }
