"""Text of the anomaly stage: the terminal summary of a fit and ``paper_comparison.md`` /
``paper_comparison.json``. Pure functions of data (no computation of numbers or verdicts)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ._comparison import Comparison, across_models
from ._paper import PAPER_FILE, PaperReported
from ._settings import Tolerances

#: How the comparison's statistics are computed (printed in the report, docs/anomaly.md).
METHODS = (
    "a fraction's interval: Wilson score interval; a fraction against the paper's: pooled "
    "two-sample score test; a count share against the share of the plotted range: score test; "
    "a ratio of two fractions or counts: Katz log interval (at the confidence of the noise "
    "tolerance); flat or not: χ² (independence for rates, goodness of fit for counts) — "
    "all from mqr_discover._stats and scipy.stats"
)


def fit_summary(metrics: dict[str, Any], wall_time_s: float) -> str:
    """A few lines for the terminal: metrics, threshold, importances."""
    m = metrics
    s = m["straight"]
    lines = [
        f"anomalous vs regular: {m['n_train']} training, {m['n_test']} held-out rollers "
        f"({m['n_test_anomalous']} anomalous); {s['n_total']} straight rollers set aside",
        f"held-out ROC AUC {m['roc_auc']:.4f}  average precision {m['average_precision']:.3f}  "
        f"balanced accuracy {m['balanced_accuracy']:.3f}",
        f"threshold p >= {m['threshold']['value']:.3f} (Youden's J on out-of-bag training "
        f"predictions): precision {m['precision_at_threshold']:.2f}, "
        f"recall {m['recall_at_threshold']:.2f}",
        "permutation importance (drop of held-out "
        f"{m['permutation_importance_scoring']}, share of largest):",
    ]
    for name, imp in m["permutation_importance"].items():
        lines.append(
            f"  {name:<18} {imp['mean']:8.4f} ± {imp['std']:.4f}  ({imp['relative_to_largest']:6.1%})"
        )
    f = m["partial_dependence"].get("frequency_hz")
    if f is not None:
        lines.append(
            f"partial dependence peaks at {f['argmax']:g} Hz ({f['max_pct']:.2f} % anomalous)"
        )
    lines.append(f"trained and evaluated in {wall_time_s:.1f} s")
    return "\n".join(lines)


def comparison_summary(comparisons: Sequence[Comparison]) -> str:
    """One line per campaign: each statement's status."""
    lines = []
    for c in comparisons:
        statuses = ", ".join(
            f"{s.key} {s.status}" for s in c.statements if s.status != "no-statement"
        )
        lines.append(f"paper comparison, {c.model}: {statuses}")
    return "\n".join(lines)


def comparison_json(comparisons: Sequence[Comparison]) -> list[dict[str, Any]]:
    """``paper_comparison.json``: one entry per (campaign, statement)."""
    return [entry for c in comparisons for entry in c.to_list()]


def _fmt(x: Any, spec: str = ".2f") -> str:
    if x is None:
        return "–"
    if isinstance(x, float) and not np.isfinite(x):
        return "∞" if x > 0 else "n/a"
    return format(x, spec)


def _cell(text: str) -> str:
    """A Markdown table cell: pipes inside it (‖m0‖, the absolute elevation) are escaped."""
    return text.replace("|", r"\|")


def _row(*cells: str) -> str:
    return "| " + " | ".join(_cell(c) for c in cells) + " |"


def _sampling(c: Comparison) -> str:
    s = c.sampling
    if not s:
        return "rollers given as a file (no random design)"
    orientation = {
        "sphere": "moment direction uniform on the sphere",
        "angles": "moment azimuth and elevation uniform in angle",
    }.get(s.get("orientation", "sphere"), str(s.get("orientation")))
    magnitude = "|m0| log-uniform" if s.get("log_uniform_moment") else "|m0| uniform"
    return f"{orientation}, {magnitude}"


def _main_table(c: Comparison) -> list[str]:
    lines = [
        _row(
            "statement",
            "paper",
            f"simulation, read as {c.statements[0].reading}",
            "status",
            "classifier",
        ),
        "|---|---|---|---|---|",
    ]
    for s in c.statements:
        clf = "–" if s.classifier is None else f"{s.classifier.reason} (**{s.classifier.status}**)"
        lines.append(_row(s.label, s.paper, s.verdict.reason, f"**{s.status}**", clf))
        if s.readings_differ:
            other = "rates" if s.reading == "counts" else "counts"
            lines.append(
                _row(f"↳ read as {other}", "", s.other.reason, f"**{s.other.status}**", "")
            )
    return lines


def _frequency_table(comparisons: Sequence[Comparison], confidence: float) -> list[str]:
    freqs = [row["frequency_hz"] for row in comparisons[0]["peak"].numbers["by_frequency"]]
    lines = [
        f"Anomalous % of all rollers per frequency, with the {100 * confidence:g} % Wilson "
        "interval (and the classifier's partial dependence, %):",
        "",
        _row("model", *(f"{f:g} Hz" for f in freqs)),
        "|---|" + "---|" * len(freqs),
    ]
    for c in comparisons:
        rows = {row["frequency_hz"]: row for row in c["peak"].numbers["by_frequency"]}
        cells = [
            f"{rows[f]['pct']:.2f} ({rows[f]['pct_interval'][0]:.2f}–{rows[f]['pct_interval'][1]:.2f})"
            if f in rows
            else "–"
            for f in freqs
        ]
        lines.append(_row(c.model, *cells))
        clf = c["peak"].classifier_numbers
        if clf is not None:
            pd_pct = {r["frequency_hz"]: r["pct"] for r in clf["pd_pct_by_frequency"]}
            lines.append(_row("↳ classifier PD", *(_fmt(pd_pct.get(f)) for f in freqs)))
    return lines


