"""``fit_moment_law``: the moment law from tracked positions alone."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from reference_model import InputError

from ..tracks._calibrate import TracksCalibrationSettings, converge
from ..tracks._joint import N_RATIOS, ratio_params
from ..tracks._recording import read_recordings
from ._fit import (
    MU_SCALE,
    N_COEF,
    PROFILED_DIM,
    STATE_DIM,
    Clock,
    Evaluator,
    Problem,
    Solution,
    fit_law,
)
from ._refit import refit
from ._result import MomentLawResult, TermEstimate
from ._select import Selector, canonical, finite, lr_test, term_index, z_value
from ._settings import MomentLawSettings
from ._terms import TERMS

#: Two-sided 95 % normal quantile of the intervals.
Z95 = 1.959963984540054
#: Particles drawn in the figure at most.
FIGURE_PARTICLES = 4
#: Particles fitted within this × their noise inform the paper's law in its rounds.
INLIER_FACTOR = 1.5
#: Rounds per continuation window at most, and the move of the ratios that ends them.
MAX_ROUNDS = 6
RATIO_TOLERANCE = 1e-3
#: Rounds fit particles again only while at most this fraction of them is unfitted.
MAX_REFIT_FRACTION = 0.5
#: A selected law above this χ²/dof, or fewer informing particles than this fraction, warns.
POOR_FIT = 1.5
MIN_INFORMING_FRACTION = 0.5
#: The paper's law: rolling (always) and spin.
PAPER_LAW = ("spin",)


def fit_moment_law(
    recordings: Sequence[str | os.PathLike[str]],
    settings: MomentLawSettings | None = None,
    *,
    progress: Callable[[str], object] | None = None,
    command: str | None = None,
) -> MomentLawResult:
    """Select and fit the moment law of tracked rollers from their positions alone.

    Each roller's hidden initial state (moment and electric velocity) is fitted jointly with the
    law's coefficients by weighted least squares on the positions (shooting); the law is a sparse
    sum of the candidate terms of :mod:`mqr_discover.law` chosen by the rule of
    ``mqr_discover.law._select``. The fit starts from the paper's law at the mobilities the
    tracks were analysed with and from their ``--infer`` states, over continuation windows.

    Parameters
    ----------
    recordings : sequence of path
        ``tracks --infer`` output directories (positions [µm], frame interval [s], field
        frequency [Hz] and magnitude [mT], orientation and phase, fitted states), analysed with
        one radius and μ_r.
    settings : MomentLawSettings, optional
    progress : callable, optional
        Called with a line per law fitted.
    command : str, optional
        The command line, recorded.

    Returns
    -------
    MomentLawResult

    Raises
    ------
    InputError
        For a directory that is not a ``tracks --infer`` output, one recording given twice,
        recordings with different radii or μ_r, or fewer than three particles the model can
        evaluate.
    """
    start_time = time.perf_counter()
    settings = settings or MomentLawSettings()
    say = progress or (lambda _m: None)
    recs = read_recordings(list(recordings))
    start_params = recs[0].params
    if settings.converge_start:
        shared = converge(recs, TracksCalibrationSettings(seed=settings.seed), say)
        for g, r in enumerate(recs):  # the phases corrected; the states are the particles'
            for p in r.particles:
                p.phase_deg += float(shared.q[N_RATIOS + g])
        start_params = ratio_params(shared.base, shared.q)
    prob = Problem.of(recs)
    clock = Clock(settings.max_seconds)
    thetas = np.array([p.theta for p in prob.particles])
    q = prob.start(start_params)
    use = np.ones(len(prob.particles), dtype=bool)
    first = Evaluator(prob, use, settings.window_fraction)
    use[first.order()[~np.isfinite(first.chi2(q, thetas))]] = False
    if use.sum() < 3:
        raise InputError(
            f"only {int(use.sum())} particle(s) can be evaluated at their tracks states: the "
            "moment law needs at least 3"
        )
    warnings: list[str] = []
    left_out: dict[int, str] = {
        int(i): "the model cannot be evaluated at its tracks state" for i in np.flatnonzero(~use)
    }
    selector: Selector | None = None
    selected: tuple[str, ...] = PAPER_LAW
    same = False
    for attempt in range(2):
        fractions = [
            settings.window_fraction * 2.0 ** -(settings.n_windows - 1 - k)
            for k in range(settings.n_windows)
        ]
        windows = [Evaluator(prob, use, fraction) for fraction in fractions]
        if attempt == 0:
            q, thetas = _paper_rounds(prob, use, fractions, q, thetas, settings, clock, say)
        sol = fit_law(
            windows[-1], PAPER_LAW, q, thetas, max_iter=settings.max_iterations, deadline=clock
        )
        q, thetas = sol.q, sol.thetas
        ev = windows[-1]
        say(f"paper's law, every particle: chi2/dof {sol.chi2_per_dof:.4g}")
        assert sol is not None
        # the same particles as the last selection: its fits stay (only a better one replaces)
        kept = selector.fits if selector is not None and same else {}
        selector = Selector(ev, settings, clock, say, windows, kept)
        selected = selector.run(sol)
        final = selector.fits[selected]
        ratio = _per_dof(final, ev)
        bad = use & (ratio > settings.outlier_factor * max(float(np.nanmedian(ratio[use])), 1.0))
        if attempt == 1 or not bad.any():
            break
        say(f"{int(bad.sum())} particle(s) fitted again from random starts")
        rng = np.random.default_rng(np.random.SeedSequence([settings.seed, attempt]))
        thetas = refit(
            prob,
            final.law,
            final.q,
            final.thetas,
            np.flatnonzero(bad),
            fractions,
            settings.n_starts,
            rng,
        )
        ratio = _per_dof(fit_law(ev, selected, final.q, thetas, max_iter=0, shared=False), ev)
        median = float(np.nanmedian(ratio[use]))
        still = use & (ratio > settings.outlier_factor * max(median, 1.0))
        if use.sum() - still.sum() < 3:
            still[:] = False
        for i in np.flatnonzero(still):
            left_out[int(i)] = (
                f"chi2/dof {ratio[i]:.3g} under the selected law (fitted again from "
                f"{settings.n_starts} random starts), above {settings.outlier_factor:g} x the "
                f"median {median:.3g}: a wrong basin, a broken track or another motion"
            )
        say(f"{int(still.sum())} particle(s) left out; the selection is repeated")
        same = not still.any()
        use = use & ~still
        # the selection again from the paper's law, with the states fitted under the selected
        q = selector.fits[canonical(PAPER_LAW)].q
    assert selector is not None
    final = selector.fits[selected]
    if final.chi2_per_dof > POOR_FIT:
        warnings.append(
            f"the selected law fits the positions at chi2/dof {final.chi2_per_dof:.3g}, not within "
            "their noise: a term outside the candidates, a velocity law other than the paper's, "
            "or noise underestimated (the intervals carry the excess, the tests are less sure)"
        )
    if use.sum() < MIN_INFORMING_FRACTION * len(use):
        warnings.append(
            f"only {int(use.sum())} of {len(use)} particles inform the law (the others: "
            "sindy.json 'particles')"
        )
    if selector.stopped:
        warnings.append(
            f"time budget of {settings.max_seconds:g} s exceeded: the selection stopped where "
            "it had got to"
        )
    return _result(
        prob,
        selector,
        selected,
        use,
        left_out,
        settings,
        warnings,
        time.perf_counter() - start_time,
        command,
    )


def _paper_rounds(
    prob: Problem,
    use: np.ndarray,
    fractions: list[float],
    q: np.ndarray,
    thetas: np.ndarray,
    settings: MomentLawSettings,
    clock: Clock,
    say: Callable[[str], object],
) -> tuple[np.ndarray, np.ndarray]:
    """The paper's law from the tracks' mobilities, over the continuation windows, in rounds:
    the particles fitted within :data:`INLIER_FACTOR` × their noise inform the ratios, then
    every other particle is fitted again from random starts at the new ratios (its tracks
    state may sit in a basin of the old ones); a window ends when the ratios and the
    informing set settle, or when most particles are unfitted (then the law itself is in
    question, which the selection decides, and fitting them again under it would be wasted)."""
    rng = np.random.default_rng(np.random.SeedSequence([settings.seed, 0, 1]))
    for k, fraction in enumerate(fractions):
        previous = None
        for r in range(MAX_ROUNDS):
            ev = Evaluator(prob, use, fraction)
            ratio = _ratio_each(ev, q, thetas)
            informing = use & (ratio <= INLIER_FACTOR**2)
            if informing.sum() < 3:
                informing = use & (ratio <= np.sort(ratio[use])[min(int(use.sum()), 6) - 1])
            sol = fit_law(
                Evaluator(prob, informing, fraction),
                PAPER_LAW,
                q,
                thetas,
                max_iter=settings.max_iterations,
                deadline=clock,
            )
            moved = max(abs(sol.q[0] - q[0]), abs(sol.q[1] - q[1]) / prob.mu_r)
            q, thetas = sol.q, sol.thetas
            rest = use & ~informing
            if rest.any():  # their states follow the new ratios
                thetas = fit_law(
                    Evaluator(prob, rest, fraction),
                    PAPER_LAW,
                    q,
                    thetas,
                    max_iter=settings.max_iterations,
                    shared=False,
                ).thetas
            ratio = _ratio_each(ev, q, thetas)
            bad = np.flatnonzero(use & (ratio > INLIER_FACTOR**2))
            say(
                f"paper's law, window {k + 1}/{len(fractions)} round {r + 1}: "
                f"{int(informing.sum())} particles inform it, chi2/dof {sol.chi2_per_dof:.4g}, "
                f"mu_perp/mu_r {q[1] / prob.mu_r:.4g}, mu_t/mu_r {math.exp(q[0]):.4g}"
            )
            if len(bad) > MAX_REFIT_FRACTION * use.sum():
                break  # most particles unfitted: the law, not their basins (the selection says)
            if len(bad) and not clock():
                thetas = refit(
                    prob, PAPER_LAW, q, thetas, bad, fractions[: k + 1], settings.n_starts, rng
                )
            key = tuple(np.flatnonzero(informing).tolist())
            if (moved < RATIO_TOLERANCE and key == previous) or clock():
                break
            previous = key
    return q, thetas


def _ratio_each(ev: Evaluator, q: np.ndarray, thetas: np.ndarray) -> np.ndarray:
    """χ²/dof of every particle of the problem at (q, thetas), inf outside ``ev``'s set."""
    out = np.full(len(ev.problem.particles), np.inf)
    order = ev.order()
    out[order] = ev.chi2(q, thetas) / np.maximum(ev.n_residuals() - STATE_DIM - PROFILED_DIM, 1)
    return out


