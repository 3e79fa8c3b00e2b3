"""``paper_comparison.md``: the paper's Fig. 4 statements against the simulation and the classifier.

Rates "of all rollers" follow the paper (anomalous count over every simulated roller); the
classifier predicts the rate among non-straight rollers, so its columns use that denominator.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np
import pandas as pd
from scipy.stats import chi2_contingency, spearmanr

from ._eval import PartialDependence
from ._features import PAM2_PER_AM2, POSITIVE, STRAIGHT

#: The paper's statements (Cenev, Havu & Timonen, Fig. 4 and its discussion).
PAPER = {
    "overall": "3,220 anomalous of 100,000 simulated (3.2 %)",
    "peak": "peak at 1.5 Hz, ≈ 1000 of 10^4 (≈ 10 %)",
    "all_frequencies": "anomalous motion at every frequency, 0.2–2.75 Hz",
    "elevation": "|elevation| > 45° 5–20× likelier than in-plane",
    "speed": "likelihood rises with the initial speed",
    "direction": "no dependence on the initial velocity direction ψ",
    "moment": "most likely for |m0| in 0.1–3 × 10^-11 A m²",
}


def _anomalous(rollers: pd.DataFrame) -> np.ndarray:
    return rollers["label"].astype(str).to_numpy() == POSITIVE


def _binary(rollers: pd.DataFrame) -> np.ndarray:
    return rollers["label"].astype(str).to_numpy() != STRAIGHT


def _rate(mask: np.ndarray, rollers: pd.DataFrame, among_binary: bool = True) -> float:
    a = _anomalous(rollers)[mask]
    den = _binary(rollers)[mask].sum() if among_binary else mask.sum()
    return float(a.sum() / den) if den else float("nan")


def _ratio(a: float, b: float) -> float:
    return a / b if b > 0 else float("inf")


def _angle_bins(x: np.ndarray, lo: float, hi: float, k: int) -> np.ndarray:
    return np.clip(((x - lo) / (hi - lo) * k).astype(int), 0, k - 1)


def _flatness(
    x: np.ndarray, rollers: pd.DataFrame, lo: float, hi: float, k: int = 12
) -> dict[str, float]:
    """Chi-square test of independence of label and angle bin (non-straight rollers), with the
    max/min rate over the bins."""
    keep = _binary(rollers)
    bins = _angle_bins(x[keep], lo, hi, k)
    anom = _anomalous(rollers)[keep]
    table = np.array([np.bincount(bins, weights=anom, minlength=k),
                      np.bincount(bins, weights=~anom, minlength=k)])  # fmt: skip
    rates = table[0] / table.sum(axis=0)
    p_value = float(chi2_contingency(table)[1]) if table[0].sum() > 0 else float("nan")
    return {"p_value": p_value, "max_over_min": _ratio(rates.max(), rates.min())}


def _pd_range(pd_result: PartialDependence, name: str) -> float:
    p = pd_result.one_d[name][1]
    return float((p.max() - p.min()) / p.mean()) if p.mean() > 0 else float("nan")


def compare(
    rollers: pd.DataFrame,
    held_out: pd.DataFrame,
    pd_result: PartialDependence,
    metrics: dict[str, Any],
) -> dict[str, Any]:
    """The numbers of the comparison (JSON-ready), keyed like :data:`PAPER`."""
    out: dict[str, Any] = {}
    anom = _anomalous(rollers)
    out["overall"] = {
        "sim_pct_of_all": 100 * float(anom.mean()),
        "sim_n_anomalous": int(anom.sum()),
        "sim_n": len(rollers),
        "clf_mean_p_pct_held_out": 100 * metrics["mean_p_anomalous"],
        "sim_pct_held_out_non_straight": 100 * metrics["prevalence"],
    }
    f = rollers["frequency_hz"].to_numpy()
    freqs = np.unique(f)
    per_f = {float(v): (int(anom[f == v].sum()), 100 * float(anom[f == v].mean())) for v in freqs}
    f_peak = max(per_f, key=lambda v: per_f[v][1])
    grid, p = pd_result.one_d["frequency_hz"]
    i = int(np.argmax(p))
    out["peak"] = {
        "sim_peak_hz": f_peak,
        "sim_peak_count": per_f[f_peak][0],
        "sim_peak_pct_of_all": per_f[f_peak][1],
        "sim_pct_of_all_by_frequency": {f"{k:g}": v[1] for k, v in per_f.items()},
        "clf_pd_peak_hz": float(grid[i]),
        "clf_pd_peak_pct": 100 * float(p[i]),
        "clf_pd_pct_by_frequency": {f"{g:g}": 100 * float(v) for g, v in zip(grid, p, strict=True)},
    }
    f_min = min(per_f, key=lambda v: per_f[v][0])
    out["all_frequencies"] = {
        "sim_all_nonzero": all(v[0] > 0 for v in per_f.values()),
        "sim_min_count": per_f[f_min][0],
        "sim_min_hz": f_min,
        "sim_min_pct_of_all": per_f[f_min][1],
        "clf_pd_min_pct": 100 * float(p.min()),
        "clf_pd_min_hz": float(grid[int(np.argmin(p))]),
    }
    el = np.abs(rollers["m0_elevation_deg"].to_numpy())
    g_el, p_el = pd_result.one_d["m0_elevation_deg"]  # grid uniform in sin(el): sphere mean
    hi_el, lo_el = np.abs(g_el) > 45, np.abs(g_el) <= 45
    inplane = np.abs(g_el) < 15
    ho_el = np.abs(held_out["m0_elevation_deg"].to_numpy())
    ho_keep = _binary(held_out)
    ho_p = held_out["p_anomalous"].to_numpy()
    out["elevation"] = {
        "sim_fold_vs_le45": _ratio(_rate(el > 45, rollers), _rate(el <= 45, rollers)),
        "sim_fold_vs_lt15": _ratio(_rate(el > 45, rollers), _rate(el < 15, rollers)),
        "sim_pct_gt45": 100 * _rate(el > 45, rollers),
        "sim_pct_le45": 100 * _rate(el <= 45, rollers),
        "clf_pd_fold_vs_le45": _ratio(p_el[hi_el].mean(), p_el[lo_el].mean()),
        "clf_pd_fold_vs_lt15": _ratio(p_el[hi_el].mean(), p_el[inplane].mean()),
        "clf_held_out_fold_vs_le45": _ratio(
            ho_p[ho_keep & (ho_el > 45)].mean(), ho_p[ho_keep & (ho_el <= 45)].mean()
        ),
    }
    v = rollers["v0_um_s"].to_numpy()
    v_lo, v_hi = np.quantile(v, [0.2, 0.8])
    edges = np.linspace(v.min(), v.max() + 1e-9, 10)
    vb = np.clip(np.digitize(v, edges) - 1, 0, 8)
    rates_v = [_rate(vb == k, rollers) for k in range(9)]
    g_v, p_v = pd_result.one_d["v0_um_s"]
    out["speed"] = {
        "sim_fold_top_vs_bottom_fifth": _ratio(
            _rate(v >= v_hi, rollers), _rate(v <= v_lo, rollers)
        ),
        "sim_spearman_binned": float(spearmanr(np.arange(9), rates_v)[0]),
        "clf_pd_fold_top_vs_bottom_fifth": _ratio(
            p_v[g_v >= np.quantile(g_v, 0.8)].mean(), p_v[g_v <= np.quantile(g_v, 0.2)].mean()
        ),
        "clf_pd_spearman": float(spearmanr(g_v, p_v)[0]),
    }
    imp = metrics["permutation_importance"]
    out["direction"] = {
        **{
            f"sim_{k}": val
            for k, val in _flatness(rollers["psi_deg"].to_numpy(), rollers, 0, 360).items()
        },
        "clf_pd_relative_range": _pd_range(pd_result, "psi_deg"),
        "clf_importance_share": imp["psi_deg"]["relative_to_largest"],
        **{
            f"sim_azimuth_{k}": val
            for k, val in _flatness(
                rollers["m0_azimuth_deg"].to_numpy(), rollers, -180, 180
            ).items()
        },
        "clf_azimuth_pd_relative_range": _pd_range(pd_result, "m0_azimuth_deg"),
        "clf_azimuth_importance_share": imp["m0_azimuth_deg"]["relative_to_largest"],
    }
    # Not in the paper: the moment's azimuth relative to the velocity direction.
    rel = np.abs(
        np.cos(np.radians(rollers["m0_azimuth_deg"].to_numpy() - rollers["psi_deg"].to_numpy()))
    )
    ho_rel = np.abs(
        np.cos(np.radians(held_out["m0_azimuth_deg"].to_numpy() - held_out["psi_deg"].to_numpy()))
    )
    along, across = np.sqrt(0.5), np.sqrt(0.5)
    out["relative_azimuth"] = {
        "sim_fold_along_vs_across": _ratio(
            _rate(rel > along, rollers), _rate(rel <= across, rollers)
        ),
        "clf_held_out_fold_along_vs_across": _ratio(
            ho_p[ho_keep & (ho_rel > along)].mean(), ho_p[ho_keep & (ho_rel <= across)].mean()
        ),
    }
    m = rollers["m0_norm_Am2"].to_numpy() * PAM2_PER_AM2
    m_edges = np.linspace(m.min(), m.max() + 1e-9, 16)
    mb = np.clip(np.digitize(m, m_edges) - 1, 0, 14)
    rates_m = np.array([_rate(mb == k, rollers) for k in range(15)])
    k_peak = int(np.nanargmax(rates_m))
    above = np.nonzero(rates_m < 0.001)[0]
    above = above[above > k_peak]
    g_m, p_m = pd_result.one_d["m0_norm_pAm2"]
    small = np.nonzero(p_m < 0.1 * p_m.max())[0]
    small = small[small > int(np.argmax(p_m))]
    out["moment"] = {
        "sim_p05_pAm2": float(np.quantile(m[anom], 0.05)) if anom.any() else None,
        "sim_p95_pAm2": float(np.quantile(m[anom], 0.95)) if anom.any() else None,
        "sim_peak_bin_pAm2": [float(m_edges[k_peak]), float(m_edges[k_peak + 1])],
        "sim_peak_bin_pct": 100 * float(rates_m[k_peak]),
        "sim_rate_below_0.1pct_above_pAm2": float(m_edges[above[0]]) if len(above) else None,
        "clf_pd_peak_pAm2": float(g_m[int(np.argmax(p_m))]),
        "clf_pd_below_10pct_of_peak_above_pAm2": float(g_m[small[0]]) if len(small) else None,
    }
    return out


def _fmt(x: Any, spec: str = ".2f") -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and not np.isfinite(x):
        return "∞" if x > 0 else "n/a"
    return format(x, spec)


def _flat_verdict(p_value: float, importance_share: float) -> str:
    """'agrees' when neither the simulation (χ² at 1 %) nor the classifier (<= 10 % of the
    largest importance) shows a dependence."""
    sim_flat = not p_value < 0.01
    clf_flat = importance_share <= 0.1
    if sim_flat and clf_flat:
        return "agrees: flat"
    if clf_flat:
        return f"weak marginal dependence in the simulation (χ² p = {p_value:.3f}); the classifier ignores it"
    return "differs: the classifier uses it"


def render(c: dict[str, Any], metrics: dict[str, Any], n_held_out: int) -> str:
    """The Markdown table."""
    o, pk, af, el, sp, di, ra, mo = (c[k] for k in (
        "overall", "peak", "all_frequencies", "elevation", "speed", "direction",
        "relative_azimuth", "moment"))  # fmt: skip
    paper_peak_ok = pk["sim_peak_hz"] == 1.5
    rows = [
        ("overall anomalous fraction", PAPER["overall"],
         f"{o['sim_n_anomalous']} of {o['sim_n']} ({_fmt(o['sim_pct_of_all'])} %)",
         f"mean p = {_fmt(o['clf_mean_p_pct_held_out'])} % on held-out non-straight rollers "
         f"(simulated {_fmt(o['sim_pct_held_out_non_straight'])} %)",
         "close (calibrated μ_eff; DESIGN §2)"),
        ("peak frequency and its rate", PAPER["peak"],
         f"peak at {pk['sim_peak_hz']:g} Hz: {pk['sim_peak_count']} anomalous "
         f"({_fmt(pk['sim_peak_pct_of_all'])} % of all); 1.5 Hz: "
         f"{_fmt(pk['sim_pct_of_all_by_frequency'].get('1.5'))} %",
         f"partial dependence peaks at {pk['clf_pd_peak_hz']:g} Hz "
         f"({_fmt(pk['clf_pd_peak_pct'])} %); 1.5 Hz: "
         f"{_fmt(pk['clf_pd_pct_by_frequency'].get('1.5'))} %",
         "agrees" if paper_peak_ok else "differs: peak at 1.5–2.0 Hz, lower rate"),
        ("anomalies at all frequencies", PAPER["all_frequencies"],
         f"{'yes' if af['sim_all_nonzero'] else 'no'}; fewest at {af['sim_min_hz']:g} Hz: "
         f"{af['sim_min_count']} ({_fmt(af['sim_min_pct_of_all'], '.3f')} %)",
         f"PD > 0 everywhere, lowest {_fmt(af['clf_pd_min_pct'], '.3f')} % at "
         f"{af['clf_pd_min_hz']:g} Hz",
         "agrees" if af["sim_all_nonzero"] else "differs"),
        ("|elevation| > 45° likelier", PAPER["elevation"],
         f"{_fmt(el['sim_fold_vs_le45'])}× vs |el| ≤ 45° ({_fmt(el['sim_pct_gt45'])} % vs "
         f"{_fmt(el['sim_pct_le45'])} %); {_fmt(el['sim_fold_vs_lt15'])}× vs |el| < 15°",
         f"PD {_fmt(el['clf_pd_fold_vs_le45'])}× vs ≤ 45°, {_fmt(el['clf_pd_fold_vs_lt15'])}× vs "
         f"< 15°; held-out mean p {_fmt(el['clf_held_out_fold_vs_le45'])}×",
         "same direction, much weaker fold" if el["sim_fold_vs_le45"] < 5 else "agrees"),
        ("rises with speed", PAPER["speed"],
         f"fastest fifth {_fmt(sp['sim_fold_top_vs_bottom_fifth'], '.1f')}× the slowest; "
         f"Spearman ρ of 9 binned rates {_fmt(sp['sim_spearman_binned'])}",
         f"PD top/bottom fifth {_fmt(sp['clf_pd_fold_top_vs_bottom_fifth'], '.1f')}×; "
         f"Spearman ρ {_fmt(sp['clf_pd_spearman'])}",
         "agrees" if sp["sim_spearman_binned"] > 0.5 and sp["clf_pd_spearman"] > 0.5 else "differs"),
        ("independent of velocity direction ψ", PAPER["direction"],
         f"χ² test over 12 ψ bins p = {_fmt(di['sim_p_value'], '.3f')}; max/min bin rate "
         f"{_fmt(di['sim_max_over_min'])}",
         f"PD range {_fmt(100 * di['clf_pd_relative_range'], '.0f')} % of its mean; permutation "
         f"importance {_fmt(100 * di['clf_importance_share'], '.1f')} % of the largest",
         _flat_verdict(di["sim_p_value"], di["clf_importance_share"])),
        ("(DESIGN §2) flat in the moment's azimuth", "Fig. 4(d) colour map, no statement",
         f"χ² p = {_fmt(di['sim_azimuth_p_value'], '.3f')}; max/min bin rate "
         f"{_fmt(di['sim_azimuth_max_over_min'])}",
         f"PD range {_fmt(100 * di['clf_azimuth_pd_relative_range'], '.0f')} % of its mean; "
         f"importance {_fmt(100 * di['clf_azimuth_importance_share'], '.1f')} % of the largest",
         _flat_verdict(di["sim_azimuth_p_value"], di["clf_azimuth_importance_share"])),
        ("(not in the paper) azimuth relative to ψ", "–",
         f"moment within 45° of the velocity axis: {_fmt(ra['sim_fold_along_vs_across'])}× the "
         "rate of a moment across it",
         f"held-out mean p {_fmt(ra['clf_held_out_fold_along_vs_across'])}×",
         "a dependence the paper's marginal panels cannot show"),
        ("moment-magnitude range", PAPER["moment"],
         f"90 % of anomalous within {_fmt(mo['sim_p05_pAm2'])}–{_fmt(mo['sim_p95_pAm2'], '.1f')} "
         f"pA m²; peak bin {_fmt(mo['sim_peak_bin_pAm2'][0], '.1f')}–"
         f"{_fmt(mo['sim_peak_bin_pAm2'][1], '.1f')} pA m² ({_fmt(mo['sim_peak_bin_pct'])} %); "
         f"< 0.1 % above {_fmt(mo['sim_rate_below_0.1pct_above_pAm2'], '.1f')} pA m²",
         f"PD peaks at {_fmt(mo['clf_pd_peak_pAm2'], '.1f')} pA m², < 10 % of its peak above "
         f"{_fmt(mo['clf_pd_below_10pct_of_peak_above_pAm2'], '.1f')} pA m²",
         "narrower: anomalies need |m0| ≲ 2 × 10^-11 A m²"),
    ]  # fmt: skip
    lines = [
        "# Fig. 4: the paper against the simulation and the classifier",
        "",
        f"Simulation: all {o['sim_n']} rollers of the campaign. Classifier: the random forest "
        f"of `model.skops`, evaluated on {n_held_out} held-out rollers (ROC AUC "
        f"{metrics['roc_auc']:.3f}, average precision {metrics['average_precision']:.3f}); "
        "PD = partial dependence (mean predicted rate with one feature set to each value). "
        "1 pA m² = 1e-12 A m². Rates of the paper and of 'of all' are counts over all "
        "rollers; the classifier's are among non-straight rollers.",
        "",
        "| statement | paper | simulation | classifier | verdict |",
        "|---|---|---|---|---|",
        *(f"| {' | '.join(_cell(c) for c in r)} |" for r in rows),
        "",
        "Per frequency, anomalous % of all rollers (simulation) and partial dependence % "
        "(classifier):",
        "",
        "| f [Hz] | " + " | ".join(pk["sim_pct_of_all_by_frequency"]) + " |",
        "|---|" + "---|" * len(pk["sim_pct_of_all_by_frequency"]),
        "| simulation | " + " | ".join(_fmt(v) for v in pk["sim_pct_of_all_by_frequency"].values()) + " |",
        "| classifier PD | " + " | ".join(_fmt(v) for v in pk["clf_pd_pct_by_frequency"].values()) + " |",
        "",
        "The per-frequency fraction carries an irreducible spread of about 2 % relative "
        "(chaotic rollers, DESIGN §2): read the second digit with care.",
        "",
    ]  # fmt: skip
    return "\n".join(lines)


def write_comparison(
    rollers: pd.DataFrame,
    held_out: pd.DataFrame,
    pd_result: PartialDependence,
    metrics: dict[str, Any],
    path: str | os.PathLike[str],
) -> dict[str, Any]:
    """Write ``paper_comparison.md`` and return its numbers (for ``metrics.json``)."""
    numbers = compare(rollers, held_out, pd_result, metrics)
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(render(numbers, metrics, int(_binary(held_out).sum())))
    return numbers


def _cell(text: str) -> str:
    """A Markdown table cell: pipes inside it (|m0|, |elevation|) are escaped."""
    return text.replace("|", r"\|")
