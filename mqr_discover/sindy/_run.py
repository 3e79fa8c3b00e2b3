"""``mqr-discover fit-sindy``: recover the MQR equations from trajectories, estimate the
mobilities, check a claimed truth and score against it.

The pipeline (docs/sindy.md): the trajectories, checked (:mod:`._checks`) and in scaled units
→ optional Gaussian noise on the states → :class:`~mqr_discover.sindy.MQRSindy` (weak form,
rotation-covariant candidates, STLSQ with the threshold chosen by cross-validation over
trajectories, a bootstrap over trajectories) → the mobilities (the roller model fitted to the
rates) → with a claimed truth, its check and the scores against it, and rollouts on held-out
rollers of the reference simulator; always, rollouts against the data's own trajectories.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import InputError, RollerParameters

from .._dataset import Dataset
from ._data import SindyData, add_noise, load_data
from ._estimate import (
    Estimate,
    check_claim,
    estimate_mobilities,
)
from ._library import STATE
from ._metrics import coef_rel_error, per_equation_errors, support_scores
from ._model import MQRSindy, measurable_noise
from ._refine import model_terms, refine_support
from ._result import SindyFit
from ._rollout import (
    DataRollouts,
    HeldOut,
    data_rollouts,
    diverged_note,
    held_out_rollers,
    rollout_errors,
)
from ._rows import estimate_noise
from ._settings import FitOptions, SindySettings, Truth, check_noise
from ._truth import true_equations

FloatArray = NDArray[np.float64]

_DEFAULT = FitOptions()

#: Fewest samples per period of the fastest field before a warning: the weak-form integrals
#: of terms turning at twice the field's frequency are then coarse quadratures.
MIN_SAMPLES_PER_PERIOD = 8


def truth_matrix(
    truth: dict[str, dict[str, float]], feature_names: list[str]
) -> tuple[list[str], FloatArray]:
    """The truth aligned with the features; true terms outside the library are appended."""
    names = list(feature_names)
    for eq in STATE:
        for term in truth[eq]:
            if term not in names:
                names.append(term)
    mat = np.zeros((len(STATE), len(names)))
    for i, eq in enumerate(STATE):
        for term, c in truth[eq].items():
            mat[i, names.index(term)] = c
    return names, mat


@dataclass(frozen=True, eq=False)
class _Fit:
    noise: float
    model: MQRSindy
    estimate: Estimate
    names: list[str]
    coef: FloatArray
    truth: FloatArray | None
    metrics: dict[str, Any]
    predictions: FloatArray | None
    rollout: FloatArray | None
    data_rollouts: DataRollouts


def _fit_and_score(
    data: SindyData,
    claimed: RollerParameters | None,
    held: HeldOut | None,
    settings: SindySettings,
    noise: float,
    seeds: Sequence[np.random.SeedSequence],
) -> _Fit:
    noise_seed, cv_seed, roll_seed = seeds
    zn = add_noise(data.z, noise, np.random.default_rng(noise_seed))
    model = MQRSindy(settings, random_state=cv_seed).fit(zn, data.t, data_noise(data, noise))
    estimate = estimate_mobilities(model, data.radius_m, rtol=settings.interval_rtol)
    if settings.refine_support:  # the estimate, fitted to the rates, stands: not the support's
        model = refine_support(model, estimate, settings)
    n_feat = len(model.feature_names_)
    mine = data_rollouts(model, data, np.random.default_rng(roll_seed))
    metrics: dict[str, Any] = {
        "n_recovered_terms": int(np.count_nonzero(model.coef_)),
        "rollout_rel_error_data": float(np.mean(mine.errors)),
        "rollout_rel_error_data_max": float(np.max(mine.errors)),
        "rollout_data_n_rollers": len(mine.errors),
        "rollout_data_duration_s": mine.duration_s,
    }
    if claimed is None:
        coef = model.coef_.copy()
        names = list(model.feature_names_)
        return _Fit(noise, model, estimate, names, coef, None, metrics, None, None, mine)
    names, truth = truth_matrix(true_equations(claimed), model.feature_names_)
    coef = np.zeros_like(truth)
    coef[:, :n_feat] = model.coef_
    errors, preds = rollout_errors(model, held) if held is not None else (None, None)
    metrics.update(support_scores(coef, truth))
    metrics.update(
        coef_rel_error=coef_rel_error(coef, truth),
        per_equation=per_equation_errors(coef, truth, STATE),
        true_terms_outside_library=names[n_feat:],
    )
    if errors is not None and held is not None:
        metrics.update(
            rollout_rel_error=float(np.mean(errors)),
            rollout_rel_error_median=float(np.median(errors)),
            rollout_rel_error_max=float(np.max(errors)),
            rollout_duration_s=float(held.t_s[-1]),
            rollout_n_rollers=len(errors),
        )
    return _Fit(noise, model, estimate, names, coef, truth, metrics, preds, errors, mine)


def data_noise(data: SindyData, added: float) -> FloatArray:
    """The noise of ``vx vy mx my mz`` [µm/s, pAm2] in the data as fitted: the data's own,
    where the sampling lets it be measured (``mqr_discover.sindy._model.measurable_noise``),
    and the noise ``fit-sindy`` adds, ``added`` times each variable's standard deviation."""
    states = [zi[:, : len(STATE)] for zi in data.z]
    std = np.concatenate(states).std(axis=0)
    own = measurable_noise(data.z, data.t, estimate_noise(states) * std)
    return np.sqrt(own**2 + (added * std) ** 2)