def _per_dof(sol: Solution, ev: Evaluator) -> np.ndarray:
    n = np.full(len(sol.chi2_each), np.nan)
    n[ev.order()] = ev.n_residuals()
    return sol.chi2_each / np.maximum(n - STATE_DIM - PROFILED_DIM, 1)


def _result(
    prob: Problem,
    selector: Selector,
    selected: tuple[str, ...],
    use: np.ndarray,
    left_out: dict[int, str],
    settings: MomentLawSettings,
    warnings: list[str],
    wall: float,
    command: str | None,
) -> MomentLawResult:
    final = selector.fits[selected]
    law = set(selected)
    terms: dict[str, TermEstimate] = {}
    se0 = final.standard_error(0)
    c = 1.0 / (prob.radius_um * math.exp(final.q[0]))
    terms["rolling"] = TermEstimate(
        "rolling", True, c, c * math.exp(-Z95 * se0), c * math.exp(Z95 * se0), 1.0 / se0, None
    )
    chi2_table: dict[str, dict[str, Any]] = {"selected": _chi(final)}
    for t in TERMS[1:]:
        j = term_index(t)
        if t in law:
            sol = final
            other = selector.fit(law - {t}, final) if t in settings.candidates else None
            p = lr_test(other, final)[1] if other is not None else None
            if other is not None:
                chi2_table[f"-{t}"] = _chi(other)
        elif t in settings.candidates:
            sol = selector.fit(law | {t}, final)
            p = lr_test(final, sol)[1]
            chi2_table[f"+{t}"] = _chi(sol)
        else:
            terms[t] = TermEstimate(t, False, 0.0, None, None, None, None)
            continue
        se = sol.standard_error(j)
        value = float(sol.q[j])
        terms[t] = TermEstimate(
            t, t in law, value, value - Z95 * se, value + Z95 * se, finite(z_value(sol, t)), p
        )
    ratios = {
        "mu_perp/mu_r": _ratio(
            final.q[1] / prob.mu_r, final.standard_error(1) / prob.mu_r, linear=True
        ),
        "mu_t/mu_r": _ratio(math.exp(final.q[0]), se0, linear=False),
    }
    if "spin" not in law:
        ratios["mu_perp/mu_r"] = {"value": 0.0, "interval": [None, None]}
    ev = selector.ev
    per_dof = _per_dof(final, ev)
    particles = []
    for i, part in enumerate(prob.particles):
        n = int(2 * np.sum(part.index < ev.spans[prob.owner[i]])) if use[i] else 0
        particles.append(
            {
                "recording": prob.recordings[part.key[0]].path,
                "particle": part.key[1],
                "informs": bool(use[i]),
                "chi2": finite(float(final.chi2_each[i])),
                "n": n,
                "chi2_per_dof": finite(float(per_dof[i])),
                "m0_pAm2": [float(v) for v in final.thetas[i, 0:3]],
                "v_e_um_s": [float(v) for v in final.thetas[i, 3:5]],
                "reason": left_out.get(i),
            }
        )
    phases = [
        {
            "path": r.path,
            "phase_source": "fitted" if r.phase_fitted else "given",
            "tracks_phase_deg": r.phase_deg,
            "phase_deg": float((r.phase_deg + final.q[N_COEF + g]) % 360.0),
        }
        for g, r in enumerate(prob.recordings)
    ]
    return MomentLawResult(
        selected=("rolling", *selected),
        terms=terms,
        chi2_per_dof=chi2_table,
        ratios=ratios,
        particles=particles,
        phases=phases,
        tests=list(selector.tests),
        paper={
            "rolling": prob.recordings[0].params.c / 1e6,
            "spin": prob.recordings[0].params.mu_perp * MU_SCALE,
        },
        mu_r=prob.mu_r,
        radius_um=prob.radius_um,
        sources=[r.path for r in prob.recordings],
        settings=settings,
        warnings=warnings,
        wall_time_s=wall,
        command=command,
        figure_tracks=_figure_tracks(prob, final, use, ev),
    )