def _band_table(comparisons: Sequence[Comparison]) -> list[str]:
    bands = comparisons[0]["elevation"].numbers["bands"]
    lines = [
        "Fig. 4(d) by elevation band: anomalous rollers (count) and their rate (%), with the "
        "ratio of the two polar bands to the equatorial band:",
        "",
        _row(
            "model",
            *(f"{b['low_deg']:+.0f}…{b['high_deg']:+.0f}°" for b in bands),
            "polar/equator counts",
            "polar/equator rates",
        ),
        "|---|" + "---|" * (len(bands) + 2),
    ]
    for c in comparisons:
        e = c["elevation"].numbers
        cells = [f"{b['n_anomalous']} ({_fmt(b['pct'])} %)" for b in e["bands"]]
        lines.append(
            _row(
                c.model,
                *cells,
                f"{_fmt(e['counts']['polar_over_equator'])}×",
                f"{_fmt(e['rates']['polar_over_equator'])}×",
            )
        )
    return lines


def _models_table(comparisons: Sequence[Comparison]) -> list[str]:
    lines = [
        "## The simulation of each model beside the paper",
        "",
        *(f"- {c.model}: {c.n_rollers:,} rollers; {_sampling(c)}" for c in comparisons),
        "",
        _row("statement", *(c.model for c in comparisons)),
        "|---|" + "---|" * len(comparisons),
    ]
    for s0 in comparisons[0].statements:
        cells = []
        for c in comparisons:
            s = c[s0.key]
            text = f"**{s.status}** — {s.verdict.reason}"
            if s.readings_differ:
                text += f" · read as rates: **{s.other.status}** — {s.other.reason}"
            cells.append(text)
        lines.append(_row(s0.label, *cells))
    return lines


def _across(comparisons: Sequence[Comparison]) -> list[str]:
    a = across_models(comparisons)
    lines = ["## Across the models", ""]
    if a["all_agree"]:
        lines.append(f"Every statement agrees for: {', '.join(a['all_agree'])}.")
    else:
        lines.append("No model agrees with every statement.")
    if a["all_reach"] and a["all_reach"] != a["all_agree"]:
        lines.append(f"Every statement agrees or is close for: {', '.join(a['all_reach'])}.")
    for key, reasons in a["unreached"].items():
        label = comparisons[0][key].label
        lines += ["", f"No model reaches “{label}”:"]
        lines += [f"- {model}: {reason}" for model, reason in reasons.items()]
    lines += [
        "",
        _row("statement", *(c.model for c in comparisons)),
        "|---|" + "---|" * len(comparisons),
    ]
    for key, statuses in a["statements"].items():
        lines.append(_row(comparisons[0][key].label, *statuses.values()))
    return lines


def comparison_markdown(
    comparisons: Sequence[Comparison],
    *,
    paper: PaperReported,
    tolerances: Tolerances,
    metrics: dict[str, Any] | None = None,
) -> str:
    """The text of ``paper_comparison.md``: the first campaign in full (with its classifier),
    then, if there are others, every campaign side by side and what they say together."""
    first = comparisons[0]
    if metrics is not None:
        who = (
            f"Classifier: the random forest of `model.skops`, evaluated on {metrics['n_test']:,} "
            f"held-out non-straight rollers (ROC AUC {metrics['roc_auc']:.3f}, average precision "
            f"{metrics['average_precision']:.3f}); PD = partial dependence (mean predicted rate "
            "with one feature set to each value); its rates are among non-straight rollers, "
            "and its column says whether it reproduces the simulated rates."
        )
    else:
        who = "No classifier: the simulation alone."
    lines = [
        "# Fig. 4: the paper against the simulation and the classifier",
        "",
        f"Simulation: all {first.n_rollers:,} rollers of {first.model} ({_sampling(first)}). "
        "Fig. 4 draws the number of anomalous rollers in bins of each quantity, and the paper "
        "reads its statements off those counts; so the verdicts read counts — anomalous "
        "rollers per bin of equal width in the plotted quantity, fractions of all rollers for "
        "the frequencies. Counts are rates only where the campaign drew the quantity "
        "uniformly; where the rate reading reaches another status it is shown below the row "
        f"(↳). {who} 1 pA m² = 1e-12 A m².",
        "",
        *_main_table(first),
        "",
        *_frequency_table(comparisons, tolerances.confidence),
        "",
        *_band_table(comparisons),
        "",
    ]
    if len(comparisons) > 1:
        lines += [*_models_table(comparisons), "", *_across(comparisons), ""]
    lines += [
        "Statuses: agrees | close | partly | differs | no-statement; a row's status is the worst "
        f"of its parts. Verdict tolerances: {tolerances.describe()}.",
        "",
        f"Statistics: {METHODS}.",
        "",
        f"The paper's figures (`mqr_discover/data/{PAPER_FILE}`) and where it states them:",
        "",
        *(f"- {k}: {v}" for k, v in paper.sources.items()),
        "",
    ]
    return "\n".join(lines)