def _check_options(noise_sweep: Sequence[float] | None) -> None:
    if noise_sweep is not None:
        if len(noise_sweep) == 0:
            raise InputError("--noise-sweep is empty")
        for value in noise_sweep:
            check_noise(value, "--noise-sweep values")


def fit_sindy(
    data: Dataset | str | os.PathLike[str],
    *,
    noise: float = _DEFAULT.noise,
    noise_sweep: Sequence[float] | None = None,
    seed: int = _DEFAULT.seed,
    truth: Truth = _DEFAULT.truth,
    settings: SindySettings | None = None,
) -> SindyFit:
    """Recover the five MQR equations from a dataset's trajectories, estimate the mobilities,
    and check and score against the truth the manifest claims.

    Parameters
    ----------
    data : Dataset or path
        A dataset with trajectories (``mqr-discover generate --preset sindy``, or data in the
        same format from elsewhere: docs/file-format.md), in memory or its directory.
    noise : float
        Gaussian noise added to the states before fitting, as a fraction of each state
        variable's standard deviation.
    noise_sweep : sequence of float, optional
        Also fit (and score) at each of these noise fractions.
    seed : int
        Seeds the noise, the test-function windows, the cross-validation folds, the
        bootstrap and the held-out rollers.
    truth : {"manifest", "none"}
        ``manifest``: the mobilities the manifest states are a claim, checked against the
        data (``truth_check``) and scored against; a manifest whose mobilities are ``null``
        states none. ``none``: fit without scoring.
    settings : SindySettings, optional

    Returns
    -------
    SindyFit
        ``save(dir)`` writes ``sindy.json``, ``equations.txt`` and the figures.

    Raises
    ------
    InputError
        Bad options, or a dataset that is missing, has no trajectories, holds positions
        only, or fails a consistency check (one line naming the roller and the column).
    """
    start = time.perf_counter()
    options = FitOptions(truth=truth, noise=noise, seed=int(seed))
    _check_options(noise_sweep)
    settings = settings or SindySettings()
    d = load_data(data)
    claimed = d.claimed if options.truth == "manifest" else None
    noise_seed, cv_seed, held_seed, roll_seed = np.random.SeedSequence(options.seed).spawn(4)
    held = None
    if claimed is not None:
        ds = d.dataset
        rollers = ds.rollers[ds.rollers["roller_id"].isin(d.roller_ids)]
        held_int = int(np.random.default_rng(held_seed).integers(2**31, 2**32))
        held = held_out_rollers(ds, rollers, held_int, claimed)
    seeds = (noise_seed, cv_seed, roll_seed)
    fit = _fit_and_score(d, claimed, held, settings, options.noise, seeds)
    model = fit.model
    estimate = fit.estimate
    check = check_claim(model, claimed, estimate, settings) if claimed is not None else None
    if fit.truth is not None and held is not None and not fit.metrics["true_terms_outside_library"]:
        # The error floor: the claimed equations integrated the same way (scoring only).
        floor_errors, _ = rollout_errors(model, held, fit.truth[:, : len(model.feature_names_)])
        fit.metrics["rollout_rel_error_true_model"] = float(np.mean(floor_errors))
    sweep = None
    if noise_sweep is not None:
        rows = []
        for v in noise_sweep:
            s = _fit_and_score(d, claimed, held, settings, float(v), seeds)
            rows.append(_sweep_row(s))
        sweep = pd.DataFrame(rows)
    inclusion = np.zeros((len(STATE), len(fit.names)))
    inclusion[:, : len(model.feature_names_)] = model.inclusion_probability_
    return SindyFit(
        model=model,
        feature_names=fit.names,
        coefficients=fit.coef,
        truth=fit.truth,
        inclusion=inclusion,
        metrics=fit.metrics,
        thresholds={eq: float(model.threshold_[i]) for i, eq in enumerate(STATE)},
        differentiation=model.differentiation_,
        noise=options.noise,
        noise_sweep=sweep,
        wall_time_s=time.perf_counter() - start,
        diagnostics=model.diagnostics_,
        held_out=held,
        predictions=fit.predictions,
        rollout=fit.rollout,
        data_rollouts=fit.data_rollouts,
        estimated=estimate,
        truth_check=check,
        truth_mode=options.truth,
        claimed=claimed,
        warnings=data_warnings(d, model, settings) + fit_warnings(fit, estimate, settings),
        settings=settings,
        seed=options.seed,
        data=d.name,
    )


