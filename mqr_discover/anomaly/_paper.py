"""``paper_comparison.md``: the paper's Fig. 4 statements against the simulation and the classifier.

The paper's reported figures are data (``mqr_discover/data/paper_reported.json``, each with its
source in the paper), and every verdict follows from the numbers through the named tolerances of
:class:`Tolerances`. Rates "of all" follow the paper (anomalous count over every simulated
roller); the classifier predicts the rate among non-straight rollers, so its columns use that
denominator.

:func:`compare` needs only a rollers table; the classifier's columns are added when its held-out
predictions, partial dependence and metrics are given.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray
from scipy.stats import chi2_contingency, spearmanr

from ._eval import PartialDependence
from ._features import PAM2_PER_AM2, POSITIVE, STRAIGHT

#: The paper's reported figures, shipped inside the package.
PAPER_FILE = "paper_reported.json"

Numbers = dict[str, Any]


@dataclass(frozen=True)
class Tolerances:
    """The rules that turn the numbers of ``paper_comparison.md`` into verdicts (one table).

    Attributes
    ----------
    z_noise : float
        |z| of a two-proportion binomial comparison up to which a difference of rates is within
        sampling noise.
    relative_close : float
        Relative difference up to which a rate beyond sampling noise is still called close (the
        model's mobilities are calibrated, not known).
    alpha_flat : float
        χ² p-value below which the anomalous rate depends on an angle.
    min_expected_per_bin : float
        Fewest expected anomalous rollers per angle bin of that χ² test (fewer bins otherwise).
    max_angle_bins : int
        Most angle bins of the χ² test.
    importance_flat : float
        Permutation-importance share (of the largest) up to which the classifier ignores a
        feature.
    pd_fold_rising : float
        Ratio of the classifier's partial dependence over the fastest and the slowest fifth of
        the speeds from which it rises with the speed.
    moment_factor : float
        Factor within which the ends of the central 90 % of anomalous |m0| match the ends of the
        paper's range (read off a histogram).
    min_anomalous_per_cell : int
        Fewest anomalous rollers every colour-map cell must hold; the finest grid of
        :data:`CELL_GRIDS` that has them is used (no empty cells, no infinite ratios).
    """

    z_noise: float = field(default=3.0, metadata={"doc": "|z| within sampling noise"})
    relative_close: float = field(default=0.25, metadata={"doc": "relative difference 'close'"})
    alpha_flat: float = field(default=0.01, metadata={"doc": "χ² p below which 'depends'"})
    min_expected_per_bin: float = field(
        default=5.0, metadata={"doc": "expected anomalous per angle bin"}
    )
    max_angle_bins: int = field(default=12, metadata={"doc": "angle bins at most"})
    importance_flat: float = field(
        default=0.10, metadata={"doc": "importance share the classifier 'ignores'"}
    )
    pd_fold_rising: float = field(default=1.5, metadata={"doc": "PD fold that 'rises'"})
    moment_factor: float = field(default=2.0, metadata={"doc": "factor on the |m0| range ends"})
    min_anomalous_per_cell: int = field(
        default=5, metadata={"doc": "anomalous rollers per colour-map cell"}
    )

    def describe(self) -> str:
        """One line listing every tolerance, for the report."""
        return "; ".join(f"{f.metadata['doc']}: {getattr(self, f.name):g}" for f in fields(self))


TOLERANCES = Tolerances()

#: (azimuth, elevation) cells of the equal-area colour map, finest first; the first is the grid of
#: the simulated panel of ``fig4d.png``.
CELL_GRIDS: tuple[tuple[int, int], ...] = ((12, 9), (6, 9), (6, 6), (4, 4), (3, 3), (2, 2))


@dataclass(frozen=True)
class PaperReported:
    """What the paper reports of its simulation campaign (:data:`PAPER_FILE`).

    Attributes
    ----------
    n_anomalous, n_simulated : int
        Anomalous rollers and rollers simulated in the whole campaign.
    peak_frequency_hz : float
        Frequency of the highest anomalous rate [Hz].
    peak_n_anomalous, peak_n_simulated : int
        Anomalous rollers at the peak (approximate in the paper) and rollers per frequency.
    frequency_range_hz : tuple of float
        Frequencies over which anomalies are reported [Hz].
    elevation_threshold_deg : float
        |elevation| above which anomalies are likelier [deg].
    elevation_fold_range : tuple of float
        How many times likelier (read off the Fig. 4(d) colour map).
    speed_trend, direction_trend : str
        ``rises`` / ``flat``: the anomalous rate against v0 and against ψ.
    moment_range_pAm2 : tuple of float
        |m0| range where anomalies are most likely [pA m²].
    sources : dict
        Statement -> where the paper says it.
    """

    n_anomalous: int
    n_simulated: int
    peak_frequency_hz: float
    peak_n_anomalous: int
    peak_n_simulated: int
    frequency_range_hz: tuple[float, float]
    elevation_threshold_deg: float
    elevation_fold_range: tuple[float, float]
    speed_trend: str
    direction_trend: str
    moment_range_pAm2: tuple[float, float]
    sources: dict[str, str]


def load_paper_reported(path: str | os.PathLike[str] | None = None) -> PaperReported:
    """Read the paper's figures (default: the copy inside the package).

    Raises
    ------
    ValueError
        If the file lacks a figure.
    """
    if path is None:
        text = (resources.files("mqr_discover") / "data" / PAPER_FILE).read_text("utf-8")
    else:
        text = Path(path).read_text("utf-8")
    d = json.loads(text)
    try:
        return PaperReported(
            n_anomalous=int(d["overall"]["n_anomalous"]),
            n_simulated=int(d["overall"]["n_simulated"]),
            peak_frequency_hz=float(d["peak"]["frequency_hz"]),
            peak_n_anomalous=int(d["peak"]["n_anomalous"]),
            peak_n_simulated=int(d["peak"]["n_simulated"]),
            frequency_range_hz=_pair(d["all_frequencies"]["frequency_range_hz"]),
            elevation_threshold_deg=float(d["elevation"]["threshold_deg"]),
            elevation_fold_range=_pair(d["elevation"]["fold_range"]),
            speed_trend=str(d["speed"]["trend"]),
            direction_trend=str(d["direction"]["trend"]),
            moment_range_pAm2=_pair(np.asarray(d["moment"]["range_Am2"]) * PAM2_PER_AM2),
            sources={k: str(v["source"]) for k, v in d.items() if isinstance(v, dict)},
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path or PAPER_FILE}: malformed paper figures ({exc!r})") from exc


def _pair(v: Any) -> tuple[float, float]:
    a, b = (float(x) for x in v)
    return a, b


# --- statistics -------------------------------------------------------------------------------


def _z(k1: float, n1: float, k2: float, n2: float) -> float:
    """Two-proportion z (pooled variance) of k1/n1 against k2/n2."""
    if n1 <= 0 or n2 <= 0:
        return float("nan")
    p = (k1 + k2) / (n1 + n2)
    se = np.sqrt(p * (1 - p) * (1 / n1 + 1 / n2))
    return float((k1 / n1 - k2 / n2) / se) if se > 0 else 0.0


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else float("inf")


def _anomalous(rollers: pd.DataFrame) -> NDArray[np.bool_]:
    return rollers["label"].astype(str).to_numpy() == POSITIVE


def _binary(rollers: pd.DataFrame) -> NDArray[np.bool_]:
    return rollers["label"].astype(str).to_numpy() != STRAIGHT


def _count(mask: NDArray[np.bool_], anom: NDArray[np.bool_]) -> tuple[int, int]:
    """(anomalous, all) rollers in ``mask``."""
    return int(anom[mask].sum()), int(mask.sum())


def _rate_words(k: int, n: int, k0: float, n0: float, tol: Tolerances) -> tuple[str, str]:
    """``agrees`` / ``close`` / ``far`` for the rate k/n against k0/n0, and why."""
    z = _z(k, n, k0, n0)
    rel = _ratio(k / n, k0 / n0) - 1 if n else float("nan")
    if abs(z) <= tol.z_noise:
        return "agrees", f"within sampling noise, z = {z:+.1f}"
    side = "lower" if rel < 0 else "higher"
    if abs(rel) <= tol.relative_close:
        within = f"within {100 * tol.relative_close:g} %"
        return "close", f"{100 * abs(rel):.0f} % {side}, {within}; z = {z:+.1f}"
    return "far", f"{rel + 1:.2f}× the paper's, beyond {100 * tol.relative_close:g} %; z = {z:+.1f}"


def _flatness(x: NDArray[np.float64], anom: NDArray[np.bool_], lo: float, hi: float,
              tol: Tolerances) -> Numbers:  # fmt: skip
    """χ² test of independence of anomalous/not and angle bin, with as many equal bins as keep
    ``min_expected_per_bin`` anomalous rollers expected in each; and the max/min bin rate."""
    k = int(min(tol.max_angle_bins, anom.sum() // tol.min_expected_per_bin))
    if k < 2:
        return {"p_value": float("nan"), "max_over_min": float("nan"), "n_bins": k}
    bins = np.clip(((x - lo) / (hi - lo) * k).astype(int), 0, k - 1)
    table = np.array([np.bincount(bins, weights=anom, minlength=k),
                      np.bincount(bins, weights=~anom, minlength=k)])  # fmt: skip
    table = table[:, table.sum(axis=0) > 0]  # an angle bin without rollers tells nothing
    rates = table[0] / table.sum(axis=0)
    return {
        "p_value": float(chi2_contingency(table)[1]),
        "max_over_min": _ratio(float(rates.max()), float(rates.min())),
        "n_bins": k,
    }


def cell_ratios(
    azimuth_deg: NDArray[np.float64],
    elevation_deg: NDArray[np.float64],
    anomalous: NDArray[np.bool_],
    tol: Tolerances = TOLERANCES,
) -> Numbers:
    """Ratios between the anomalous rates of the equal-area cells of the orientation map.

    Cells are equal in azimuth and in sin(elevation), so on the sphere each holds the same share
    of rollers and a ratio of rates is the ratio of counts a colour map of counts shows. The
    finest grid of :data:`CELL_GRIDS` in which every cell holds ``min_anomalous_per_cell``
    anomalous rollers is used.

    Returns
    -------
    dict
        ``grid`` [n_azimuth, n_elevation] (None if no grid qualifies), ``max_over_min``,
        ``p90_over_p10``, ``fewest_anomalous`` (in a cell).
    """
    for n_az, n_el in CELL_GRIDS:
        az_e = np.linspace(-180.0, 180.0, n_az + 1)
        el_e = np.degrees(np.arcsin(np.linspace(-1.0, 1.0, n_el + 1)))
        n, _, _ = np.histogram2d(azimuth_deg, elevation_deg, bins=(az_e, el_e))
        k, _, _ = np.histogram2d(
            azimuth_deg[anomalous], elevation_deg[anomalous], bins=(az_e, el_e)
        )
        if k.min() >= tol.min_anomalous_per_cell:
            rate = (k / n).ravel()
            p10, p90 = np.quantile(rate, [0.1, 0.9])
            return {
                "grid": [n_az, n_el],
                "max_over_min": float(rate.max() / rate.min()),
                "p90_over_p10": float(p90 / p10),
                "fewest_anomalous": int(k.min()),
            }
    return {"grid": None, "max_over_min": None, "p90_over_p10": None, "fewest_anomalous": None}


# --- the simulation's numbers -----------------------------------------------------------------


def _sim_overall(r: pd.DataFrame, paper: PaperReported) -> Numbers:
    anom = _anomalous(r)
    k, n = int(anom.sum()), len(r)
    return {
        "sim_n_anomalous": k,
        "sim_n": n,
        "sim_pct_of_all": 100 * k / n,
        "paper_pct": 100 * paper.n_anomalous / paper.n_simulated,
        "z_vs_paper": _z(k, n, paper.n_anomalous, paper.n_simulated),
    }


def _per_frequency(r: pd.DataFrame) -> dict[float, tuple[int, int]]:
    anom = _anomalous(r)
    f = r["frequency_hz"].to_numpy()
    return {float(v): _count(f == v, anom) for v in np.unique(f)}


def _sim_peak(r: pd.DataFrame, paper: PaperReported) -> Numbers:
    per_f = _per_frequency(r)
    f_peak = max(per_f, key=lambda v: per_f[v][0] / per_f[v][1])
    at_paper = [v for v in per_f if np.isclose(v, paper.peak_frequency_hz)]
    k, n = per_f[f_peak]
    out: Numbers = {
        "sim_peak_hz": f_peak,
        "sim_peak_count": k,
        "sim_peak_n": n,
        "sim_peak_pct_of_all": 100 * k / n,
        "sim_pct_of_all_by_frequency": {f"{v:g}": 100 * a / m for v, (a, m) in per_f.items()},
        "sim_se_pct_by_frequency": {
            f"{v:g}": 100 * np.sqrt(a / m * (1 - a / m) / m) for v, (a, m) in per_f.items()
        },
        "paper_peak_hz": paper.peak_frequency_hz,
        "paper_peak_pct": 100 * paper.peak_n_anomalous / paper.peak_n_simulated,
        "sim_pct_at_paper_peak": None,
        "z_peak_over_paper_peak_hz": None,
    }
    if at_paper:
        k0, n0 = per_f[at_paper[0]]
        out["sim_pct_at_paper_peak"] = 100 * k0 / n0
        out["z_peak_over_paper_peak_hz"] = _z(k, n, k0, n0)
    return out


def _sim_all_frequencies(r: pd.DataFrame, paper: PaperReported) -> Numbers:
    per_f = _per_frequency(r)
    f_min = min(per_f, key=lambda v: per_f[v][0] / per_f[v][1])
    return {
        "sim_n_frequencies": len(per_f),
        "sim_frequency_range_hz": [min(per_f), max(per_f)],
        "sim_zero_hz": [v for v, (a, _) in per_f.items() if a == 0],
        "sim_zero_n": [m for a, m in per_f.values() if a == 0],
        "sim_min_hz": f_min,
        "sim_min_count": per_f[f_min][0],
        "sim_min_pct_of_all": 100 * per_f[f_min][0] / per_f[f_min][1],
        "paper_frequency_range_hz": list(paper.frequency_range_hz),
    }


def _sim_elevation(r: pd.DataFrame, paper: PaperReported, tol: Tolerances) -> Numbers:
    anom = _anomalous(r)
    el = r["m0_elevation_deg"].to_numpy()
    high = np.abs(el) > paper.elevation_threshold_deg
    (k1, n1), (k2, n2) = _count(high, anom), _count(~high, anom)
    k3, n3 = _count(np.abs(el) < 15, anom)
    fold = _ratio(k1 / max(n1, 1), k2 / max(n2, 1))
    ci = [float("nan"), float("nan")]
    if k1 > 0 and k2 > 0:  # delta method on the log of the ratio of two binomial rates
        se = np.sqrt(1 / k1 - 1 / n1 + 1 / k2 - 1 / n2)
        ci = [float(fold * np.exp(-tol.z_noise * se)), float(fold * np.exp(tol.z_noise * se))]
    cells = cell_ratios(r["m0_azimuth_deg"].to_numpy(), el, anom, tol)
    return {
        "sim_fold_vs_le45": fold,
        "sim_fold_interval": ci,
        "sim_fold_vs_lt15": _ratio(k1 / max(n1, 1), k3 / max(n3, 1)),
        "sim_pct_gt45": 100 * k1 / max(n1, 1),
        "sim_pct_le45": 100 * k2 / max(n2, 1),
        **{f"sim_cells_{k}": v for k, v in cells.items()},
        "paper_fold_range": list(paper.elevation_fold_range),
        "paper_threshold_deg": paper.elevation_threshold_deg,
    }


def _sim_speed(r: pd.DataFrame) -> Numbers:
    anom = _anomalous(r)
    v = r["v0_um_s"].to_numpy()
    v_lo, v_hi = np.quantile(v, [0.2, 0.8])
    (k1, n1), (k2, n2) = _count(v >= v_hi, anom), _count(v <= v_lo, anom)
    edges = np.linspace(v.min(), v.max() + 1e-9, 10)
    vb = np.clip(np.digitize(v, edges) - 1, 0, 8)
    rates = np.array([anom[vb == b].mean() if (vb == b).any() else np.nan for b in range(9)])
    seen = np.isfinite(rates)
    constant = np.nanmax(rates) == np.nanmin(rates)  # no rank correlation is defined
    rho = float("nan") if constant else spearmanr(np.arange(9)[seen], rates[seen])[0]
    return {
        "sim_fold_top_vs_bottom_fifth": _ratio(k1 / n1, k2 / n2),
        "z_top_vs_bottom_fifth": _z(k1, n1, k2, n2),
        "sim_spearman_binned": float(rho),
    }


def _sim_angles(r: pd.DataFrame, tol: Tolerances) -> tuple[Numbers, Numbers, Numbers]:
    """Flatness in ψ and in the moment's azimuth; the azimuth relative to ψ."""
    anom = _anomalous(r)
    psi, az = r["psi_deg"].to_numpy(), r["m0_azimuth_deg"].to_numpy()
    direction = {f"sim_{k}": v for k, v in _flatness(np.mod(psi, 360.0), anom, 0, 360, tol).items()}
    azimuth = {f"sim_azimuth_{k}": v for k, v in _flatness(az, anom, -180, 180, tol).items()}
    along = np.abs(np.cos(np.radians(az - psi))) > np.sqrt(0.5)
    (k1, n1), (k2, n2) = _count(along, anom), _count(~along, anom)
    relative = {
        "sim_fold_along_vs_across": _ratio(k1 / max(n1, 1), k2 / max(n2, 1)),
        "z_along_vs_across": _z(k1, n1, k2, n2),
    }
    return direction, azimuth, relative


def _sim_moment(r: pd.DataFrame, paper: PaperReported) -> Numbers:
    anom = _anomalous(r)
    m = r["m0_norm_Am2"].to_numpy() * PAM2_PER_AM2
    m_edges = np.linspace(m.min(), m.max() + 1e-9, 16)
    mb = np.clip(np.digitize(m, m_edges) - 1, 0, 14)
    rates = np.array([anom[mb == b].mean() if (mb == b).any() else np.nan for b in range(15)])
    k_peak = int(np.nanargmax(rates))
    return {
        "sim_p05_pAm2": float(np.quantile(m[anom], 0.05)) if anom.any() else None,
        "sim_p95_pAm2": float(np.quantile(m[anom], 0.95)) if anom.any() else None,
        "sim_range_pAm2": [float(m.min()), float(m.max())],
        "sim_peak_bin_pAm2": [float(m_edges[k_peak]), float(m_edges[k_peak + 1])],
        "sim_peak_bin_pct": 100 * float(rates[k_peak]),
        "paper_range_pAm2": list(paper.moment_range_pAm2),
    }


# --- the classifier's numbers -----------------------------------------------------------------


def _pd_range(pd_result: PartialDependence, name: str) -> float:
    p = pd_result.one_d[name][1]
    return float((p.max() - p.min()) / p.mean()) if p.mean() > 0 else float("nan")


def _held_out_fold(held_out: pd.DataFrame, mask: NDArray[np.bool_]) -> float:
    keep, p = _binary(held_out), held_out["p_anomalous"].to_numpy()
    return _ratio(float(p[keep & mask].mean()), float(p[keep & ~mask].mean()))


def _classifier_numbers(
    held_out: pd.DataFrame, pd_result: PartialDependence, metrics: dict[str, Any]
) -> dict[str, Numbers]:
    """Per statement, what the classifier says (rates among non-straight rollers)."""
    one = pd_result.one_d
    grid, p = one["frequency_hz"]
    g_el, p_el = one["m0_elevation_deg"]  # grid uniform in sin(el): sphere mean
    g_v, p_v = one["v0_um_s"]
    g_m, p_m = one["m0_norm_pAm2"]
    imp = metrics["permutation_importance"]
    ho_el = np.abs(held_out["m0_elevation_deg"].to_numpy())
    rel = np.abs(np.cos(np.radians(held_out["m0_azimuth_deg"] - held_out["psi_deg"]))).to_numpy()
    return {
        "overall": {
            "clf_mean_p_pct_held_out": 100 * metrics["mean_p_anomalous"],
            "sim_pct_held_out_non_straight": 100 * metrics["prevalence"],
            "clf_n_held_out": int(metrics["n_test"]),
        },
        "peak": {
            "clf_pd_peak_hz": float(grid[int(np.argmax(p))]),
            "clf_pd_peak_pct": 100 * float(p.max()),
            "clf_pd_pct_by_frequency": {f"{g:g}": 100 * float(v) for g, v in zip(grid, p, strict=True)},
        },
        "all_frequencies": {
            "clf_pd_min_pct": 100 * float(p.min()),
            "clf_pd_min_hz": float(grid[int(np.argmin(p))]),
        },
        "elevation": {
            "clf_pd_fold_vs_le45": _ratio(p_el[np.abs(g_el) > 45].mean(), p_el[np.abs(g_el) <= 45].mean()),
            "clf_pd_fold_vs_lt15": _ratio(p_el[np.abs(g_el) > 45].mean(), p_el[np.abs(g_el) < 15].mean()),
            "clf_held_out_fold_vs_le45": _held_out_fold(held_out, ho_el > 45),
        },
        "speed": {
            "clf_pd_fold_top_vs_bottom_fifth": _ratio(
                p_v[g_v >= np.quantile(g_v, 0.8)].mean(), p_v[g_v <= np.quantile(g_v, 0.2)].mean()
            ),
            "clf_pd_spearman": float(spearmanr(g_v, p_v)[0]),
        },
        "direction": {
            "clf_pd_relative_range": _pd_range(pd_result, "psi_deg"),
            "clf_importance_share": imp["psi_deg"]["relative_to_largest"],
        },
        "azimuth": {
            "clf_azimuth_pd_relative_range": _pd_range(pd_result, "m0_azimuth_deg"),
            "clf_azimuth_importance_share": imp["m0_azimuth_deg"]["relative_to_largest"],
        },
        "relative_azimuth": {
            "clf_held_out_fold_along_vs_across": _held_out_fold(held_out, rel > np.sqrt(0.5)),
        },
        "moment": {
            "clf_pd_peak_pAm2": float(g_m[int(np.argmax(p_m))]),
            "clf_pd_below_10pct_of_peak_above_pAm2": _first_below(g_m, p_m, 0.1),
        },
    }  # fmt: skip


def _first_below(grid: NDArray[np.float64], p: NDArray[np.float64], share: float) -> float | None:
    """First grid value after the peak where ``p`` falls below ``share`` of its peak."""
    small = np.nonzero(p < share * p.max())[0]
    small = small[small > int(np.argmax(p))]
    return float(grid[small[0]]) if len(small) else None


# --- verdicts ---------------------------------------------------------------------------------


def _verdict_overall(c: Numbers, paper: PaperReported, tol: Tolerances) -> str:
    word, why = _rate_words(
        c["sim_n_anomalous"], c["sim_n"], paper.n_anomalous, paper.n_simulated, tol
    )
    text = f"{word}: {why}"
    if "clf_mean_p_pct_held_out" in c:
        prev, n = c["sim_pct_held_out_non_straight"] / 100, c["clf_n_held_out"]
        z = (c["clf_mean_p_pct_held_out"] / 100 - prev) / np.sqrt(max(prev * (1 - prev), 1e-12) / n)
        side = "matches" if abs(z) <= tol.z_noise else ("is above" if z > 0 else "is below")
        text += f"; the classifier's mean p {side} the held-out rate (z = {z:+.1f})"
    return text


def _verdict_peak(c: Numbers, paper: PaperReported, tol: Tolerances) -> str:
    f0, f = paper.peak_frequency_hz, c["sim_peak_hz"]
    if c["sim_pct_at_paper_peak"] is None:
        where = f"the campaign has no {f0:g} Hz rollers; peak at {f:g} Hz"
        located: bool | None = False
    elif np.isclose(f, f0):
        where, located = f"peak at {f0:g} Hz as in the paper", True
    elif abs(c["z_peak_over_paper_peak_hz"]) <= tol.z_noise:
        where = f"peak at {f:g} Hz, but {f0:g} Hz within sampling noise of it"
        where, located = f"{where} (z = {c['z_peak_over_paper_peak_hz']:+.1f})", None
    else:
        where = f"peak at {f:g} Hz, above {f0:g} Hz beyond sampling noise"
        where, located = f"{where} (z = {c['z_peak_over_paper_peak_hz']:+.1f})", False
    word, why = _rate_words(
        c["sim_peak_count"], c["sim_peak_n"], paper.peak_n_anomalous, paper.peak_n_simulated, tol
    )
    if word == "far" or located is False:
        lead = "differs"
    else:
        lead = "agrees" if located else "agrees within sampling noise"
    text = f"{lead}: {where}; peak rate {word} ({why})"
    if "clf_pd_peak_hz" in c:
        g = c["clf_pd_peak_hz"]
        text += f"; the classifier's PD peaks {'there too' if np.isclose(g, f) else f'at {g:g} Hz'}"
    return text


def _verdict_all_frequencies(c: Numbers, paper: PaperReported, tol: Tolerances) -> str:
    lo, hi = c["sim_frequency_range_hz"]
    covers = lo <= paper.frequency_range_hz[0] + 1e-9 and hi >= paper.frequency_range_hz[1] - 1e-9
    span = "" if covers else (
        f" (the campaign spans {lo:g}–{hi:g} Hz, the paper "
        f"{paper.frequency_range_hz[0]:g}–{paper.frequency_range_hz[1]:g} Hz)"
    )  # fmt: skip
    if not c["sim_zero_hz"]:
        return f"agrees: anomalous rollers at all {c['sim_n_frequencies']} frequencies{span}"
    none = ", ".join(
        f"{f:g} Hz (rate < {300 / n:.2f} % at 95 % among {n})"
        for f, n in zip(c["sim_zero_hz"], c["sim_zero_n"], strict=True)
    )
    return f"differs: none at {none}{span}"


def _range_word(x: float, lo: float, hi: float) -> str:
    return "within" if lo <= x <= hi else ("weaker than" if x < lo else "stronger than")


def _verdict_elevation(c: Numbers, paper: PaperReported, tol: Tolerances) -> str:
    lo, hi = paper.elevation_fold_range
    a, b = c["sim_fold_interval"]
    if not np.isfinite(a):
        fold_word = "undetermined (no anomalous rollers on one side)"
    else:
        fold_word = (
            "within" if b >= lo and a <= hi else ("weaker than" if b < lo else "stronger than")
        )
    fold = f"|el| > {paper.elevation_threshold_deg:g}° fold {c['sim_fold_vs_le45']:.2f}× " \
        f"({a:.2f}–{b:.2f}) {fold_word} the paper's {lo:g}–{hi:g}×"  # fmt: skip
    if c["sim_cells_grid"] is None:
        cell_word = "n/a"
        cells = (f"colour-map cells n/a (no grid with ≥ {tol.min_anomalous_per_cell} anomalous "
                 "rollers per cell)")  # fmt: skip
    else:
        cell_word = _range_word(c["sim_cells_max_over_min"], lo, hi)
        n_az, n_el = c["sim_cells_grid"]
        cells = (f"colour-map cells ({n_az}×{n_el}) max/min {c['sim_cells_max_over_min']:.1f}× "
                 f"{cell_word} it (p90/p10 {c['sim_cells_p90_over_p10']:.1f}×)")  # fmt: skip
    n_within = (fold_word == "within") + (cell_word == "within")
    lead = ("differs", "partly agrees", "agrees")[n_within]
    return f"{lead}: {fold}; {cells}"


def _verdict_speed(c: Numbers, paper: PaperReported, tol: Tolerances) -> str:
    z = c["z_top_vs_bottom_fifth"]
    trend = "rises" if z > tol.z_noise else ("falls" if z < -tol.z_noise else "flat")
    lead = "agrees" if trend == paper.speed_trend else "differs"
    text = f"{lead}: {trend} (fastest against slowest fifth z = {z:+.1f})"
    if "clf_pd_fold_top_vs_bottom_fifth" in c:
        fold = c["clf_pd_fold_top_vs_bottom_fifth"]
        rises = "rises" if fold >= tol.pd_fold_rising else "does not rise"
        text += f"; the classifier's PD {rises} ({fold:.1f}× from the slowest to the fastest fifth)"
    return text


def _flat_words(p_value: float, tol: Tolerances, name: str) -> tuple[str, str]:
    if not np.isfinite(p_value):
        return "n/a", "too few anomalous rollers for a χ² test"
    if p_value >= tol.alpha_flat:
        return "flat", f"flat in {name} (χ² p = {p_value:.3f} ≥ {tol.alpha_flat:g})"
    return "depends", f"the rate depends on {name} (χ² p = {p_value:.2g} < {tol.alpha_flat:g})"


def _importance_clause(share: float | None, tol: Tolerances, name: str) -> str:
    if share is None:
        return ""
    uses = "ignores" if share <= tol.importance_flat else "uses"
    return f"; the classifier {uses} {name} (importance {100 * share:.1f} % of the largest)"


def _verdict_direction(c: Numbers, paper: PaperReported, tol: Tolerances) -> str:
    word, why = _flat_words(c["sim_p_value"], tol, "ψ")
    lead = "n/a" if word == "n/a" else ("agrees" if word == paper.direction_trend else "differs")
    return f"{lead}: {why}{_importance_clause(c.get('clf_importance_share'), tol, 'ψ')}"


def _verdict_azimuth(c: Numbers, paper: PaperReported, tol: Tolerances) -> str:
    _, why = _flat_words(c["sim_azimuth_p_value"], tol, "the azimuth")
    share = c.get("clf_azimuth_importance_share")
    return f"no statement to compare; {why}{_importance_clause(share, tol, 'the azimuth')}"


def _verdict_relative(c: Numbers, paper: PaperReported, tol: Tolerances) -> str:
    z = c["z_along_vs_across"]
    if abs(z) <= tol.z_noise:
        return f"no dependence beyond sampling noise (z = {z:+.1f})"
    return (f"a dependence the paper's marginal panels cannot show: "
            f"{c['sim_fold_along_vs_across']:.2f}× (z = {z:+.1f})")  # fmt: skip


def _verdict_moment(c: Numbers, paper: PaperReported, tol: Tolerances) -> str:
    lo, hi = paper.moment_range_pAm2
    p05, p95, f = c["sim_p05_pAm2"], c["sim_p95_pAm2"], tol.moment_factor
    if p05 is None:
        return "n/a: no anomalous rollers"
    clauses = []
    if p05 < lo / f:
        clauses.append(f"reaches lower: 5 % of anomalous below {p05:.2f} pA m² (paper from {lo:g})")
    elif p05 > lo * f:
        clauses.append(
            f"starts higher: 95 % of anomalous above {p05:.2f} pA m² (paper from {lo:g})"
        )
    if p95 < hi / f:
        clauses.append(
            f"narrower: anomalies need |m0| ≲ {p95:.1f} pA m² (95 %; paper up to {hi:g})"
        )
    elif p95 > hi * f:
        clauses.append(f"wider: 5 % of anomalous above {p95:.1f} pA m² (paper up to {hi:g})")
    if not clauses:
        return (f"agrees: 90 % of anomalous within {p05:.2f}–{p95:.1f} pA m², the paper's "
                f"{lo:g}–{hi:g} pA m² within a factor {f:g}")  # fmt: skip
    return "differs: " + "; ".join(clauses)


#: Statement -> its verdict rule.
VERDICTS = {
    "overall": _verdict_overall,
    "peak": _verdict_peak,
    "all_frequencies": _verdict_all_frequencies,
    "elevation": _verdict_elevation,
    "speed": _verdict_speed,
    "direction": _verdict_direction,
    "azimuth": _verdict_azimuth,
    "relative_azimuth": _verdict_relative,
    "moment": _verdict_moment,
}


def compare(
    rollers: pd.DataFrame,
    held_out: pd.DataFrame | None = None,
    pd_result: PartialDependence | None = None,
    metrics: dict[str, Any] | None = None,
    *,
    paper: PaperReported | None = None,
    tolerances: Tolerances = TOLERANCES,
) -> dict[str, Numbers]:
    """The numbers and verdicts of the comparison (JSON-ready), one dict per statement.

    Parameters
    ----------
    rollers : DataFrame
        The campaign's ``rollers.parquet`` rows (``label``, ``frequency_hz``, ``m0_norm_Am2``,
        ``m0_elevation_deg``, ``m0_azimuth_deg``, ``v0_um_s``, ``psi_deg``).
    held_out, pd_result, metrics : optional
        The classifier's held-out rows (with ``p_anomalous``), partial dependence and metrics;
        without them the comparison is of the simulation alone.
    paper : PaperReported, optional
        Default: :func:`load_paper_reported`.
    tolerances : Tolerances
        The verdict rules.

    Returns
    -------
    dict
        Statement (keys of :data:`VERDICTS`) -> numbers (``sim_*``, ``clf_*``, ``paper_*``) and
        ``verdict``.
    """
    paper = paper or load_paper_reported()
    if len(rollers) == 0:
        raise ValueError("the comparison needs at least one roller")
    direction, azimuth, relative = _sim_angles(rollers, tolerances)
    out: dict[str, Numbers] = {
        "overall": _sim_overall(rollers, paper),
        "peak": _sim_peak(rollers, paper),
        "all_frequencies": _sim_all_frequencies(rollers, paper),
        "elevation": _sim_elevation(rollers, paper, tolerances),
        "speed": _sim_speed(rollers),
        "direction": direction,
        "azimuth": azimuth,
        "relative_azimuth": relative,
        "moment": _sim_moment(rollers, paper),
    }
    if held_out is not None and pd_result is not None and metrics is not None:
        for key, numbers in _classifier_numbers(held_out, pd_result, metrics).items():
            out[key].update(numbers)
    for key, rule in VERDICTS.items():
        out[key]["verdict"] = rule(out[key], paper, tolerances)
    return out


# --- the report -------------------------------------------------------------------------------


def _fmt(x: Any, spec: str = ".2f") -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and not np.isfinite(x):
        return "∞" if x > 0 else "n/a"
    return format(x, spec)


def _paper_texts(p: PaperReported) -> dict[str, str]:
    lo_f, hi_f = p.frequency_range_hz
    lo_m, hi_m = p.moment_range_pAm2
    return {
        "overall": f"{p.n_anomalous:,} anomalous of {p.n_simulated:,} simulated "
        f"({100 * p.n_anomalous / p.n_simulated:.1f} %)",
        "peak": f"peak at {p.peak_frequency_hz:g} Hz, ≈ {p.peak_n_anomalous:,} of "
        f"{p.peak_n_simulated:,} (≈ {100 * p.peak_n_anomalous / p.peak_n_simulated:.0f} %)",
        "all_frequencies": f"anomalous motion at every frequency, {lo_f:g}–{hi_f:g} Hz",
        "elevation": f"|elevation| > {p.elevation_threshold_deg:g}° "
        f"{p.elevation_fold_range[0]:g}–{p.elevation_fold_range[1]:g}× likelier "
        "(read off the Fig. 4(d) colour map)",
        "speed": f"likelihood {p.speed_trend} with the initial speed",
        "direction": f"{p.direction_trend} in the initial velocity direction ψ",
        "azimuth": "Fig. 4(d) colour map, no statement",
        "relative_azimuth": "–",
        "moment": f"most likely for |m0| in {lo_m:g}–{hi_m:g} pA m²",
    }


def _sim_texts(c: dict[str, Numbers]) -> dict[str, str]:
    o, pk, af, el, sp, di, az, ra, mo = (c[k] for k in VERDICTS)
    at_paper = _fmt(pk["sim_pct_at_paper_peak"])
    grid = el["sim_cells_grid"]
    return {
        "overall": f"{o['sim_n_anomalous']:,} of {o['sim_n']:,} ({_fmt(o['sim_pct_of_all'])} %)",
        "peak": f"peak at {pk['sim_peak_hz']:g} Hz: {pk['sim_peak_count']} of {pk['sim_peak_n']} "
        f"({_fmt(pk['sim_peak_pct_of_all'])} %); {pk['paper_peak_hz']:g} Hz: {at_paper} %",
        "all_frequencies": f"fewest at {af['sim_min_hz']:g} Hz: {af['sim_min_count']} "
        f"({_fmt(af['sim_min_pct_of_all'], '.3f')} %)",
        "elevation": f"{_fmt(el['sim_fold_vs_le45'])}× vs |el| ≤ {el['paper_threshold_deg']:g}° "
        f"({_fmt(el['sim_pct_gt45'])} % "
        f"vs {_fmt(el['sim_pct_le45'])} %); {_fmt(el['sim_fold_vs_lt15'])}× vs |el| < 15°; "
        + (f"{grid[0]}×{grid[1]} equal-area cells: max/min {_fmt(el['sim_cells_max_over_min'], '.1f')}×, "
           f"p90/p10 {_fmt(el['sim_cells_p90_over_p10'], '.1f')}×" if grid else "cells: n/a"),
        "speed": f"fastest fifth {_fmt(sp['sim_fold_top_vs_bottom_fifth'], '.1f')}× the slowest; "
        f"Spearman ρ of 9 binned rates {_fmt(sp['sim_spearman_binned'])}",
        "direction": f"χ² over {di['sim_n_bins']} ψ bins p = {_fmt(di['sim_p_value'], '.3f')}; "
        f"max/min bin rate {_fmt(di['sim_max_over_min'])}",
        "azimuth": f"χ² over {az['sim_azimuth_n_bins']} bins p = "
        f"{_fmt(az['sim_azimuth_p_value'], '.3f')}; max/min bin rate "
        f"{_fmt(az['sim_azimuth_max_over_min'])}",
        "relative_azimuth": "moment within 45° of the velocity axis: "
        f"{_fmt(ra['sim_fold_along_vs_across'])}× the rate of a moment across it",
        "moment": f"90 % of anomalous within {_fmt(mo['sim_p05_pAm2'])}–"
        f"{_fmt(mo['sim_p95_pAm2'], '.1f')} pA m² (sampled {_fmt(mo['sim_range_pAm2'][0])}–"
        f"{_fmt(mo['sim_range_pAm2'][1], '.1f')}); peak bin "
        f"{_fmt(mo['sim_peak_bin_pAm2'][0], '.1f')}–{_fmt(mo['sim_peak_bin_pAm2'][1], '.1f')} "
        f"pA m² ({_fmt(mo['sim_peak_bin_pct'])} %)",
    }  # fmt: skip


def _clf_texts(c: dict[str, Numbers]) -> dict[str, str]:
    if "clf_pd_peak_hz" not in c["peak"]:
        return dict.fromkeys(VERDICTS, "–")
    o, pk, af, el, sp, di, az, ra, mo = (c[k] for k in VERDICTS)
    return {
        "overall": f"mean p = {_fmt(o['clf_mean_p_pct_held_out'])} % on held-out non-straight "
        f"rollers (simulated {_fmt(o['sim_pct_held_out_non_straight'])} %)",
        "peak": f"partial dependence peaks at {pk['clf_pd_peak_hz']:g} Hz "
        f"({_fmt(pk['clf_pd_peak_pct'])} %)",
        "all_frequencies": f"PD lowest {_fmt(af['clf_pd_min_pct'], '.3f')} % at "
        f"{af['clf_pd_min_hz']:g} Hz",
        "elevation": f"PD {_fmt(el['clf_pd_fold_vs_le45'])}× vs ≤ 45°, "
        f"{_fmt(el['clf_pd_fold_vs_lt15'])}× vs < 15°; held-out mean p "
        f"{_fmt(el['clf_held_out_fold_vs_le45'])}×",
        "speed": f"PD top/bottom fifth {_fmt(sp['clf_pd_fold_top_vs_bottom_fifth'], '.1f')}×; "
        f"Spearman ρ {_fmt(sp['clf_pd_spearman'])}",
        "direction": f"PD range {_fmt(100 * di['clf_pd_relative_range'], '.0f')} % of its mean; "
        f"importance {_fmt(100 * di['clf_importance_share'], '.1f')} % of the largest",
        "azimuth": f"PD range {_fmt(100 * az['clf_azimuth_pd_relative_range'], '.0f')} % of its "
        f"mean; importance {_fmt(100 * az['clf_azimuth_importance_share'], '.1f')} % of the largest",
        "relative_azimuth": f"held-out mean p {_fmt(ra['clf_held_out_fold_along_vs_across'])}×",
        "moment": f"PD peaks at {_fmt(mo['clf_pd_peak_pAm2'], '.1f')} pA m², < 10 % of its peak "
        f"above {_fmt(mo['clf_pd_below_10pct_of_peak_above_pAm2'], '.1f')} pA m²",
    }


#: Row labels of the table.
STATEMENTS = {
    "overall": "overall anomalous fraction",
    "peak": "peak frequency and its rate",
    "all_frequencies": "anomalies at all frequencies",
    "elevation": "|elevation| > 45° likelier",
    "speed": "rises with speed",
    "direction": "independent of velocity direction ψ",
    "azimuth": "(colour map) the moment's azimuth",
    "relative_azimuth": "(not in the paper) azimuth relative to ψ",
    "moment": "moment-magnitude range",
}


def render(
    c: dict[str, Numbers],
    metrics: dict[str, Any] | None = None,
    n_held_out: int = 0,
    *,
    paper: PaperReported | None = None,
    tolerances: Tolerances = TOLERANCES,
) -> str:
    """The Markdown report of :func:`compare`'s numbers."""
    paper = paper or load_paper_reported()
    texts = (_paper_texts(paper), _sim_texts(c), _clf_texts(c))
    rows = [
        (STATEMENTS[k], texts[0][k], texts[1][k], texts[2][k], c[k]["verdict"]) for k in VERDICTS
    ]
    pk = c["peak"]
    sim_pct = pk["sim_pct_of_all_by_frequency"]
    if metrics is not None:
        who = (f"Classifier: the random forest of `model.skops`, evaluated on {n_held_out} "
               f"held-out rollers (ROC AUC {metrics['roc_auc']:.3f}, average precision "
               f"{metrics['average_precision']:.3f}); PD = partial dependence (mean predicted rate "
               "with one feature set to each value); its rates are among non-straight rollers.")  # fmt: skip
    else:
        who = "No classifier: the simulation alone."
    lines = [
        "# Fig. 4: the paper against the simulation and the classifier",
        "",
        f"Simulation: all {c['overall']['sim_n']:,} rollers of the campaign; its rates, like the "
        f"paper's, are counts over all rollers. {who} 1 pA m² = 1e-12 A m².",
        "",
        "| statement | paper | simulation | classifier | verdict |",
        "|---|---|---|---|---|",
        *(f"| {' | '.join(_cell(x) for x in r)} |" for r in rows),
        "",
        "Per frequency, anomalous % of all rollers (simulation, ± one binomial standard error) "
        "and partial dependence % (classifier):",
        "",
        "| f [Hz] | " + " | ".join(sim_pct) + " |",
        "|---|" + "---|" * len(sim_pct),
        "| simulation | " + " | ".join(
            f"{_fmt(v)} ± {_fmt(pk['sim_se_pct_by_frequency'][f])}" for f, v in sim_pct.items()
        ) + " |",
        *(["| classifier PD | " + " | ".join(_fmt(v) for v in pk["clf_pd_pct_by_frequency"].values())
           + " |"] if "clf_pd_pct_by_frequency" in pk else []),
        "",
        f"Verdict tolerances: {tolerances.describe()}.",
        "",
        "The paper's figures (`mqr_discover/data/paper_reported.json`) and where it states them:",
        "",
        *(f"- {k}: {v}" for k, v in paper.sources.items()),
        "",
    ]  # fmt: skip
    return "\n".join(lines)


def write_comparison(
    rollers: pd.DataFrame,
    held_out: pd.DataFrame,
    pd_result: PartialDependence,
    metrics: dict[str, Any],
    path: str | os.PathLike[str],
    others: dict[str, pd.DataFrame] | None = None,
) -> dict[str, Numbers]:
    """Write ``paper_comparison.md`` and return its numbers and verdicts (for ``metrics.json``).

    ``others`` maps a name (e.g. the mobilities of a calibrated model) to the roller table of
    another campaign; each gets its own simulation column and verdicts, beside the trained one.
    """
    paper = load_paper_reported()
    numbers = compare(rollers, held_out, pd_result, metrics, paper=paper)
    text = render(numbers, metrics, int(_binary(held_out).sum()), paper=paper)
    compared = {name: compare(table, paper=paper) for name, table in (others or {}).items()}
    if compared:
        text += render_models({"this campaign": numbers, **compared})
        numbers = {**numbers, "other_models": compared}  # type: ignore[dict-item]
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(text)
    return numbers


def render_models(models: dict[str, dict[str, Numbers]]) -> str:
    """A section comparing the simulations of several models with the paper, statement by
    statement (each model's numbers and verdict from :func:`compare`)."""
    names = list(models)
    texts = {name: _sim_texts(c) for name, c in models.items()}
    head = "| statement | " + " | ".join(names) + " |"
    lines = [
        "",
        "## The simulation of each model beside the paper",
        "",
        head,
        "|---|" + "---|" * len(names),
    ]
    for key in VERDICTS:
        cells = [f"{texts[n][key]} — **{models[n][key]['verdict']}**" for n in names]
        lines.append(f"| {' | '.join(_cell(x) for x in [STATEMENTS[key], *cells])} |")
    lines += ["", "Per frequency, anomalous % of all rollers (± one binomial standard error):", ""]
    freqs = list(models[names[0]]["peak"]["sim_pct_of_all_by_frequency"])
    lines += ["| model | " + " | ".join(freqs) + " |", "|---|" + "---|" * len(freqs)]
    for name in names:
        pk = models[name]["peak"]
        pct, se = pk["sim_pct_of_all_by_frequency"], pk["sim_se_pct_by_frequency"]
        cells = [f"{_fmt(pct[f])} ± {_fmt(se[f])}" if f in pct else "–" for f in freqs]
        lines.append(f"| {_cell(name)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _cell(text: str) -> str:
    """A Markdown table cell: pipes inside it (|m0|, |elevation|) are escaped."""
    return text.replace("|", r"\|")
