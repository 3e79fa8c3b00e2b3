"""``fit_moment_law``: the moment law from tracked positions alone."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
from scipy.stats import chi2 as chi2_dist

from reference_model import InputError, RollerParameters

from ..tracks._calibrate import TracksCalibrationSettings, converge
from ..tracks._joint import N_RATIOS, JointParticle, ratio_params, window_fractions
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
#: Selections at most: particles improbable under the selected law are fitted again, left out
#: (or, left out before, taken back) and the selection repeated.
MAX_ATTEMPTS = 3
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
    ``mqr_discover.law._select``. The paper's law is fitted first, over continuation windows,
    from where ``calibrate --tracks``' rounds converge (``settings.converge_start``) and, while
    that fit is not within the noise, also from the mobilities and ``--infer`` states the
    tracks were analysed with; the better is kept. Particles improbable under their noise are
    fitted again, left out, and offered again under each law selected.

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
    particles = [p for r in recs for p in r.particles]
    starts = [_Start.of(recs[0].params, particles)]  # the tracks' mobilities, states, phases
    if settings.converge_start:
        shared = converge(recs, TracksCalibrationSettings(seed=settings.seed), say)
        for g, r in enumerate(recs):  # the phases corrected; the states are the particles'
            for p in r.particles:
                p.phase_deg += float(shared.q[N_RATIOS + g])
        starts.insert(0, _Start.of(ratio_params(shared.base, shared.q), particles))
    prob = Problem.of(recs)
    clock = Clock(settings.max_seconds)
    use = np.ones(len(prob.particles), dtype=bool)
    first = Evaluator(prob, use, settings.window_fraction)
    for start in starts:
        q, thetas = start.apply(prob)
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
    fractions = window_fractions(settings.window_fraction, settings.n_windows)
    improbable = np.zeros(len(use), dtype=bool)  # left out by the rule below
    for attempt in range(MAX_ATTEMPTS):
        windows = [Evaluator(prob, use, fraction) for fraction in fractions]
        ev = windows[-1]
        if attempt == 0:
            sol = _paper_from_starts(prob, use, starts, fractions, ev, settings, clock, say)
        else:
            sol = fit_law(
                ev, PAPER_LAW, q, thetas, max_iter=settings.max_iterations, deadline=clock
            )
        q, thetas = sol.q, sol.thetas
        say(f"paper's law, every particle: chi2/dof {sol.chi2_per_dof:.4g}")
        # the same particles as the last selection: its fits stay (only a better one replaces)
        kept = selector.fits if selector is not None and same else {}
        unexplained = partial(_unexplained, ev=ev, use=use.copy(), p=settings.outlier_p)
        selector = Selector(ev, settings, clock, say, windows, kept, unexplained=unexplained)
        selected = selector.run(sol)
        final = selector.fits[selected]
        bad = unexplained(final)
        retry = bad | improbable  # those left out are offered again under the new law
        if (
            attempt == MAX_ATTEMPTS - 1
            or not retry.any()
            or bad.sum() > MAX_REFIT_FRACTION * use.sum()
            or clock()
        ):
            break  # (most particles unfitted: the law is in question, not they)
        say(f"{int(retry.sum())} particle(s) fitted again from random starts")
        rng = np.random.default_rng(np.random.SeedSequence([settings.seed, attempt]))
        thetas = refit(
            prob,
            final.law,
            final.q,
            final.thetas,
            np.flatnonzero(retry),
            fractions,
            settings.n_starts,
            rng,
        )
        pool = use | improbable
        ev_pool = Evaluator(prob, pool, fractions[-1])
        after = fit_law(ev_pool, selected, final.q, thetas, max_iter=0, shared=False)
        still, scale = _misfit(after, ev_pool, pool, settings.outlier_p)
        if still.sum() > MAX_REFIT_FRACTION * pool.sum() or pool.sum() - still.sum() < 3:
            still[:] = False
        ratio = _per_dof(after, ev_pool)
        for i in np.flatnonzero(improbable & ~still):
            del left_out[int(i)]
        for i in np.flatnonzero(still):
            left_out[int(i)] = (
                f"chi2/dof {ratio[i]:.3g} under the selected law (fitted again from "
                f"{settings.n_starts} random starts), improbable under its noise at the median "
                f"chi2/dof {scale:.3g} (p < {settings.outlier_p:g} over the particles): a wrong "
                "basin, a broken track or another motion"
            )
        back = improbable & ~still
        say(
            f"{int(still.sum())} particle(s) left out, {int(back.sum())} taken back; the "
            "selection is repeated"
        )
        same = bool(np.array_equal(pool & ~still, use))
        use, improbable = pool & ~still, still
        if same:  # every law fitted again with the new states of the particles fitted again
            _substitute(selector, ev, np.flatnonzero(bad), thetas, settings, clock)
        # the selection again from the paper's law (its own states: those fitted under the
        # selected law hold its extra terms; those taken back have only these)
        paper = selector.fits[canonical(PAPER_LAW)]
        q, start_thetas = paper.q, paper.thetas.copy()
        start_thetas[back] = thetas[back]
        thetas = start_thetas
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


@dataclass(frozen=True)
class _Start:
    """Where the paper's law may start: mobilities, and each particle's state and phase."""

    params: RollerParameters
    thetas: np.ndarray
    phases_deg: tuple[float, ...]

    @classmethod
    def of(cls, params: RollerParameters, particles: Sequence[JointParticle]) -> _Start:
        return cls(
            params,
            np.array([p.theta for p in particles], dtype=np.float64),
            tuple(float(p.phase_deg) for p in particles),
        )

    def apply(self, prob: Problem) -> tuple[np.ndarray, np.ndarray]:
        """Set the particles' phases to this start's; its q and states."""
        for p, phase in zip(prob.particles, self.phases_deg, strict=True):
            p.phase_deg = phase
        return prob.start(self.params), self.thetas.copy()


def _paper_from_starts(
    prob: Problem,
    use: np.ndarray,
    starts: list[_Start],
    fractions: list[float],
    ev: Evaluator,
    settings: MomentLawSettings,
    clock: Clock,
    say: Callable[[str], object],
) -> Solution:
    """The paper's law from each start in turn (its rounds, then the whole window), the best
    fit kept and its start's phases set; a later start is tried only while the best fit is
    not within the noise (χ² beyond its 1 − ``settings.level`` quantile): one basin found
    from a start may be wrong where another start's is not."""
    best: tuple[_Start, Solution] | None = None
    for k, start in enumerate(starts):
        if best is not None and (
            clock() or best[1].chi2 <= chi2_dist.isf(settings.level, max(best[1].dof, 1))
        ):
            break
        q, thetas = start.apply(prob)
        q, thetas = _paper_rounds(prob, use, fractions, q, thetas, settings, clock, say)
        sol = fit_law(ev, PAPER_LAW, q, thetas, max_iter=settings.max_iterations, deadline=clock)
        say(f"paper's law from start {k + 1} of {len(starts)}: chi2/dof {sol.chi2_per_dof:.4g}")
        if best is None or sol.chi2 < best[1].chi2:
            best = (start, sol)
    assert best is not None
    best[0].apply(prob)
    return best[1]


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
    out[order] = ev.chi2(q, thetas) / _dof(ev)[order]
    return out