def _sweep_row(s: _Fit) -> dict[str, Any]:
    m = s.metrics
    return {
        "noise": s.noise,
        "support_f1": m.get("support_f1"),
        "support_precision": m.get("support_precision"),
        "support_recall": m.get("support_recall"),
        "coef_rel_error": m.get("coef_rel_error"),
        "rollout_rel_error": m.get("rollout_rel_error"),
        "rollout_rel_error_max": m.get("rollout_rel_error_max"),
        "rollout_rel_error_data": m["rollout_rel_error_data"],
        "n_terms": m["n_recovered_terms"],
        "differentiation": s.model.differentiation_,
    }


def fit_warnings(fit: _Fit, estimate: Estimate, st: SindySettings) -> list[str]:
    """What went wrong in parts of the fit that do not stop it: a support inconsistent with
    the roller model, diverged rollouts or estimates."""
    out = []
    inconsistent = structure_warning(fit.model, estimate, st)
    if inconsistent is not None:
        out.append(inconsistent)
    out += estimate.warnings
    for errors, what in (
        (fit.data_rollouts.errors, "against the data's own trajectories"),
        (fit.rollout, "on held-out rollers"),
    ):
        note = None if errors is None else diverged_note(errors, what)
        if note is not None:
            out.append(note)
    return out


def structure_warning(model: MQRSindy, estimate: Estimate, st: SindySettings) -> str | None:
    """A warning when the recovered equations are not the roller model's at the estimated
    mobilities: a recovered term the model never has, or a term it needs left out — at a size
    above a quarter of the smallest threshold (a fraction of its equation's typical rate), of
    one sign at the mobilities of 97.5 % of the bootstrap resamples, or of a sign they do not
    agree on (the data cannot tell whether it is needed) — None otherwise.

    Sizes are a term's typical contribution over its equation's typical rate, as the
    thresholds read them."""
    terms = model_terms(model, estimate, st)
    outside, missing, predicted, sizes = terms.outside, terms.missing, terms.predicted, terms.size
    undetermined = terms.undetermined
    if not (outside.any() or missing.any() or undetermined.any()):
        return None
    names = model.feature_names_

    def largest(mask: NDArray[np.bool_], values: FloatArray) -> str:
        """The largest term where ``mask`` holds: its name, equation and size."""
        v = np.where(mask, values, -np.inf)
        i, j = np.unravel_index(np.argmax(v), v.shape)
        return f"{names[j]!r} in d{STATE[i]}/dt, size {v[i, j]:.2g}"

    parts = []
    if outside.any():
        parts.append(
            f"{int(outside.sum())} recovered term(s) the roller model does not have (largest: "
            f"{largest(outside, sizes)})"
        )
    if missing.any() and predicted is not None:
        parts.append(
            f"{int(missing.sum())} term(s) it needs at the estimated mobilities left out "
            f"(largest: {largest(missing, predicted)})"
        )
    if undetermined.any() and predicted is not None:
        parts.append(
            f"{int(undetermined.sum())} term(s) it may need left out, of a sign the bootstrap "
            f"resamples' mobilities do not agree on (largest: {largest(undetermined, predicted)}"
            " at the estimate)"
        )
    return (
        "the recovered equations are not the roller model's at the estimated mobilities: "
        + "; ".join(parts)
        + " (sizes: typical contribution over the equation's typical rate); the support is "
        "likely wrong (noise, too few rollers or coarse sampling) or the data follow another "
        "model"
    )


