"""The selection rule: which candidate terms the positions call for.

From the paper's law (rolling and spin):

1. **Forward.** Each candidate not in the law is added on its own, its coefficient starting at 0
   from the current law's solution (states and coefficients: continuation), and tested by the
   likelihood ratio Δχ² = χ²(law) − χ²(law + term), referred to χ²₁ after dividing by the noise
   scale max(1, χ²/dof) of the larger law. The most significant candidate enters if its p-value
   is below the corrected level and its coefficient's |z| above the matching two-sided normal
   quantile; the step repeats until none does. With Holm's correction the k-th term added
   (k = 1, 2, …) is held to α/(m − k + 1), with Bonferroni's to α/m (m candidates).
2. **Backward.** Each candidate in the law is removed on its own (the others re-fitted); the least
   significant leaves if its p-value is above α/m; the step repeats until none does.

**Called for by the recording, not by one particle.** Each test is also made with each particle
left out in turn — Δχ² less that particle's own share, χ²_i(smaller) − χ²_i(larger) — and a term
enters (or stays) only if it passes with every one left out (``loo_p``, the largest of those
p-values, below the level). A particle in a wrong basin of its own hidden state, or with a track
that no candidate law describes, can otherwise make a term significant alone: measured, one of
twelve particles gave Δχ² 10.3 of a false z-spin's 8.6, at χ²/dof 1.106 under the smaller law.
Only particles the smaller law explains within their noise are left out so (not improbable by
the misfit rule of :func:`~mqr_discover.law.fit_moment_law`): one it cannot explain is
refitted from random starts, or left out and the selection repeated, after the selection — and
from a start that no particle fits well, a true term is first carried by the worst-fitted
particles. Without refitting the shared coefficients the share removed is the most the particle
can take, so the rule errs towards leaving a term out; a term of the law is carried by every
particle and passes.

A term absent from the truth thus enters (or stays) with probability at most about α per fit,
the candidates taken together (each test's χ²₁ reference is asymptotic: a large-sample claim).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2 as chi2_dist
from scipy.stats import norm

from ._fit import Evaluator, Solution, fit_law
from ._settings import MomentLawSettings
from ._terms import TERMS

#: Times a forward step is taken again after the current law was re-fitted better, at most.
MAX_REFITS = 4
#: Passes of :meth:`Selector.polish` at most, and the χ² gap (× the noise scale) to a law with
#: one more term above which the smaller law is fitted again from the larger one's solution.
MAX_POLISH = 3
POLISH_GAP = 10.0


def term_index(term: str) -> int:
    """Index of a linear term's coefficient in the shared unknowns."""
    return 1 + TERMS[1:].index(term)


def canonical(law: set[str] | tuple[str, ...]) -> tuple[str, ...]:
    """A law's terms in the order of ``TERMS`` (:mod:`~mqr_discover.law`)."""
    return tuple(t for t in TERMS if t in law)


@dataclass(frozen=True)
class Test:
    """One likelihood-ratio test between a law and the law with one more term.

    Attributes
    ----------
    step : str — "forward" or "backward"
    term : str — the term tested
    law : tuple of str — the smaller law
    delta_chi2 : float — χ²(smaller) − χ²(larger), before scaling
    scale : float — the larger law's noise scale
    p : float — chi2.sf(delta_chi2 / scale, 1)
    z : float — the term's coefficient over its standard error in the larger law
    threshold : float — the level the test was held to
    accepted : bool — the term entered (forward) or stayed (backward)
    loo_p : float — the largest p-value with one particle left out (module docstring)
    carried_by : int — the particle whose leaving out gives it (index in ``particles``; -1:
        none could be left out)
    """

    step: str
    term: str
    law: tuple[str, ...]
    delta_chi2: float
    scale: float
    p: float
    z: float
    threshold: float
    accepted: bool
    loo_p: float
    carried_by: int


def lr_test(small: Solution, big: Solution) -> tuple[float, float]:
    """Δχ² and its p-value (χ²₁ after the larger law's noise scale)."""
    delta = small.chi2 - big.chi2
    return delta, float(chi2_dist.sf(max(delta, 0.0) / big.scale, 1))


