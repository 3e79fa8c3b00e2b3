"""Verdicts as values: each statement's rule turns its numbers into a :class:`Verdict`.

A verdict has a ``status`` — ``agrees`` | ``close`` | ``partly`` | ``differs`` (in that order
of severity) or ``no-statement`` (the paper says nothing to compare) — and a ``reason`` that
quotes the numbers. A statement with several parts (the peak's frequency and its rate; the
elevation's increase and its fold) has the worst status of its parts.

- ``agrees``: within sampling noise (abs(z) ≤ ``z_noise``), inside the paper's range, or the same
  trend.
- ``close``: beyond sampling noise but within ``relative_close`` of the paper's rate, or a peak
  beside the paper's within sampling noise of it, or a ratio outside the paper's range whose
  interval reaches into it.
- ``partly``: one part of a range statement holds and the other does not (one end of the ‖m0‖
  range; a campaign that spans only part of the paper's frequencies).
- ``differs``: anything else.

Each rule reads its statement one way, ``counts`` (what Fig. 4 draws) or ``rates``; the
numbers carry both (:mod:`._numbers`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ._numbers import Numbers
from ._paper import PaperReported
from ._settings import Tolerances

#: Statuses in order of severity.
STATUSES = ("agrees", "close", "partly", "differs")
NO_STATEMENT = "no-statement"
#: The two readings of a Fig. 4 statement.
READINGS = ("counts", "rates")


@dataclass(frozen=True)
class Part:
    """One checkable part of a statement: its name, status and reason."""

    name: str
    status: str
    reason: str

    def to_dict(self) -> dict[str, str]:
        """JSON-ready copy."""
        return {"part": self.name, "status": self.status, "reason": self.reason}


@dataclass(frozen=True)
class Verdict:
    """A statement's verdict: the worst status of its parts, and their reasons.

    Attributes
    ----------
    status : str
        One of ``STATUSES`` or ``NO_STATEMENT``.
    reason : str
        The parts' reasons, joined.
    parts : tuple of Part
    """

    status: str
    reason: str
    parts: tuple[Part, ...] = ()

    @classmethod
    def of(cls, *parts: Part) -> Verdict:
        """The verdict of ``parts``: the worst status, the reasons in order."""
        return cls(worst(p.status for p in parts), "; ".join(p.reason for p in parts), parts)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return {
            "status": self.status,
            "reason": self.reason,
            "parts": [p.to_dict() for p in self.parts],
        }


def worst(statuses: Iterable[str]) -> str:
    """The most severe of ``statuses`` (``no-statement`` only if every one is)."""
    ranked = [s for s in statuses if s != NO_STATEMENT]
    if not ranked:
        return NO_STATEMENT
    return max(ranked, key=STATUSES.index)


def _fmt(x: Any, spec: str = ".2f") -> str:
    if x is None:
        return "n/a"
    if isinstance(x, float) and not np.isfinite(x):
        return "∞" if x > 0 else "n/a"
    return format(x, spec)


def _rate_part(
    name: str, pct: float, z: float, rel: float, paper_pct: float, tol: Tolerances, what: str
) -> Part:
    """``agrees`` within sampling noise, ``close`` within ``relative_close``, else ``differs``."""
    head = f"{what} {pct:.2f} % against the paper's {paper_pct:.3g} %"
    if abs(z) <= tol.z_noise:
        return Part(name, "agrees", f"{head}, within sampling noise (z = {z:+.1f})")
    side = "lower" if rel < 0 else "higher"
    status = "close" if abs(rel) <= tol.relative_close else "differs"
    within = "within" if status == "close" else "beyond"
    return Part(
        name,
        status,
        f"{head}: {100 * abs(rel):.0f} % {side}, {within} {100 * tol.relative_close:g} % "
        f"(z = {z:+.1f})",
    )


def _range_part(
    name: str, value: float | None, interval: list[float | None], lo: float, hi: float, what: str
) -> Part:
    """``agrees`` inside [lo, hi], ``close`` if the interval reaches it, else ``differs``."""
    if value is None or not np.isfinite(value):
        return Part(name, "differs", f"{what} not measurable")
    a, b = interval
    text = f"{what} {value:.2f}× ({_fmt(a)}–{_fmt(b)}) against the paper's {lo:g}–{hi:g}×"
    if lo <= value <= hi:
        return Part(name, "agrees", f"{text}: within")
    if a is not None and b is not None and b >= lo and a <= hi:
        return Part(name, "close", f"{text}: outside, its interval reaches the range")
    return Part(name, "differs", f"{text}: {'weaker' if value < lo else 'stronger'}")


# --- the rules -------------------------------------------------------------------------------


def overall(c: Numbers, paper: PaperReported, tol: Tolerances, reading: str) -> Verdict:
    """The anomalous fraction (counts over all rollers: both readings are one)."""
    return Verdict.of(
        _rate_part(
            "fraction",
            c["pct"],
            c["z_vs_paper"],
            c["relative_difference"],
            c["paper_pct"],
            tol,
            f"{c['n_anomalous']:,} of {c['n']:,} anomalous:",
        )
    )


def peak(c: Numbers, paper: PaperReported, tol: Tolerances, reading: str) -> Verdict:
    """Where the peak is (against the paper's frequency) and how high (against its rate)."""
    p = c[reading]
    f0, f = c["paper_peak_hz"], p["peak_hz"]
    what = "most anomalous rollers" if reading == "counts" else "highest rate"
    z = p["z_vs_paper_peak_hz"]
    if c["pct_at_paper_peak"] is None:
        loc = Part(
            "location", "differs", f"the campaign has no {f0:g} Hz rollers; {what} at {f:g} Hz"
        )
    elif np.isclose(f, f0):
        loc = Part("location", "agrees", f"{what} at {f0:g} Hz, as in the paper")
    elif abs(z) <= tol.z_noise:
        loc = Part(
            "location",
            "close",
            f"{what} at {f:g} Hz, {f0:g} Hz within sampling noise of "
            f"it ({c['pct_at_paper_peak']:.2f} %, z = {z:+.1f})",
        )
    else:
        loc = Part(
            "location",
            "differs",
            f"{what} at {f:g} Hz, above {f0:g} Hz "
            f"({c['pct_at_paper_peak']:.2f} %) beyond sampling noise (z = {z:+.1f})",
        )
    rate = _rate_part(
        "rate",
        p["pct"],
        p["z_vs_paper"],
        p["relative_difference"],
        c["paper_peak_pct"],
        tol,
        f"there {p['n_anomalous']:,} of {p['n']:,}:",
    )
    return Verdict.of(loc, rate)


def all_frequencies(c: Numbers, paper: PaperReported, tol: Tolerances, reading: str) -> Verdict:
    """Anomalous rollers at every frequency, over the paper's range."""
    none = c["without_anomalous"]
    if none:
        listed = ", ".join(
            f"{z['frequency_hz']:g} Hz (rate < {z['pct_high']:.2g} % at "
            f"{100 * tol.confidence:g} % among {z['n']:,})"
            for z in none
        )
        every = Part("every frequency", "differs", f"none at {listed}")
    else:
        every = Part(
            "every frequency",
            "agrees",
            f"anomalous rollers at all {c['n_frequencies']} "
            f"frequencies, fewest at {c['fewest_hz']:g} Hz ({c['fewest_n_anomalous']}, "
            f"{c['fewest_pct']:.3f} %)",
        )
    lo, hi = c["frequency_range_hz"]
    p_lo, p_hi = c["paper_frequency_range_hz"]
    if c["covers_paper_range"]:
        span = Part("range", "agrees", f"over {lo:g}–{hi:g} Hz")
    else:
        span = Part(
            "range",
            "partly",
            f"the campaign spans {lo:g}–{hi:g} Hz, the paper {p_lo:g}–{p_hi:g} Hz",
        )
    return Verdict.of(every, span)


def elevation(c: Numbers, paper: PaperReported, tol: Tolerances, reading: str) -> Verdict:
    """More anomalous rollers (or a higher rate) at abs(el) above the threshold, and the map's
    cell ratio against the paper's fold range."""
    thr: float = c["threshold_deg"]
    lo, hi = c["paper_fold_range"]
    r = c[reading]
    if reading == "counts":
        what = (
            f"{c['n_anomalous_high']:,} anomalous at |el| > {thr:g}° against "
            f"{c['n_anomalous_low']:,} at ≤ {thr:g}° (per degree of elevation)"
        )
    else:
        what = (
            f"rate at |el| > {thr:g}° {100 * c['n_anomalous_high'] / max(c['n_high'], 1):.2f} % "
            f"against {100 * c['n_anomalous_low'] / max(c['n_low'], 1):.2f} %"
        )
    text = f"{what}: {r['ratio']:.2f}× (z = {r['z']:+.1f})"
    if r["z"] > tol.z_noise:
        increase = Part("increase", "agrees", f"{text}, higher beyond sampling noise")
    elif r["z"] < -tol.z_noise:
        increase = Part("increase", "differs", f"{text}, lower beyond sampling noise")
    else:
        increase = Part("increase", "differs", f"{text}, not higher beyond sampling noise")
    cells = r["cells"]
    kind = "anomalous counts in angle cells" if reading == "counts" else "rates in equal-area cells"
    grid = "" if cells["grid"] is None else f" ({cells['grid'][0]}×{cells['grid'][1]})"
    fold = _range_part(
        "fold",
        cells["max_over_min"],
        cells["max_over_min_interval"],
        lo,
        hi,
        f"map of {kind}{grid}, max/min",
    )
    return Verdict.of(increase, fold)


def _trend(z: float, tol: Tolerances) -> str:
    return "rises" if z > tol.z_noise else ("falls" if z < -tol.z_noise else "flat")


def speed(c: Numbers, paper: PaperReported, tol: Tolerances, reading: str) -> Verdict:
    """Rising with v0: the fastest against the slowest share of the speed range."""
    r, share = c[reading], c["share"]
    trend = _trend(r["z"], tol)
    status = "agrees" if trend == paper.speed_trend else "differs"
    return Verdict.of(
        Part(
            "trend",
            status,
            f"{trend}: the fastest {100 * share:g} % of the speeds "
            f"{_fmt(r['ratio'], '.1f')}× the slowest in {reading} (z = {r['z']:+.1f}; Spearman ρ "
            f"of {len(c['bins'])} bins {_fmt(r['spearman_binned'])})",
        )
    )


def _flat(c: Numbers, reading: str, tol: Tolerances, name: str) -> tuple[str, str]:
    p_value = c[reading]["p_value"]
    if not np.isfinite(p_value):
        return "n/a", "too few anomalous rollers for a χ² test"
    where = f"{c['n_bins']} bins of {name}"
    if p_value >= tol.alpha_flat:
        return "flat", f"{reading} flat over {where} (χ² p = {p_value:.3f} ≥ {tol.alpha_flat:g})"
    return (
        "depends",
        f"{reading} depend on {name} ({where}, χ² p = {p_value:.2g} < {tol.alpha_flat:g})",
    )


def direction(c: Numbers, paper: PaperReported, tol: Tolerances, reading: str) -> Verdict:
    """No dependence on ψ."""
    word, why = _flat(c, reading, tol, "ψ")
    status = (
        "differs" if word == "n/a" else ("agrees" if word == paper.direction_trend else "differs")
    )
    return Verdict.of(Part("flat", status, why))


def azimuth(c: Numbers, paper: PaperReported, tol: Tolerances, reading: str) -> Verdict:
    """The paper's map shows the azimuth but states nothing about it."""
    return Verdict.of(Part("azimuth", NO_STATEMENT, _flat(c, reading, tol, "the azimuth")[1]))


def relative_azimuth(c: Numbers, paper: PaperReported, tol: Tolerances, reading: str) -> Verdict:
    """Not in the paper: the moment's azimuth relative to ψ."""
    z, ratio = c["z"], c["ratio_along_vs_across"]
    if abs(z) <= tol.z_noise:
        why = f"no dependence beyond sampling noise (z = {z:+.1f})"
    else:
        why = (
            f"a dependence the paper's marginal panels cannot show: a moment within 45° of "
            f"the velocity axis {ratio:.2f}× the rate of one across it (z = {z:+.1f})"
        )
    return Verdict.of(Part("relative azimuth", NO_STATEMENT, why))


def moment(c: Numbers, paper: PaperReported, tol: Tolerances, reading: str) -> Verdict:
    """The central ``moment_mass`` of anomalous ‖m0‖ against the paper's range, end by end."""
    lo, hi = c["paper_range_pAm2"]
    a, b, f = c[reading]["low_pAm2"], c[reading]["high_pAm2"], tol.moment_factor
    if a is None:
        return Verdict.of(Part("range", "differs", "no anomalous rollers"))
    head = (
        f"{100 * c['mass']:g} % of the anomalous {'rollers' if reading == 'counts' else 'rate'} "
        f"within {a:.2f}–{b:.1f} pA m², the paper's {lo:g}–{hi:g} pA m²"
    )
    ends = []
    low_ok, high_ok = lo / f <= a <= lo * f, hi / f <= b <= hi * f
    if not low_ok:
        ends.append(f"reaches lower, to {a:.2f}" if a < lo else f"starts higher, at {a:.2f}")
    if not high_ok:
        ends.append(f"narrower: anomalies need |m0| ≲ {b:.1f}" if b < hi else f"wider: to {b:.1f}")
    status = ("differs", "partly", "agrees")[low_ok + high_ok]
    tail = f"within a factor {f:g} at both ends" if not ends else "; ".join(ends)
    return Verdict.of(Part("range", status, f"{head}: {tail}"))


#: Statement -> its rule.
RULES: dict[str, Callable[[Numbers, PaperReported, Tolerances, str], Verdict]] = {
    "overall": overall,
    "peak": peak,
    "all_frequencies": all_frequencies,
    "elevation": elevation,
    "speed": speed,
    "direction": direction,
    "azimuth": azimuth,
    "relative_azimuth": relative_azimuth,
    "moment": moment,
}


# --- the classifier against the simulation -----------------------------------------------------


def classifier_verdict(
    key: str, clf: Numbers, sim: Numbers, paper: PaperReported, tol: Tolerances
) -> Verdict:
    """Whether the classifier reproduces what the simulation shows for statement ``key``
    (rates among non-straight rollers: the classifier predicts rates)."""
    if key == "overall":
        n, prev = clf["n_held_out"], clf["pct_held_out_non_straight"] / 100
        mean_p = clf["mean_p_pct_held_out"] / 100
        z = float((mean_p - prev) / np.sqrt(prev * (1 - prev) / n)) if 0 < prev < 1 else 0.0
        status = "agrees" if abs(z) <= tol.z_noise else "differs"
        return Verdict.of(
            Part(
                "mean p",
                status,
                f"mean p {100 * mean_p:.2f} % on {n:,} held-out "
                f"rollers, simulated {100 * prev:.2f} % (z = {z:+.1f})",
            )
        )
    if key == "peak":
        g, f = clf["pd_peak_hz"], sim["rates"]["peak_hz"]
        status = "agrees" if np.isclose(g, f) else "differs"
        return Verdict.of(
            Part(
                "PD peak",
                status,
                f"partial dependence peaks at {g:g} Hz "
                f"({clf['pd_peak_pct']:.2f} %), the simulated rate at {f:g} Hz",
            )
        )
    if key == "all_frequencies":
        status = "agrees" if clf["pd_min_pct"] > 0 else "differs"
        return Verdict.of(
            Part(
                "PD > 0", status, f"PD lowest {clf['pd_min_pct']:.3f} % at {clf['pd_min_hz']:g} Hz"
            )
        )
    if key == "elevation":
        sim_up = sim["rates"]["z"] > tol.z_noise
        status = "agrees" if (clf["pd_ratio"] > 1) == sim_up else "differs"
        return Verdict.of(
            Part(
                "PD ratio",
                status,
                f"PD {_fmt(clf['pd_ratio'])}× at |el| > "
                f"{sim['threshold_deg']:g}°, {_fmt(clf['pd_ratio_vs_in_plane'])}× "
                f"against |el| < {sim['in_plane_deg']:g}°; held-out mean p "
                f"{_fmt(clf['held_out_ratio'])}×",
            )
        )
    if key == "speed":
        rises = clf["pd_ratio"] >= tol.pd_fold_rising
        status = "agrees" if rises == (_trend(sim["rates"]["z"], tol) == "rises") else "differs"
        return Verdict.of(
            Part(
                "PD trend",
                status,
                f"PD {'rises' if rises else 'does not rise'}: "
                f"{_fmt(clf['pd_ratio'], '.1f')}× from the slowest to the fastest "
                f"speeds (Spearman ρ {_fmt(clf['pd_spearman'])})",
            )
        )
    if key in ("direction", "azimuth"):
        share = clf["importance_share"]
        ignores = share <= tol.importance_flat
        name = "ψ" if key == "direction" else "the azimuth"
        sim_flat = sim["rates"]["p_value"] >= tol.alpha_flat
        status = "agrees" if ignores == sim_flat else "differs"
        return Verdict.of(
            Part(
                "importance",
                status,
                f"the classifier "
                f"{'ignores' if ignores else 'uses'} {name} (importance "
                f"{100 * share:.1f} % of the largest; PD range "
                f"{_fmt(100 * clf['pd_relative_range'], '.0f')} % of its mean)",
            )
        )
    if key == "relative_azimuth":
        return Verdict.of(
            Part(
                "held-out",
                NO_STATEMENT,
                f"held-out mean p along/across {_fmt(clf['held_out_ratio_along_vs_across'])}×",
            )
        )
    gone, end, f = clf["pd_gone_above_pAm2"], sim["rates"]["high_pAm2"], tol.moment_factor
    status = (
        "agrees"
        if gone is not None and end is not None and end / f <= gone <= end * f
        else "differs"
    )
    return Verdict.of(
        Part(
            "PD range",
            status,
            f"PD peaks at {clf['pd_peak_pAm2']:.1f} pA m², "
            f"below {100 * clf['pd_share_small']:g} % of its peak above "
            f"{_fmt(gone, '.1f')} pA m² (the simulated rate's end {_fmt(end, '.1f')})",
        )
    )