def _chi(sol: Solution) -> dict[str, Any]:
    return {
        "law": ["rolling", *sol.law],
        "chi2": sol.chi2,
        "dof": sol.dof,
        "chi2_per_dof": sol.chi2_per_dof,
    }


def _ratio(value: float, se: float, *, linear: bool) -> dict[str, Any]:
    if not math.isfinite(se):
        return {"value": value, "interval": [None, None]}
    if linear:
        return {"value": value, "interval": [value - Z95 * se, value + Z95 * se]}
    return {"value": value, "interval": [value * math.exp(-Z95 * se), value * math.exp(Z95 * se)]}


def _figure_tracks(
    prob: Problem, sol: Solution, use: np.ndarray, ev: Evaluator
) -> list[dict[str, Any]]:
    """Recorded and refitted positions of a few particles (the refit's start profiled out)."""
    out = []
    for i in np.flatnonzero(use)[:FIGURE_PARTICLES]:
        p = prob.particles[i]
        g = int(prob.owner[i])
        span = ev.spans[g]
        model = prob.simulate(
            g, sol.thetas[i : i + 1], prob.phases(np.array([i]), sol.q), sol.q, span
        )[0]
        keep = p.index < span
        data = p.data[keep]
        shift = (data - model[p.index[keep]]).mean(axis=0)
        out.append(
            {
                "label": f"{p.key[1]} ({os.path.basename(prob.recordings[g].path)})",
                "data": data,
                "model": model + shift,
            }
        )
    return out