def loo_test(
    small: Solution, big: Solution, unexplained: NDArray[np.bool_] | None = None
) -> tuple[float, int]:
    """The largest p-value of the test with one particle left out (its share of Δχ² removed),
    and that particle's index (-1: none left out); particles ``unexplained`` (P,) by the
    smaller law are not left out (module docstring)."""
    share = np.nan_to_num(small.chi2_each - big.chi2_each, nan=-np.inf)
    if unexplained is not None:
        share[unexplained] = -np.inf
    if not np.any(np.isfinite(share)):
        return lr_test(small, big)[1], -1
    i = int(np.argmax(share))
    delta = small.chi2 - big.chi2 - max(float(share[i]), 0.0)
    return float(chi2_dist.sf(max(delta, 0.0) / big.scale, 1)), i


def z_value(sol: Solution, term: str) -> float:
    """A term's coefficient over its standard error in ``sol``."""
    j = term_index(term)
    se = sol.standard_error(j)
    return float(sol.q[j] / se) if se > 0 else math.inf


@dataclass(eq=False)
class Selector:
    """Fits laws on demand (cached) and runs the selection rule."""

    ev: Evaluator
    settings: MomentLawSettings
    deadline: Callable[[], bool]
    say: Callable[[str], object]
    windows: list[Evaluator] = field(default_factory=list)
    fits: dict[tuple[str, ...], Solution] = field(default_factory=dict)
    tests: list[Test] = field(default_factory=list)
    stopped: bool = False
    #: The particles a law does not explain within their noise (P,), from its solution.
    unexplained: Callable[[Solution], NDArray[np.bool_]] | None = None

    def loo(self, small: Solution, big: Solution) -> tuple[float, int]:
        """:func:`loo_test` of ``small`` against ``big``, sparing the particles ``small``
        does not explain."""
        spare = self.unexplained(small) if self.unexplained is not None else None
        return loo_test(small, big, spare)

    def fit(
        self, law: set[str] | tuple[str, ...], start: Solution, *, fresh: bool = False
    ) -> Solution:
        """The best fit of the law found so far; fitted from ``start`` (continuation: its
        coefficients and states, a new term's coefficient from 0, over windows doubling up to
        the full one) when there is none yet, when ``fresh``, or when the law holds the
        start's and fits worse than it (its fit is from states since improved)."""
        key = canonical(law)
        cached = self.fits.get(key)
        stale = cached is not None and set(key) >= set(start.law) and cached.chi2 > start.chi2
        if cached is None or fresh or stale:
            sol = self._fit_from(key, start)
            self.offer(sol)
            self.say(
                f"law {{rolling{''.join(', ' + t for t in key)}}}: chi2/dof "
                f"{sol.chi2_per_dof:.4g} ({sol.n_iter} iterations)"
            )
        return self.fits[key]

    def offer(self, sol: Solution) -> None:
        """Keep ``sol`` if it fits its law better than any fit of it so far."""
        key = canonical(sol.law)
        if key not in self.fits or sol.chi2 < self.fits[key].chi2:
            self.fits[key] = sol

    def _fit_from(self, key: tuple[str, ...], start: Solution) -> Solution:
        q, thetas = start.q, start.thetas
        for ev in self.windows[:-1]:
            sol = fit_law(
                ev, key, q, thetas, max_iter=self.settings.max_iterations, deadline=self.deadline
            )
            q, thetas = sol.q, sol.thetas
        sol = fit_law(
            self.ev, key, q, thetas, max_iter=self.settings.max_iterations, deadline=self.deadline
        )
        if set(key) >= set(start.law) and sol.chi2 > start.chi2:
            # the windows led a larger law away from its start's basin: from the start itself
            direct = fit_law(
                self.ev,
                key,
                start.q,
                start.thetas,
                max_iter=self.settings.max_iterations,
                deadline=self.deadline,
            )
            sol = direct if direct.chi2 < sol.chi2 else sol
        return sol

    def _converged(self, small: Solution, big: Solution) -> bool:
        """Whether ``small`` holds against a re-fit from ``big``'s solution (the extra term's
        coefficient set to 0): a larger law that fits better only because the smaller one had
        not converged must not count as evidence. A better re-fit replaces the cached one."""
        again = fit_law(
            self.ev,
            small.law,
            big.q,
            big.thetas,
            max_iter=self.settings.max_iterations,
            deadline=self.deadline,
        )
        if again.chi2 < small.chi2 - max(1e-3, 1e-6 * small.chi2):
            self.offer(again)
            self.say(
                f"law {{rolling{''.join(', ' + t for t in small.law)}}} re-fitted from a larger "
                f"law's solution: chi2/dof {again.chi2_per_dof:.4g}"
            )
            return False
        return True

    def run(self, base: Solution) -> tuple[str, ...]:
        """The selected law (terms besides rolling), from the base law's solution: the rule
        is run again while a smaller law fitted from a larger one's solution improves (every
        law's fit only improves, so the decisions settle)."""
        law = self._run_once(base)
        for _ in range(MAX_POLISH):
            if self._late() or not self.polish():
                break
            self.tests.clear()
            law = self._run_once(base)
        return law

    def polish(self) -> bool:
        """Fit each law again from the solution of every fitted law with one more term (that
        term's coefficient set to 0) that fits clearly better; True if any law improved."""
        improved = False
        for key in sorted(self.fits, key=len, reverse=True):
            for small_key in [k for k in self.fits if set(k) < set(key) and len(k) == len(key) - 1]:
                big, small = self.fits[key], self.fits[small_key]
                if small.chi2 - big.chi2 > POLISH_GAP * big.scale and not self._late():
                    improved |= not self._converged(small, big)
        return improved

    def _run_once(self, base: Solution) -> tuple[str, ...]:
        settings = self.settings
        if not self.windows:
            self.windows = [self.ev]
        self.offer(base)
        law = set(base.law)
        added = 0
        fresh = False
        refits = 0
        while True:  # forward
            current = self.fit(law, base)
            remaining = [t for t in settings.order if t not in law]
            if not remaining or self._late():
                break
            level = settings.threshold(added)
            trials = []
            for t in remaining:
                big = self.fit(law | {t}, current, fresh=fresh)
                delta, p = lr_test(current, big)
                trials.append((p, t, delta, big.scale, z_value(big, t), *self.loo(current, big)))
            p, t, delta, scale, z, loo_p, _ = min(trials)
            ok = p < level and loo_p < level and abs(z) > norm.isf(level / 2.0)
            fresh = False
            if (
                ok
                and refits < MAX_REFITS
                and not self._converged(current, self.fits[canonical(law | {t})])
            ):
                fresh, refits = True, refits + 1
                continue  # the step again, from the better fit of the current law
            for pi, ti, di, si, zi, li, ci in trials:
                self.tests.append(
                    Test(
                        "forward", ti, canonical(law), di, si, pi, zi, level, ok and ti == t, li, ci
                    )
                )
            if not ok:
                break
            law.add(t)
            added += 1
        level = settings.level / len(settings.candidates)
        while not self._late():  # backward
            current = self.fit(law, base)
            inside = [t for t in settings.order if t in law]
            if not inside:
                break
            leaving: list[tuple[float, float, str, float, float, float, float, int]] = []
            for t in inside:
                small = self.fit(law - {t}, current)
                delta, p = lr_test(small, current)
                loo_p, carrier = self.loo(small, current)
                # the least supported term: by the larger of its two p-values
                leaving.append(
                    (max(p, loo_p), p, t, delta, current.scale, z_value(current, t), loo_p, carrier)
                )
            _, p, t, delta, scale, z, loo_p, carrier = max(leaving)
            stays = p < level and loo_p < level and abs(z) > norm.isf(level / 2.0)
            self.tests.append(
                Test(
                    "backward",
                    t,
                    canonical(law - {t}),
                    delta,
                    scale,
                    p,
                    z,
                    level,
                    stays,
                    loo_p,
                    carrier,
                )
            )
            if stays:
                break
            law.discard(t)
        return canonical(law)

    def _late(self) -> bool:
        if self.deadline():
            self.stopped = True
        return self.stopped


def holm_levels(settings: MomentLawSettings) -> list[float]:
    """The levels of the successive forward tests."""
    return [settings.threshold(k) for k in range(len(settings.candidates))]


def finite(x: float) -> float | None:
    """``x``, or None where it is not finite (strict JSON)."""
    return float(x) if np.isfinite(x) else None