def _substitute(
    selector: Selector,
    ev: Evaluator,
    idx: np.ndarray,
    thetas: np.ndarray,
    settings: MomentLawSettings,
    clock: Clock,
) -> None:
    """Fit every law the selector holds again with the states ``thetas[idx]`` in place of its
    own for particles ``idx`` (fitted again from random starts); a better fit replaces it."""
    for key, old in list(selector.fits.items()):
        start = old.thetas.copy()
        start[idx] = thetas[idx]
        selector.offer(
            fit_law(ev, key, old.q, start, max_iter=settings.max_iterations, deadline=clock)
        )


def _misfit(sol: Solution, ev: Evaluator, use: np.ndarray, p: float) -> tuple[np.ndarray, float]:
    """Particles of ``use`` whose χ² in ``sol``, over the median χ²/dof of ``use`` (at least
    1: noise misjudged alike for all is the warning's, not theirs), lies beyond the
    1 − p/P quantile of χ² with their degrees of freedom (P = ``use.sum()``); and that median."""
    dof = _dof(ev)
    scale = max(float(np.nanmedian((sol.chi2_each / dof)[use])), 1.0)
    limit = chi2_dist.isf(p / max(int(use.sum()), 1), np.where(use, dof, 1.0))
    with np.errstate(invalid="ignore"):
        return use & ~(sol.chi2_each / scale <= limit), scale


def _unexplained(sol: Solution, *, ev: Evaluator, use: np.ndarray, p: float) -> np.ndarray:
    """The particles :func:`_misfit` finds improbable under ``sol``."""
    return _misfit(sol, ev, use, p)[0]


def _per_dof(sol: Solution, ev: Evaluator) -> np.ndarray:
    return sol.chi2_each / _dof(ev)


def _dof(ev: Evaluator) -> np.ndarray:
    """Degrees of freedom (at least 1) of every particle of the problem in ``ev``'s window:
    its residuals less its state and profiled start; NaN outside ``ev``'s set."""
    dof = np.full(len(ev.problem.particles), np.nan)
    dof[ev.order()] = np.maximum(ev.n_residuals() - STATE_DIM - PROFILED_DIM, 1)
    return dof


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
            loo = selector.loo(other, final)[0] if other is not None else None
            if other is not None:
                chi2_table[f"-{t}"] = _chi(other)
        elif t in settings.candidates:
            sol = selector.fit(law | {t}, final)
            p = lr_test(final, sol)[1]
            loo = selector.loo(final, sol)[0]
            chi2_table[f"+{t}"] = _chi(sol)
        else:
            terms[t] = TermEstimate(t, False, 0.0, None, None, None, None)
            continue
        se = sol.standard_error(j)
        value = float(sol.q[j])
        terms[t] = TermEstimate(
            t, t in law, value, value - Z95 * se, value + Z95 * se, finite(z_value(sol, t)), p, loo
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