def support_warning(model: MQRSindy, st: SindySettings) -> str | None:
    """A warning when the support found is not the one most bootstrap resamples of the
    trajectories find: a recovered term that fewer than ``stable_inclusion`` of them keep,
    or a term left out that at least that many keep (None when they agree)."""
    inc, kept = model.inclusion_probability_, model.coef_ != 0
    weak = kept & (inc < st.stable_inclusion)
    # the resamples refit from every candidate, not along the path: they keep a few more
    strong = ~kept & (inc >= 1 - st.stable_inclusion / 5)
    if not (weak.any() or strong.any()):
        return None
    names = model.feature_names_
    parts = []
    if weak.any():
        i, j = np.unravel_index(np.argmin(np.where(weak, inc, np.inf)), inc.shape)
        parts.append(
            f"{int(weak.sum())} recovered term(s) are kept by fewer than "
            f"{st.stable_inclusion:g} of the resamples (lowest: {names[j]!r} in "
            f"d{STATE[i]}/dt, {inc[i, j]:.2f})"
        )
    if strong.any():
        i, j = np.unravel_index(np.argmax(np.where(strong, inc, -np.inf)), inc.shape)
        parts.append(
            f"{int(strong.sum())} term(s) left out are kept by at least "
            f"{1 - st.stable_inclusion / 5:g} of them (highest: {names[j]!r} in "
            f"d{STATE[i]}/dt, {inc[i, j]:.2f})"
        )
    return (
        "the support is not stable across bootstrap resamples of the trajectories: "
        + "; ".join(parts)
        + "; the data do not determine which terms the equations hold: treat the support "
        "as uncertain (more rollers, less noise or finer sampling)"
    )


def data_warnings(data: SindyData, model: MQRSindy, st: SindySettings) -> list[str]:
    """What the data cannot support, in words (also in ``sindy.json`` → ``warnings``)."""
    out = []
    unstable = support_warning(model, st)
    if unstable is not None:
        out.append(unstable)
    window = model.window_
    if window is not None and window.samples_per_window < st.min_window_samples:
        out.append(
            f"the weak-form windows hold {window.samples_per_window} samples (fewer than "
            f"{st.min_window_samples}): sample more finely or record longer trajectories"
        )
    dt = min(float(t[1] - t[0]) for t in data.t)
    f_max = float(np.max(data.frequency_hz))
    if f_max > 0 and 1.0 / (f_max * dt) < MIN_SAMPLES_PER_PERIOD:
        out.append(
            f"the field at {f_max:g} Hz has {1.0 / (f_max * dt):.3g} samples per period (fewer "
            f"than {MIN_SAMPLES_PER_PERIOD}): terms turning at twice its frequency are coarsely "
            "integrated"
        )
    cond = model.diagnostics_.get("condition_number")
    if cond is None or not np.isfinite(cond) or cond > st.max_condition_number:
        shown = "infinite" if cond is None or not np.isfinite(cond) else f"{cond:.3g}"
        out.append(
            f"the condition number of the candidate terms is {shown} (above "
            f"{st.max_condition_number:.3g}): noise in the rates can be amplified that much in "
            "the coefficients; add rollers, field magnitudes or frequencies"
        )
    unmeasured = model.diagnostics_.get("n_unmeasured_parameters", 0)
    if unmeasured:
        out.append(
            f"{unmeasured} regression parameter(s) have a noise-corrected sum of squares that is "
            "negative: their signal is below the noise the correction removes, so the data "
            "do not measure them, and the support and the mobilities may be wrong (less noise, "
            "more rollers or longer trajectories)"
        )
    blocks = data.blocks
    few = {k: n for k, n in blocks.items() if n < st.min_per_block}
    if few:
        (b0, f), n = next(iter(sorted(few.items())))
        out.append(
            f"{len(few)} of {len(blocks)} (field, frequency) blocks have fewer than "
            f"{st.min_per_block} trajectories (e.g. {n} at {b0:g} mT, {f:g} Hz): the "
            "cross-validation by trajectory then fits without some blocks"
        )
    n_freq = len({f for _, f in blocks})
    n_field = len({b for b, _ in blocks})
    if n_freq < 3 or n_field < 2:
        out.append(
            f"{n_freq} frequencies and {n_field} field magnitudes: the input terms of degree 2 "
            "need at least 3 frequencies and 2 field magnitudes to be told apart"
        )
    if len(data.z) < 2 * st.cv_folds:
        out.append(
            f"{len(data.z)} trajectories: fewer than twice the {st.cv_folds} cross-validation folds"
        )
    return out


__all__ = ["Estimate", "SindyFit", "fit_sindy", "truth_matrix"]
