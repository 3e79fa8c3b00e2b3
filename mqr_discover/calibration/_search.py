"""Global stage (a scrambled Sobol design over the log box) and local refinement (Nelder–Mead)."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import numpy as np
from scipy.optimize import OptimizeResult, OptimizeWarning, minimize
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


#: Nelder–Mead stops when the simplex is below this fraction of the narrowest bound (search and
#: polish; profiles use half of it, their steps being finer) or the objective spread below
#: :data:`FATOL` (a twentieth of the 95 % threshold's scale: the objective is a deviance).
XATOL_FRACTION = 0.01
FATOL = 0.05


def nelder_mead(
    fun: Callable[[FloatArray], float],
    start: FloatArray,
    lower: FloatArray,
    upper: FloatArray,
    *,
    simplex_size: float,
    max_evaluations: int,
    xatol_fraction: float = XATOL_FRACTION,
) -> OptimizeResult:
    """Bounded Nelder–Mead from ``start`` (the one wrapper of scipy's that calibration uses).

    Parameters
    ----------
    fun : callable
        Objective of a point, shape (dim,).
    start, lower, upper : ndarray, shape (dim,)
        Start and bounds (natural-log units).
    simplex_size : float
        The first simplex spans this fraction of the box along each axis (inwards at a bound).
    max_evaluations : int
        At most this many evaluations.
    xatol_fraction : float
        Stop when the simplex is below this fraction of the narrowest bound.

    Returns
    -------
    scipy.optimize.OptimizeResult
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    start = np.clip(np.asarray(start, dtype=float), lower, upper)
    width = upper - lower
    simplex = [start]
    for i in range(len(start)):
        step = np.zeros(len(start))
        step[i] = simplex_size * width[i]
        simplex.append(start + step if start[i] + step[i] <= upper[i] else start - step)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OptimizeWarning)  # bounds with an initial simplex
        return minimize(
            fun,
            start,
            method="Nelder-Mead",
            bounds=list(zip(lower, upper, strict=True)),
            options={
                "initial_simplex": np.array(simplex),
                "maxfev": max_evaluations,
                "xatol": xatol_fraction * float(np.min(width)),
                "fatol": FATOL,
            },
        )


def refine(
    objective: CRNObjective, start: FloatArray, max_evaluations: int, *, simplex_size: float
) -> Evaluation:
    """Nelder–Mead on the common-random-number objective from ``start``, within the bounds
    (:func:`nelder_mead`); returns the best evaluation so far."""
    space = objective.space
    nelder_mead(
        objective,
        start,
        space.log_lower,
        space.log_upper,
        simplex_size=simplex_size,
        max_evaluations=max_evaluations,
    )
    return objective.best


def search(
    objective: CRNObjective,
    *,
    n_sobol: int,
    n_starts: int,
    max_evaluations: int,
    seed: int,
    simplex_size: float,
) -> Evaluation:
    """Global Sobol stage, then Nelder–Mead from the ``n_starts`` best distinct points.

    Returns the best evaluation found.
    """
    ranked = sobol_stage(objective, n_sobol, seed)
    width = objective.space.log_upper - objective.space.log_lower
    for start in distinct_starts(ranked, n_starts, width):
        refine(objective, start, max_evaluations, simplex_size=simplex_size)
    return objective.best
