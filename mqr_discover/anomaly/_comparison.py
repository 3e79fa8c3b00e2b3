"""The paper's Fig. 4 statements against a campaign (and its classifier), as data.

:func:`compare` measures every statement (:mod:`._numbers`) and decides its verdict
(:mod:`._verdicts`) on the reading the paper's words support: Fig. 4's caption and text say
that every panel shows the **number** of anomalous trajectories ("the distribution of
anomalous cases"), so verdicts read counts in equal bins of the plotted quantity; the rate
reading is kept beside it, and the report shows it wherever its status differs.
:func:`across_models` sets several campaigns' verdicts side by side.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import pandas as pd

from ._eval import PartialDependence
from ._numbers import STATEMENT_KEYS, Numbers, classifier_numbers, simulation_numbers
from ._paper import PaperReported, load_paper_reported
from ._settings import TOLERANCES, Tolerances
from ._verdicts import NO_STATEMENT, READINGS, RULES, Verdict, classifier_verdict

#: Row label of each statement.
STATEMENTS = {
    "overall": "overall anomalous fraction",
    "peak": "peak frequency and its rate",
    "all_frequencies": "anomalies at all frequencies",
    "elevation": "|elevation| > 45° likelier, 5–20-fold",
    "speed": "rises with speed",
    "direction": "independent of velocity direction ψ",
    "azimuth": "(map) the moment's azimuth",
    "relative_azimuth": "(not in the paper) azimuth relative to ψ",
    "moment": "moment-magnitude range",
}
#: The reading the verdicts use: what Fig. 4 draws.
VERDICT_READING = "counts"


def paper_texts(p: PaperReported) -> dict[str, str]:
    """What the paper says, statement by statement, from its reported figures."""
    lo_f, hi_f = p.frequency_range_hz
    lo_m, hi_m = p.moment_range_pAm2
    return {
        "overall": f"{p.n_anomalous:,} anomalous of {p.n_simulated:,} simulated "
        f"({100 * p.n_anomalous / p.n_simulated:.1f} %)",
        "peak": f"peak at {p.peak_frequency_hz:g} Hz, ≈ {p.peak_n_anomalous:,} of "
        f"{p.peak_n_simulated:,} (≈ {100 * p.peak_n_anomalous / p.peak_n_simulated:.0f} %)",
        "all_frequencies": f"anomalous motion at every frequency, {lo_f:g}–{hi_f:g} Hz",
        "elevation": f"likelihood increased for |elevation| between {p.elevation_threshold_deg:g}° "
        f"and 90°, {p.elevation_fold_range[0]:g}–{p.elevation_fold_range[1]:g}-fold depending "
        "on the orientation (the Fig. 4(d) map)",
        "speed": f"likelihood {p.speed_trend} with the initial speed",
        "direction": f"{p.direction_trend} in the initial velocity direction ψ",
        "azimuth": "the Fig. 4(d) map shows it; no statement",
        "relative_azimuth": "–",
        "moment": f"most likely for |m0| in {lo_m:g}–{hi_m:g} pA m²",
    }


@dataclass(frozen=True)
class ClassifierOutputs:
    """What the classifier contributes: its held-out rows (with ``p_anomalous``), partial
    dependence and ``metrics.json``."""

    held_out: pd.DataFrame
    partial_dependence: PartialDependence
    metrics: dict[str, Any]


@dataclass(frozen=True)
class StatementResult:
    """One statement measured on one campaign.

    Attributes
    ----------
    key, label, paper, source : str
        Its key (``STATEMENTS``), row label, what the paper says and where.
    reading : str
        The reading of ``verdict`` (``counts``).
    verdict : Verdict
        On that reading.
    other : Verdict
        On the other reading (``rates``).
    numbers : dict
        The simulation's numbers, both readings.
    classifier : Verdict or None
        Whether the classifier reproduces the simulation (rates), if there is one.
    classifier_numbers : dict or None
    """

    key: str
    label: str
    paper: str
    source: str
    reading: str
    verdict: Verdict
    other: Verdict
    numbers: Numbers
    classifier: Verdict | None = None
    classifier_numbers: Numbers | None = None

    @property
    def status(self) -> str:
        """The verdict's status."""
        return self.verdict.status

    @property
    def readings_differ(self) -> bool:
        """Whether the two readings reach different statuses."""
        return self.verdict.status != self.other.status

    def to_dict(self, model: str) -> dict[str, Any]:
        """One entry of ``paper_comparison.json``."""
        other = READINGS[1 - READINGS.index(self.reading)]
        return {
            "model": model,
            "statement": self.key,
            "label": self.label,
            "paper": self.paper,
            "status": self.verdict.status,
            "reason": self.verdict.reason,
            "reading": self.reading,
            "parts": [p.to_dict() for p in self.verdict.parts],
            "other_reading": {"reading": other, **self.other.to_dict()},
            "readings_differ": self.readings_differ,
            "classifier": None
            if self.classifier is None
            else {**self.classifier.to_dict(), "numbers": self.classifier_numbers},
            "numbers": self.numbers,
            "source": self.source,
        }


