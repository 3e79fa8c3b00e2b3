"""Particles the joint fit leaves in a wrong basin, fitted again from random starts at a law's
coefficients (held): the states of ``tracks --infer`` were fitted under the paper's law at the
tracks' mobilities, and under another law some of them sit in a basin that the joint
Levenberg–Marquardt cannot leave."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..tracks._infer import MOMENT_BOUND_PAM2
from ._fit import Evaluator, Problem, fit_law

FloatArray = NDArray[np.float64]
#: Range of ‖m0‖ the starts are drawn from, log-uniformly [pA m²].
START_MOMENT_RANGE = (0.1, 60.0)
#: Starts refined per particle (the best over the shortest window).
N_REFINE = 3
#: Iterations of one refinement at most.
REFINE_ITERATIONS = 60


def _v_start(problem: Problem, i: int) -> FloatArray:
    """Initial velocity [µm/s] from a line through the first five positions."""
    p = problem.particles[i]
    dt = problem.recordings[int(problem.owner[i])].drive.frame_interval_s
    n = min(5, len(p.index))
    t = p.index[:n] * dt
    return np.array([np.polyfit(t, p.data[:n, k], 1)[0] for k in range(2)])


def refit(
    problem: Problem,
    law: tuple[str, ...],
    q: FloatArray,
    thetas: FloatArray,
    bad: NDArray[np.int64],
    fractions: list[float],
    n_starts: int,
    rng: np.random.Generator,
) -> FloatArray:
    """States (P, 5): ``thetas``, with each particle of ``bad`` replaced by the best of
    ``n_starts`` random starts (and its own state) refined at the law's shared unknowns ``q``
    (held) over the continuation windows ``fractions``, where that fits it better."""
    thetas = thetas.copy()
    for i in bad.tolist():
        use = np.zeros(len(problem.particles), dtype=bool)
        use[i] = True
        windows = [Evaluator(problem, use, f) for f in fractions]
        d = rng.standard_normal((n_starts, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        lo, hi = np.log(START_MOMENT_RANGE)
        m = d * np.exp(rng.uniform(lo, hi, (n_starts, 1)))
        v = _v_start(problem, i)[None] * rng.uniform(0.5, 1.5, (n_starts, 1))
        v += rng.normal(0.0, 0.2 * (np.linalg.norm(v, axis=1, keepdims=True) + 10.0), v.shape)
        m = np.clip(m, -MOMENT_BOUND_PAM2, MOMENT_BOUND_PAM2)
        starts = np.concatenate(([thetas[i]], np.hstack((m, v))))
        first = windows[0]
        chi = np.empty(len(starts))
        for k, s in enumerate(starts):  # one particle per batch row: a tiled evaluation
            th = thetas.copy()
            th[i] = s
            chi[k] = float(np.sum(first.chi2(q, th)))
        best = thetas[i].copy()
        best_chi = float(np.sum(windows[-1].chi2(q, thetas)))
        for k in np.argsort(np.where(np.isfinite(chi), chi, np.inf))[:N_REFINE]:
            th = thetas.copy()
            th[i] = starts[k]
            for ev in windows:
                one = fit_law(ev, law, q, th, max_iter=REFINE_ITERATIONS, shared=False)
                th = one.thetas
            if one.chi2 < best_chi:
                best, best_chi = th[i].copy(), one.chi2
        thetas[i] = best
    return thetas
