"""``explain.md``, ``explain.json`` and the terminal summary: pure functions of an
:class:`~mqr_discover.explanation.ExplainResult`; every sentence's wording follows from the numbers
through the tolerances of :class:`~mqr_discover.explanation.ExplainSettings`."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any, Protocol

import numpy as np
import pandas as pd

from ..features import mobility_symbol
from ._collapse import Collapse
from ._groups import MobilityChoice
from ._rule import GroupRule
from ._settings import ExplainSettings
from ._threshold import OnsetThreshold


class ExplainData(Protocol):
    """What the rendering reads of :class:`~mqr_discover.explanation.ExplainResult` (defined here
    as a protocol so that the rendering does not import the result that calls it)."""

    @property
    def dataset_names(self) -> tuple[str, ...]: ...
    @property
    def mobility(self) -> MobilityChoice: ...
    @property
    def pi_omega_mobility(self) -> str: ...
    @property
    def collapse(self) -> Collapse: ...
    @property
    def threshold(self) -> OnsetThreshold: ...
    @property
    def below(self) -> pd.DataFrame: ...
    @property
    def rule(self) -> GroupRule: ...
    @property
    def scores(self) -> pd.DataFrame: ...
    @property
    def train_field_mT(self) -> float: ...
    @property
    def settings(self) -> ExplainSettings: ...
    @property
    def seed(self) -> int: ...


def _cmp(a: float, b: float, tol: float, what: str = "") -> str:
    """'higher than' / 'lower than' / 'within tolerance of' for a - b."""
    d = a - b
    if abs(d) <= tol:
        return f"agrees (|Δ| = {abs(d):.4f} ≤ {tol:g}) with{what}"
    return f"is {'higher' if d > 0 else 'lower'} by {abs(d):.4f} than{what}"


def _score(r: ExplainData, model: str, evaluation: str) -> pd.Series:
    s = r.scores
    return s[(s["model"] == model) & (s["evaluation"] == evaluation)].iloc[0]


def _mobility(r: ExplainData) -> list[str]:
    m, z = r.mobility, r.settings.collapse_z
    values = ", ".join(
        f"{mobility_symbol(c)} {s.dispersion:.2f}"
        for c, s in zip(m.candidates, m.spreads, strict=True)
    )
    how = (
        "Campaigns are compared cell by cell of a grid over (Π_ω, Π_v, sin² elevation) "
        "(dispersion χ²/dof, about 1 if the rate depends on the groups alone)."
    )
    if not m.distinguishable:
        return [
            f"{how} All datasets have the same ratios of the three mobilities, so they cannot "
            f"tell which mobility belongs in Π_ω (dispersions {values} differ only by binning). "
            f"Π_ω uses {mobility_symbol(r.pi_omega_mobility)}, the candidate that collapsed best on campaigns with "
            "unequal mobilities (`bench/explain.py` measures it)."
        ]
    verdict = (
        "confirm this choice"
        if m.best == r.pi_omega_mobility
        else f"do not confirm it: {mobility_symbol(m.best)} collapses the campaigns better here"
    )
    best = m.spreads[m.candidates.index(m.best)]
    pv = m.plain_pi_v
    pv_word = (
        "collapses the campaigns better"
        if best.dof and pv.dispersion > best.dispersion * (1 + z * np.sqrt(2 / best.dof))
        else "does not collapse the campaigns measurably better"
    )
    consistent = "within" if best.consistent(z) else "beyond"
    return [
        f"{how} The datasets' mobility ratios differ, so the candidates give different groups. "
        f"Dispersion between datasets with each candidate in Π_ω: {values}; the smallest is "
        f"{mobility_symbol(m.best)}, {consistent} binomial noise (tolerance z = {z:g}). Π_ω uses "
        f"{mobility_symbol(r.pi_omega_mobility)}; these datasets {verdict}.",
        "",
        f"Π_v with the mobility ratio (μ_r v0 / (μ_t a ω), the rolling rate over ω) "
        f"{pv_word} than v0 / (a ω): dispersion {best.dispersion:.2f} against {pv.dispersion:.2f}.",
    ]


def _collapse(r: ExplainData) -> list[str]:
    c, z = r.collapse, r.settings.collapse_z
    s, sm, sf = c.spread, c.spread_moment, c.spread_fields
    lines = []
    for label, sp in (("(field, frequency) blocks", s), ("fields (frequencies pooled)", sf)):
        if sp.dof == 0:
            lines.append(f"Too few rollers per bin to compare the {label}.")
            continue
        tol = 1 + z * np.sqrt(2 / sp.dof)
        verdict = (
            "collapse within binomial noise"
            if sp.consistent(z)
            else "do not collapse within binomial noise"
        )
        lines.append(
            f"Rate against Π_ω, {label}: the curves {verdict} (dispersion χ²/dof = "
            f"{sp.dispersion:.2f} over {sp.n_bins_used} bins, dof {sp.dof}; collapse tolerance "
            f"{tol:.2f} = 1 + {z:g}·√(2/dof)); the rate's between-curve spread beyond noise is "
            f"{100 * sp.excess_relative_sd:.0f} % of the pooled rate."
        )
    for label, sp in (("blocks", c.joint), ("fields", c.joint_fields)):
        if sp.dof:
            tol = 1 + z * np.sqrt(2 / sp.dof)
            word = "within" if sp.consistent(z) else "beyond"
            grid = " × ".join(str(b) for b in r.settings.joint_bins)
            lines.append(
                f"Against all three groups at once (a {grid} grid over Π_ω, Π_v, sin² el), the "
                f"{label} differ {word} binomial noise: dispersion {sp.dispersion:.2f} (dof "
                f"{sp.dof}, tolerance {tol:.2f}); spread beyond noise "
                f"{100 * sp.excess_relative_sd:.0f} % of the rate."
            )
    if s.dof and sm.dof:
        fold = sm.dispersion / s.dispersion
        better = "reduces" if fold > 1 + z * np.sqrt(2 / s.dof) else "does not reduce"
        lines.append(
            f"Against |m0| alone the block dispersion is {sm.dispersion:.2f}: scaling by the "
            f"field and frequency into Π_ω {better} the spread (factor {fold:.2f})."
        )
    return lines


def _threshold(r: ExplainData) -> list[str]:
    t = r.threshold
    lines = [
        f"Π_ω* = {t.value:.3g} (the smallest Π_ω of the {t.n_anomalous} anomalous rollers of the "
        f"training split; {100 * t.confidence:g} % bootstrap interval [{t.low:.3g}, {t.high:.3g}], "
        f"{t.n_boot} resamples). Below it lie {t.n_below} of the split's {t.n_rollers} "
        f"non-straight rollers ({100 * t.n_below / t.n_rollers:.1f} %), none anomalous.",
    ]
    for _, b in r.below.iterrows():
        frac = b["n_anomalous_below"] / b["n_anomalous"] if b["n_anomalous"] else np.nan
        lines.append(
            f"- {b['evaluation']}: {b['n_anomalous_below']} of {b['n_anomalous']} anomalous rollers "
            f"({100 * frac:.2f} %) have Π_ω < Π_ω*; {b['n_below']} of {b['n']} rollers lie below it."
        )
    return lines


def _rule(r: ExplainData) -> list[str]:
    held = r.scores["evaluation"].iloc[0]
    rule = _score(r, "rule (groups)", held)
    forest = _score(r, "forest (groups)", held)
    ratio = rule["roc_auc"] / forest["roc_auc"]
    target = r.settings.rule_auc_ratio
    verdict = "reaches" if ratio >= target else "falls short of"
    return [
        f"A tree with {r.rule.n_conditions_} condition(s) (depth {r.rule.tree_.get_depth()}) on the "
        "groups, each leaf scored by its training rate:",
        "",
        "```",
        r.rule.formula(),
        "```",
        "",
        f"Held-out ROC AUC {rule['roc_auc']:.4f}, average precision {rule['average_precision']:.3f}; "
        f"the forest on the groups: {forest['roc_auc']:.4f} / {forest['average_precision']:.3f}. "
        f"The rule's AUC is {ratio:.3f} × the forest's, which {verdict} the target {target:g} ×.",
    ]


def _table(r: ExplainData) -> list[str]:
    s = r.scores
    models = list(dict.fromkeys(s["model"]))
    head = (
        "| evaluation | B0 [mT] | n (anomalous) | "
        + " | ".join(f"{m} AUC / AP" for m in models)
        + " |"
    )
    lines = [head, "|" + "---|" * (3 + len(models))]
    for ev, part in s.groupby("evaluation", sort=False):
        first = part.iloc[0]
        cells = [
            f"{row['roc_auc']:.4f} / {row['average_precision']:.3f}"
            for _, row in part.set_index("model").loc[models].reset_index().iterrows()
        ]
        lines.append(
            f"| {ev} | {first['field_mT']:g} | {first['n']} ({first['n_anomalous']}) | "
            + " | ".join(cells)
            + " |"
        )
    return lines


def _transfer(r: ExplainData) -> list[str]:
    st, tol = r.settings, r.settings.auc_tolerance
    lines = []
    for ev in list(dict.fromkeys(r.scores["evaluation"]))[1:]:
        g, raw = _score(r, "forest (groups)", ev), _score(r, "forest (raw)", ev)
        ok = g["roc_auc"] >= st.transfer_auc and g["average_precision"] >= st.transfer_ap
        lines.append(
            f"- {ev}: the groups forest {'reaches' if ok else 'does not reach'} the transfer "
            f"targets (AUC ≥ {st.transfer_auc:g} and AP ≥ {st.transfer_ap:g}) with "
            f"{g['roc_auc']:.4f} / {g['average_precision']:.3f}; its AUC "
            f"{_cmp(g['roc_auc'], raw['roc_auc'], tol, ' the raw forest')}'s "
            f"{raw['roc_auc']:.4f} (AP {raw['average_precision']:.3f})."
        )
    return lines


def _boosting(r: ExplainData) -> list[str]:
    tol = r.settings.auc_tolerance
    lines = []
    for feats in ("raw", "groups"):
        f = r.scores[r.scores["model"] == f"forest ({feats})"]
        b = r.scores[r.scores["model"] == f"boosting ({feats})"]
        d_auc = float(np.nanmean(b["roc_auc"].to_numpy() - f["roc_auc"].to_numpy()))
        d_ap = float(
            np.nanmean(b["average_precision"].to_numpy() - f["average_precision"].to_numpy())
        )
        lines.append(
            f"- {feats} features, mean over the {len(f)} evaluation set(s): gradient boosting's AUC "
            f"{_cmp(d_auc, 0.0, tol, ' the forest')}, its AP {_cmp(d_ap, 0.0, tol, ' the forest')}; "
            f"fit {b['fit_s'].iloc[0]:.1f} s against the forest's {f['fit_s'].iloc[0]:.1f} s."
        )
    return lines


def report_markdown(r: ExplainData) -> str:
    """The text of ``explain.md``."""
    parts = [
        "# Why rollers go against the field",
        "",
        f"Datasets: {', '.join(r.dataset_names)}. Models trained on {r.dataset_names[0]} at "
        f"{r.train_field_mT:g} mT (seed {r.seed}). Groups: Π_ω = ω / "
        f"({mobility_symbol(r.pi_omega_mobility)} |m0| B0), Π_v = μ_r v0 / (μ_t a ω) (the rolling "
        "rate over ω; v0 / (a ω) for equal mobilities) and sin²(elevation), each from its "
        "dataset's parameters. Rates are among non-straight rollers.",
        "",
        "## Which mobility belongs in Π_ω",
        "",
        *_mobility(r),
        "",
        "## Collapse (collapse.png)",
        "",
        *_collapse(r),
        "",
        "## Onset Π_ω*",
        "",
        *_threshold(r),
        "",
        "## A short rule",
        "",
        *_rule(r),
        "",
        "## Transfer to other fields",
        "",
        *_table(r),
        "",
        *_transfer(r),
        "",
        "## Gradient boosting against the random forest",
        "",
        *_boosting(r),
        "",
        f"Tolerances: collapse z = {r.settings.collapse_z:g}, AUC/AP agreement "
        f"{r.settings.auc_tolerance:g}, rule target {r.settings.rule_auc_ratio:g} × the forest's AUC, "
        f"transfer targets AUC {r.settings.transfer_auc:g} and AP {r.settings.transfer_ap:g}.",
        "",
    ]
    return "\n".join(parts)


def _spread(s: Any) -> dict[str, Any]:
    return asdict(s)


def report_dict(r: ExplainData) -> dict[str, Any]:
    """The content of ``explain.json`` (the same numbers, machine-readable; written with
    :func:`mqr_discover._io.write_json`, so non-finite numbers become null)."""
    m = r.mobility
    doc = {
        "datasets": list(r.dataset_names),
        "train_field_mT": r.train_field_mT,
        "seed": r.seed,
        "pi_omega_mobility": r.pi_omega_mobility,
        "mobility_candidates": {
            c: _spread(s) for c, s in zip(m.candidates, m.spreads, strict=True)
        },
        "mobility_best": m.best,
        "mobility_distinguishable": m.distinguishable,
        "collapse": {
            "blocks": _spread(r.collapse.spread),
            "fields": _spread(r.collapse.spread_fields),
            "against_moment": _spread(r.collapse.spread_moment),
            "joint_blocks": _spread(r.collapse.joint),
            "joint_fields": _spread(r.collapse.joint_fields),
        },
        "threshold": asdict(r.threshold),
        "below_threshold": r.below.to_dict(orient="records"),
        "rule": {
            "formula": r.rule.formula(),
            "n_conditions": r.rule.n_conditions_,
            "depth": int(r.rule.tree_.get_depth()),
        },
        "scores": r.scores.to_dict(orient="records"),
        "settings": asdict(r.settings),
    }
    return doc


def summary_text(r: ExplainData) -> str:
    """A few lines for the terminal."""
    t = r.threshold
    held = r.scores["evaluation"].iloc[0]
    lines = [
        f"Π_ω* = {t.value:.3g}  [{t.low:.3g}, {t.high:.3g}] ({100 * t.confidence:g} % bootstrap)",
        f"collapse dispersion (blocks) {r.collapse.spread.dispersion:.2f} against Π_ω, "
        f"{r.collapse.spread_moment.dispersion:.2f} against |m0|, "
        f"{r.collapse.joint.dispersion:.2f} against the three groups "
        f"(fields: {r.collapse.joint_fields.dispersion:.2f})",
        f"rule ({r.rule.n_conditions_} conditions): held-out AUC "
        f"{_score(r, 'rule (groups)', held)['roc_auc']:.4f}",
    ]
    for ev in dict.fromkeys(r.scores["evaluation"]):
        g, raw = _score(r, "forest (groups)", ev), _score(r, "forest (raw)", ev)
        lines.append(
            f"{ev}: forest groups AUC {g['roc_auc']:.4f} AP {g['average_precision']:.3f} | "
            f"raw AUC {raw['roc_auc']:.4f} AP {raw['average_precision']:.3f}"
        )
    return "\n".join(lines)
