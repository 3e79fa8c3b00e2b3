"""Global stage (a scrambled Sobol design over the log box) and local refinement (Nelder–Mead)."""

from __future__ import annotations

import warnings

import numpy as np
from scipy.optimize import OptimizeWarning, minimize
from scipy.stats import qmc

from ._objective import CRNObjective, Evaluation, FloatArray


def sobol_stage(objective: CRNObjective, n_points: int, seed: int) -> list[Evaluation]:
    """Evaluate a scrambled Sobol design of ``n_points`` (rounded up to a power of 2).

    Returns the evaluations, best (lowest objective) first.
    """
    space = objective.space
    m = max(0, int(np.ceil(np.log2(max(n_points, 1)))))
    unit = qmc.Sobol(space.dim, scramble=True, seed=np.random.default_rng(seed)).random_base2(m)
    evaluations = [objective.evaluate(space.from_unit(u)) for u in unit]
    return sorted(evaluations, key=lambda e: e.objective)


def distinct_starts(ranked: list[Evaluation], n_starts: int, width: FloatArray) -> list[FloatArray]:
    """The best points that are at least a tenth of the box apart from each other."""
    starts: list[FloatArray] = []
    for e in ranked:
        if all(np.max(np.abs((e.x - s) / width)) > 0.1 for s in starts):
            starts.append(e.x)
        if len(starts) == n_starts:
            break
    return starts


def refine(
    objective: CRNObjective, start: FloatArray, max_evaluations: int, *, simplex_size: float = 0.1
) -> Evaluation:
    """Nelder–Mead on the common-random-number objective from ``start``, within the bounds.

    The first simplex spans ``simplex_size`` of the box along each axis (inwards at a bound); the search
    stops after ``max_evaluations`` new evaluations or when the simplex is below 1 % of the box.
    """
    space = objective.space
    width = space.log_upper - space.log_lower
    simplex = [start]
    for i in range(space.dim):
        step = np.zeros(space.dim)
        step[i] = (
            0.1 * width[i] if start[i] + 0.1 * width[i] <= space.log_upper[i] else -0.1 * width[i]
        )
        simplex.append(start + step)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)
        minimize(
            objective,
            start,
            method="Nelder-Mead",
            bounds=list(zip(space.log_lower, space.log_upper, strict=True)),
            options={
                "initial_simplex": np.array(simplex),
                "maxfev": max_evaluations,
                "xatol": 0.01 * float(np.min(width)),
                "fatol": 0.05,
            },
        )
    return objective.best


def search(
    objective: CRNObjective,
    *,
    n_sobol: int,
    n_starts: int,
    max_evaluations: int,
    seed: int,
) -> Evaluation:
    """Global Sobol stage, then Nelder–Mead from the ``n_starts`` best distinct points.

    Returns the best evaluation found.
    """
    ranked = sobol_stage(objective, n_sobol, seed)
    width = objective.space.log_upper - objective.space.log_lower
    for start in distinct_starts(ranked, n_starts, width):
        refine(objective, start, max_evaluations)
    return objective.best
