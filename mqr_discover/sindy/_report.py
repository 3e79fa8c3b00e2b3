"""Text and JSON of ``fit-sindy`` (docs/file-format.md): the summary, ``equations.txt`` and
``sindy.json``. Pure functions of a fit's data."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reference_model import PAM2_PER_AM2

from ._library import STATE, VARIABLES, parse_monomial

FloatArray = NDArray[np.float64]

UNITS = {
    "vx": "um/s",
    "vy": "um/s",
    "mx": "pAm2 (1e-12 A m^2)",
    "my": "pAm2",
    "mz": "pAm2",
    "Bx": "mT",
    "By": "mT",
    "dBx": "mT/s",
    "dBy": "mT/s",
    "t": "s",
}


def format_equations(
    feature_names: Sequence[str],
    coef: FloatArray,
    truth: FloatArray | None,
    inclusion: FloatArray,
    *,
    thresholds: Sequence[float] | None = None,
) -> str:
    """Recovered beside the claimed truth, term by term, for every equation.

    Terms that are non-zero in either matrix are listed, true terms first; ``P(in)`` is the
    term's inclusion probability over the bootstrap; the last column flags ``missed`` (true,
    not recovered) and ``spurious`` (recovered, not true). Without a truth, the recovered
    terms and their inclusion probabilities.
    """
    lines = [
        "Recovered equations"
        + (" beside the claimed truth" if truth is not None else "")
        + " (scaled units: um, s, pAm2 = 1e-12 A m^2, mT).",
        "P(in): the fraction of bootstrap resamples of the trajectories that keep the term.",
        "",
    ]
    ref = np.zeros_like(coef) if truth is None else truth
    for i, eq in enumerate(STATE):
        rows = [j for j in range(len(feature_names)) if ref[i, j] != 0]
        rows += [j for j in range(len(feature_names)) if coef[i, j] != 0 and ref[i, j] == 0]
        head = f"d{eq}/dt"
        if thresholds is not None:
            head += f"   (threshold {thresholds[i]:g})"
        lines.append(head)
        if truth is None:
            lines.append(f"  {'term':<16} {'recovered':>14}  {'P(in)':>5}")
            for j in rows:
                lines.append(
                    f"  {feature_names[j]:<16} {coef[i, j]:>+14.7g}  {inclusion[i, j]:>5.2f}"
                )
            lines.append("")
            continue
        lines.append(
            f"  {'term':<16} {'recovered':>14} {'true':>14}  {'rel. error':>10}  {'P(in)':>5}"
        )
        for j in rows:
            rec, tru = coef[i, j], truth[i, j]
            if tru == 0:
                note, err = "spurious", ""
            elif rec == 0:
                note, err = "missed", ""
            else:
                note, err = "", f"{abs(rec - tru) / abs(tru):.2e}"
            lines.append(
                f"  {feature_names[j]:<16} {rec:>+14.7g} {tru:>+14.7g}  {err:>10}  "
                f"{inclusion[i, j]:>5.2f}  {note}".rstrip()
            )
        lines.append("")
    return "\n".join(lines)


def _scores_line(m: dict[str, Any]) -> str:
    """F1 with the coefficient and rollout errors beside it (F1 alone ignores scale)."""
    text = (
        f"support F1 {m['support_f1']:.3f} (precision {m['support_precision']:.3f}, recall "
        f"{m['support_recall']:.3f}; {m['n_recovered_terms']} terms, {m['n_true_terms']} true), "
        f"coefficient error {m['coef_rel_error']:.2e}"
    )
    if m.get("rollout_rel_error") is not None:
        text += (
            f", rollout error {m['rollout_rel_error']:.2e} (mean over "
            f"{m['rollout_n_rollers']} held-out rollers, {m['rollout_duration_s']:g} s; max "
            f"{m['rollout_rel_error_max']:.2e})"
        )
    return text


def _mobility_lines(fit: Any) -> list[str]:
    est = fit.estimated
    claimed = (
        None
        if fit.claimed is None
        else {"mu_r": fit.claimed.mu_r, "mu_perp": fit.claimed.mu_perp, "mu_t": fit.claimed.mu_t}
    )
    corrected = ", noise-corrected" if est.noise_corrected else ""
    lines = [
        f"mobilities, the roller model fitted to the rates [1/(N m s)]{corrected}, 95 % bootstrap "
        f"intervals ({est.n_bootstrap} resamples of the trajectories, stretched by Student's t "
        "at the effective number of trajectories, nu):"
    ]
    for name, label in (("mu_r", "mu_r   "), ("mu_perp", "mu_perp"), ("mu_t", "mu_t   ")):
        lo, hi = est.interval[name]
        value = est.value[name]
        shown = f"{value:.4g}" if np.isfinite(value) else "diverged"
        text = f"  {label} {shown}  [{lo:.4g}, {hi:.4g}]"
        nu = est.effective_trajectories.get(name)
        if nu is not None and np.isfinite(nu):
            text += f"  nu {nu:.3g}"
        if claimed is not None:
            text += f"   claimed {claimed[name]:.4g}"
        lines.append(text)
    return lines


def _check_lines(check: dict[str, Any]) -> list[str]:
    worst = max(check["per_equation"].items(), key=lambda kv: kv[1]["excess_error"])
    eq, w = worst
    if check["consistent"]:
        return [
            "truth check: the claimed mobilities are consistent with the data (each inside "
            "its estimated 95 % interval; largest excess held-out error of the claimed model "
            f"over the data's own: {w['excess_error']:.2g} of the rates' variance, d{eq}/dt, "
            f"z = {w['z']:.2g})"
        ]
    reasons = []
    for name, m in check.get("per_mobility", {}).items():
        if m["inconsistent"]:
            lo, hi = m["interval_95"]
            reasons.append(
                f"{name} claimed {m['claimed']:.4g} but estimated {m['estimated']:.4g} "
                f"[{lo:.4g}, {hi:.4g}]"
            )
    bad = [e for e, v in check["per_equation"].items() if v["inconsistent"]]
    if bad:
        reasons.append(
            "the claimed model predicts held-out trajectories worse than the data's own model "
            f"in {', '.join('d' + e + '/dt' for e in bad)} (d{eq}/dt: excess "
            f"{w['excess_error']:.3g} of the rates' variance, z = {w['z']:.3g})"
        )
    return [
        "truth check: THE CLAIMED MOBILITIES ARE INCONSISTENT WITH THE DATA: "
        + "; ".join(reasons)
        + "; the scores below are against a claim the data reject — compare the estimated "
        "mobilities"
    ]


def summary_lines(fit: Any) -> list[str]:
    """The summary of a :class:`~mqr_discover.sindy.SindyFit`."""
    m = fit.metrics
    head = f"SINDy at noise {100 * fit.noise:g} % ({fit.differentiation}, {fit.settings.library} library)"
    lines = [head + f": {m['n_recovered_terms']} terms recovered"]
    lines += [f"warning: {w}" for w in fit.warnings]
    if fit.truth_check is not None:
        lines += _check_lines(fit.truth_check)
    if fit.truth is not None:
        lines.append("against the claimed truth: " + _scores_line(m))
        for eq, e in m["per_equation"].items():
            lines.append(
                f"  d{eq}/dt: {e['n_recovered_terms']} terms ({e['n_true_terms']} true), F1 "
                f"{e['support_f1']:.3f}, coefficient error {e['coef_rel_error']:.2e}, threshold "
                f"{fit.thresholds[eq]:g}"
            )
    else:
        why = "--truth none" if fit.truth_mode == "none" else "the manifest states no mobilities"
        lines.append(f"not scored ({why}): no truth to compare with")
        for i, eq in enumerate(STATE):
            lines.append(
                f"  d{eq}/dt: {int(np.count_nonzero(fit.coefficients[i]))} terms, threshold "
                f"{fit.thresholds[eq]:g}"
            )
    lines.append(
        f"rollout error against the data's own trajectories: mean {m['rollout_rel_error_data']:.2e}, "
        f"max {m['rollout_rel_error_data_max']:.2e} ({m['rollout_data_n_rollers']} rollers, "
        f"{m['rollout_data_duration_s']:g} s, trajectories that were fitted)"
    )
    lines += _mobility_lines(fit)
    kept = fit.coefficients != 0
    if kept.any():
        weakest = float(fit.inclusion[kept].min())
        lines.append(
            f"inclusion probability of the recovered terms: lowest {weakest:.2f}, "
            f"{int(np.sum(fit.inclusion[kept] < 0.9))} below 0.9 (equations.txt lists each)"
        )
    d = fit.diagnostics
    lines.append(
        f"library: {d['n_features']} monomials, condition number {d['condition_number']:.3g} "
        f"(columns at unit RMS); regression on {sum(d['n_parameters'].values())} parameters, "
        f"condition number {d['condition_number_regression']:.3g}"
    )
    for dep in d.get("dependent_inputs", []):
        lines.append(f"  removed, exact on these data: {dep['relation']}")
    if fit.noise_sweep is not None:
        lines.append("noise sweep:")
        cols = [
            "noise",
            "support_f1",
            "coef_rel_error",
            "rollout_rel_error",
            "rollout_rel_error_data",
            "n_terms",
        ]
        lines.append(
            fit.noise_sweep[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}")
        )
    lines.append(f"fitted in {fit.wall_time_s:.1f} s")
    return lines


def payload(fit: Any) -> dict[str, Any]:
    """The content of ``sindy.json``."""
    model = fit.model
    out: dict[str, Any] = {
        "feature_names": fit.feature_names,
        "equations": list(STATE),
        "variables": list(VARIABLES),
        "units": UNITS,
        "coefficients": {eq: fit.coefficients[i].tolist() for i, eq in enumerate(STATE)},
        "truth": None
        if fit.truth is None
        else {eq: fit.truth[i].tolist() for i, eq in enumerate(STATE)},
        "truth_source": "manifest" if fit.truth is not None else None,
        "inclusion_probability": {eq: fit.inclusion[i].tolist() for i, eq in enumerate(STATE)},
        "feature_exponents": [list(parse_monomial(n)) for n in fit.feature_names],
        "state_scale": dict(zip(STATE, model.state_scale_.tolist(), strict=True)),
        "metrics": fit.metrics,
        "estimated_parameters": fit.estimated.to_dict(),
        "truth_check": fit.truth_check,
        "warnings": list(fit.warnings),
        "diagnostics": fit.diagnostics,
        "selection": {
            "rule": fit.settings.selection,
            "thresholds": list(fit.settings.thresholds),
            "selected_threshold": fit.thresholds,
            "cv_mse": {eq: model.cv_mse_[:, i].tolist() for i, eq in enumerate(STATE)},
            "cv_se": {eq: model.cv_se_[:, i].tolist() for i, eq in enumerate(STATE)},
            "n_terms_on_path": {
                eq: model.path_n_terms_[:, i].tolist() for i, eq in enumerate(STATE)
            },
        },
        "rollout": _rollout_payload(fit),
        "settings": {
            **fit.settings.to_dict(),
            "truth": fit.truth_mode,
            "noise": fit.noise,
            "seed": fit.seed,
            "data": fit.data,
            "differentiation_used": model.differentiation_,
            "weak_window": None
            if model.window_ is None
            else {
                "half_width_s": model.window_.half_width_s,
                "samples_per_window": model.window_.samples_per_window,
                "shortened": model.window_.shortened,
            },
            "noise_estimate": dict(zip(STATE, model.noise_estimate_.tolist(), strict=True)),
            "n_samples": model.n_samples_,
            "n_trajectories": model.n_trajectories_,
        },
        "noise_sweep": None if fit.noise_sweep is None else fit.noise_sweep.to_dict("records"),
        "wall_time_s": round(fit.wall_time_s, 2),
    }
    return out


def _rollout_payload(fit: Any) -> dict[str, Any]:
    r = fit.data_rollouts
    out: dict[str, Any] = {
        "data": [
            {"roller_id": rid, "rel_error": float(e)}
            for rid, e in zip(r.roller_ids, r.errors, strict=True)
        ],
        "error_definition": "||(X - X_ref)/s||_F / ||X_ref/s||_F over the window, s the "
        "training std of each state variable; the means over rollers are in metrics",
        "held_out": None,
    }
    held = fit.held_out
    if held is not None and fit.rollout is not None:
        out["held_out"] = [
            {
                "frequency_hz": float(held.initial.frequency_hz[k]),
                "field_mT": float(held.initial.field_mT[k]),
                "v0_um_s": float(held.initial.v0_um_s[k]),
                "m0_pAm2": (held.initial.m0_Am2[k] * PAM2_PER_AM2).tolist(),
                "rel_error": float(fit.rollout[k]),
            }
            for k in range(len(held.initial))
        ]
    return out