@dataclass(frozen=True)
class Comparison:
    """Every statement of Fig. 4 measured on one campaign.

    Attributes
    ----------
    model : str
        The campaign's name in the report (its mobilities and sampling).
    sampling : dict
        How the campaign drew its rollers: ``orientation`` and ``log_uniform_moment`` (None
        for rollers given as a file).
    n_rollers : int
    statements : tuple of StatementResult
        In the order of ``STATEMENTS``.
    """

    model: str
    sampling: dict[str, Any]
    n_rollers: int
    statements: tuple[StatementResult, ...]

    def __getitem__(self, key: str) -> StatementResult:
        for s in self.statements:
            if s.key == key:
                return s
        raise KeyError(key)

    def to_list(self) -> list[dict[str, Any]]:
        """The entries of ``paper_comparison.json`` for this campaign."""
        return [
            {**s.to_dict(self.model), "sampling": self.sampling, "n_rollers": self.n_rollers}
            for s in self.statements
        ]


def compare(
    rollers: pd.DataFrame,
    classifier: ClassifierOutputs | None = None,
    *,
    name: str = "this campaign",
    sampling: dict[str, Any] | None = None,
    paper: PaperReported | None = None,
    tolerances: Tolerances = TOLERANCES,
) -> Comparison:
    """Measure every Fig. 4 statement on a campaign and decide its verdicts.

    Parameters
    ----------
    rollers : DataFrame
        The campaign's ``rollers.parquet`` rows (``label``, ``frequency_hz``, ``m0_norm_Am2``,
        ``m0_elevation_deg``, ``m0_azimuth_deg``, ``v0_um_s``, ``psi_deg``).
    classifier : ClassifierOutputs, optional
        Without it the comparison is of the simulation alone.
    name : str
        The campaign's name in the report.
    sampling : dict, optional
        How the campaign drew its rollers (recorded, not used by the numbers).
    paper : PaperReported, optional
        Default: :func:`load_paper_reported`.
    tolerances : Tolerances
        The verdict rules.

    Returns
    -------
    Comparison
    """
    paper = paper or load_paper_reported()
    sim = simulation_numbers(rollers, paper, tolerances)
    clf: dict[str, Numbers] = {}
    if classifier is not None:
        clf = classifier_numbers(
            classifier.held_out,
            classifier.partial_dependence,
            classifier.metrics,
            paper,
            tolerances,
        )
    texts = paper_texts(paper)
    other = READINGS[1 - READINGS.index(VERDICT_READING)]
    results = []
    for key in STATEMENT_KEYS:
        rule = RULES[key]
        results.append(
            StatementResult(
                key=key,
                label=STATEMENTS[key],
                paper=texts[key],
                source=paper.sources.get(key, ""),
                reading=VERDICT_READING,
                verdict=rule(sim[key], paper, tolerances, VERDICT_READING),
                other=rule(sim[key], paper, tolerances, other),
                numbers=sim[key],
                classifier=classifier_verdict(key, clf[key], sim[key], paper, tolerances)
                if clf
                else None,
                classifier_numbers=clf.get(key),
            )
        )
    return Comparison(name, dict(sampling or {}), len(rollers), tuple(results))


def across_models(comparisons: Sequence[Comparison]) -> dict[str, Any]:
    """Which campaign agrees with which statement, and which statement none reaches.

    A campaign *reaches* a statement when its status is ``agrees`` or ``close``.

    Returns
    -------
    dict
        ``statements``: key -> {model: status}; ``all_agree``: models that agree with every
        statement; ``all_reach``: models that reach every statement; ``unreached``: keys of
        statements no model reaches, each with every model's reason.
    """
    keys = [s.key for s in comparisons[0].statements if s.status != NO_STATEMENT]
    table = {k: {c.model: c[k].status for c in comparisons} for k in keys}
    reach = ("agrees", "close")
    return {
        "statements": table,
        "all_agree": [c.model for c in comparisons if all(c[k].status == "agrees" for k in keys)],
        "all_reach": [c.model for c in comparisons if all(c[k].status in reach for k in keys)],
        "unreached": {
            k: {c.model: c[k].verdict.reason for c in comparisons}
            for k in keys
            if not any(c[k].status in reach for c in comparisons)
        },
    }
