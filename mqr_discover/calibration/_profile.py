"""Identifiability: the Fisher information of the target at the best point, its eigen-directions
(named as products and ratios of the parameters), and profiles of the objective.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from reference_model import PARAMETER_SYMBOLS

from .._stats import CONFIDENCE
from ._objective import CRNObjective, FloatArray, effective_size, group_fraction
from ._search import XATOL_FRACTION, nelder_mead

#: Rise of the deviance that bounds a 95 % profile interval (chi-square, 1 degree of freedom).
PROFILE_THRESHOLD = float(chi2.ppf(CONFIDENCE, 1))


@dataclass(frozen=True)
class Direction:
    """One eigen-direction of the Fisher information in log-parameter space.

    Attributes
    ----------
    exponents : tuple of float
        Unit eigenvector v over the free parameters: moving along it multiplies each parameter by
        exp(t v_j), i.e. changes the combination prod p_j^(v_j) most.
    eigenvalue : float
        Fisher information along v [1/ln-unit²].
    half_width : float
        95 % half-width along v, 1.96/sqrt(eigenvalue) [natural-log units]; inf if 0.
    box_half_width : float
        Half the extent of the search box along v through the best point [natural-log units].
    determined : bool
        ``half_width < box_half_width``: the target pins this combination inside the box.
    name : str
        The combination as a product of powers, e.g. ``μ_r·μ_t`` or ``μ_r^0.7·μ_t^-1``.
    nearest : str
        The simple product or ratio closest to it, e.g. ``μ_r/μ_t``.
    nearest_cos : float
        Absolute cosine of the angle between the two (1 = the same direction).
    """

    exponents: tuple[float, ...]
    eigenvalue: float
    half_width: float
    box_half_width: float
    determined: bool
    name: str
    nearest: str = ""
    nearest_cos: float = 0.0


@dataclass(frozen=True)
class Profile:
    """The objective along one parameter (profile) or one eigen-direction (slice).

    Attributes
    ----------
    name : str
        Parameter name (profile) or direction name (slice).
    kind : str
        ``"profile"``: the other free parameters re-optimised at each value; ``"slice"``: the
        others kept on the line through the best point.
    t : tuple of float
        Natural-log coordinate: ln(value) for a profile, the step along the direction for a slice.
    objective : tuple of float
        Deviance + penalty at each point.
    deviance : tuple of float
        The binomial deviance alone (without the peak penalty) at each point.
    x : tuple of tuple of float
        The log point reached at each t.
    interval : tuple of float
        ln-range where the objective is within :data:`PROFILE_THRESHOLD` of the best.
    window : float
        Half-width [ln units] of the window in which any evaluated point may lower a profile
        value (``rescore``); 0 for slices.
    bounded : bool
        The objective rises above the threshold on both sides inside the scanned range.
    """

    name: str
    kind: str
    t: tuple[float, ...]
    objective: tuple[float, ...]
    deviance: tuple[float, ...]
    x: tuple[tuple[float, ...], ...]
    interval: tuple[float, float]
    bounded: bool
    window: float = 0.0


def fisher_information(objective: CRNObjective, x: FloatArray, step: float) -> FloatArray:
    """Fisher information of the target's groups at ``x``, shape (dim, dim), in log units.

    ``I = sum_g n_g / (p_g (1 - p_g)) grad p_g grad p_gᵀ`` with the gradients by central
    differences of width ``step`` (one-sided at a bound) on the common random numbers, and n_g the
    effective size of group g (observed and simulated rollers).
    """
    space, target = objective.space, objective.target
    freqs = objective.frequencies_hz
    groups = target.groups

    def probs(point: FloatArray) -> FloatArray:
        fr = objective.evaluate(point).fractions
        return np.array([group_fraction(fr[g.statistic], freqs, g.frequencies_hz) for g in groups])

    p0 = probs(x)
    jac = np.zeros((len(groups), space.dim))
    for j in range(space.dim):
        hi, lo = x.copy(), x.copy()
        hi[j] = min(x[j] + step, space.log_upper[j])
        lo[j] = max(x[j] - step, space.log_lower[j])
        jac[:, j] = (probs(hi) - probs(lo)) / (hi[j] - lo[j])
    n_sim = objective.design.n_per_frequency
    weight = np.zeros(len(groups))
    for k, g in enumerate(groups):
        n = effective_size(g.n_rollers, n_sim * len(g.frequencies_hz))
        eps = 0.5 / (n_sim * len(g.frequencies_hz))
        p = min(max(p0[k], eps), 1 - eps)
        weight[k] = n / (p * (1 - p))
    return (jac.T * weight) @ jac


def combination_name(names: tuple[str, ...], v: FloatArray) -> str:
    """``v`` as a product of powers, exponents scaled so that the largest is 1."""
    e = v / v[np.argmax(np.abs(v))]
    parts = []
    for name, power in zip(names, e, strict=True):
        if abs(power) < 0.1:
            continue
        symbol = PARAMETER_SYMBOLS.get(name, name)
        parts.append(symbol if abs(power - 1) < 0.05 else f"{symbol}^{power:.2g}")
    return "·".join(parts)


def nearest_simple(names: tuple[str, ...], v: FloatArray) -> tuple[str, float]:
    """The product or ratio of parameters (exponents -1, 0, 1) closest in angle to ``v``, and
    absolute cosine of that angle."""
    best, best_cos = "", 0.0
    for code in itertools.product((-1, 0, 1), repeat=len(names)):
        w = np.array(code, dtype=float)
        if not w.any() or w[np.flatnonzero(w)[0]] < 0:
            continue
        cos = abs(float(w @ v)) / float(np.linalg.norm(w) * np.linalg.norm(v))
        if cos > best_cos + 1e-9:
            code = tuple(int(c) for c in (w if w @ v >= 0 else -w))  # oriented like v
            up = [PARAMETER_SYMBOLS.get(n, n) for n, c in zip(names, code, strict=True) if c > 0]
            down = [PARAMETER_SYMBOLS.get(n, n) for n, c in zip(names, code, strict=True) if c < 0]
            best = "·".join(up) + ("/" + "·".join(down) if down else "")
            best_cos = cos
    return best, best_cos


def directions(objective: CRNObjective, x: FloatArray, info: FloatArray) -> tuple[Direction, ...]:
    """Eigen-directions of ``info``, best determined first."""
    space = objective.space
    values, vectors = np.linalg.eigh(info)
    out = []
    for k in np.argsort(values)[::-1]:
        v = vectors[:, k] * np.sign(vectors[np.argmax(np.abs(vectors[:, k])), k])
        lam = float(max(values[k], 0.0))
        half = float(chi2.ppf(CONFIDENCE, 1) ** 0.5 / np.sqrt(lam)) if lam > 0 else float("inf")
        box = _box_half_width(space.log_lower, space.log_upper, x, v)
        out.append(
            Direction(
                exponents=tuple(float(c) for c in v),
                eigenvalue=lam,
                half_width=half,
                box_half_width=box,
                determined=half < box,
                name=combination_name(space.names, v),
                nearest=nearest_simple(space.names, v)[0],
                nearest_cos=nearest_simple(space.names, v)[1],
            )
        )
    return tuple(out)


def _box_half_width(lower: FloatArray, upper: FloatArray, x: FloatArray, v: FloatArray) -> float:
    """Half the length of the chord of the box along ``v`` through ``x``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(np.abs(v) > 1e-12, (lower - x) / v, -np.inf)
        b = np.where(np.abs(v) > 1e-12, (upper - x) / v, np.inf)
    t_lo = float(np.max(np.minimum(a, b)))
    t_hi = float(np.min(np.maximum(a, b)))
    return 0.5 * (t_hi - t_lo)


def rescore(profile: Profile, objective: CRNObjective) -> Profile:
    """``profile`` made the lower envelope with every point ``objective`` has evaluated within
    ``profile.window`` of each t, and its interval recomputed against the best objective so far.

    Run once all stages are done, so that a better point found later (in another profile, say)
    shows in every profile."""
    ts, values = list(profile.t), list(profile.objective)
    devs, xs = list(profile.deviance), list(profile.x)
    if profile.window > 0:
        j = objective.space.names.index(profile.name)
        best = objective.best
        if all(abs(t - best.x[j]) > 1e-9 for t in ts):  # the best point belongs to every profile
            k = int(np.searchsorted(ts, best.x[j]))
            ts.insert(k, float(best.x[j]))
            values.insert(k, best.objective)
            devs.insert(k, best.deviance)
            xs.insert(k, tuple(float(v) for v in best.x))
        for i, t in enumerate(ts):
            near = [e for e in objective.history if abs(e.x[j] - t) <= profile.window]
            e = min(near, key=lambda e: e.objective, default=None)
            if e is not None and e.objective < values[i]:
                values[i], devs[i] = e.objective, e.deviance
                xs[i] = tuple(float(v) for v in e.x)
    interval, bounded = _interval(np.asarray(ts), np.asarray(values), objective.best.objective)
    return dataclasses.replace(
        profile,
        t=tuple(ts),
        objective=tuple(values),
        deviance=tuple(devs),
        x=tuple(xs),
        interval=interval,
        bounded=bounded,
    )


def _interval(t: FloatArray, values: FloatArray, best: float) -> tuple[tuple[float, float], bool]:
    """The t-range where ``values <= best + PROFILE_THRESHOLD``, crossings interpolated linearly."""
    level = best + PROFILE_THRESHOLD
    inside = values <= level
    if not inside.any():
        return (float("nan"), float("nan")), False
    i, k = int(np.flatnonzero(inside)[0]), int(np.flatnonzero(inside)[-1])

    def cross(a: int, b: int) -> float:  # a outside, b inside
        return float(t[b] + (t[a] - t[b]) * (level - values[b]) / (values[a] - values[b]))

    lo = cross(i - 1, i) if i > 0 else float(t[0])
    hi = cross(k + 1, k) if k < len(t) - 1 else float(t[-1])
    return (lo, hi), bool(i > 0 and k < len(t) - 1)


def profile_grid(
    lower: float, upper: float, centre: float, half_width: float, n_points: int
) -> FloatArray:
    """Profile grid: ``n_points`` across the bounds, plus centre ± 1 half-width inside them."""
    coarse = np.linspace(lower, upper, n_points)
    local = [centre + k * half_width for k in (-1, 1)] if np.isfinite(half_width) else []
    spacing = (upper - lower) / (n_points - 1)
    keep = [t for t in local if lower <= t <= upper and np.min(np.abs(coarse - t)) > 0.1 * spacing]
    return np.unique(np.concatenate([coarse, keep]))


def profile(
    objective: CRNObjective,
    x_best: FloatArray,
    info: FloatArray,
    j: int,
    n_points: int,
    max_evaluations: int,
    simplex_size: float,
) -> Profile:
    """Profile of parameter ``j``: the objective minimised over the others on a grid of its values.

    The grid spans the bounds, with extra points at ± the 95 % half-width that the Fisher
    information predicts; it is walked outwards from the best point, each optimisation
    (Nelder–Mead, ``max_evaluations``, first simplex ``simplex_size`` of the box) starting where the ridge walked so far leads (the
    Fisher-predicted slope for the first step, then the secant through the last two optima), or
    from the best point evaluated so far near that value if it is better there. The profile is
    finally the lower envelope with every evaluated point within half a grid step. On the
    piecewise-constant objective of finitely many rollers a local optimiser can miss the minimum,
    so a profile is an upper bound of the exact one.
    """
    space = objective.space
    others = [k for k in range(space.dim) if k != j]
    inv = np.linalg.pinv(info[np.ix_(others, others)]) if others else np.zeros((0, 0))
    slope = -inv @ info[others, j] if others else None
    schur = float(info[j, j] - (info[j, others] @ inv @ info[others, j] if others else 0.0))
    half = PROFILE_THRESHOLD**0.5 / np.sqrt(schur) if schur > 0 else float("inf")
    grid = profile_grid(space.log_lower[j], space.log_upper[j], x_best[j], half, n_points)
    bin_width = 0.5 * (space.log_upper[j] - space.log_lower[j]) / (n_points - 1)
    points: dict[float, tuple[float, FloatArray]] = {
        float(x_best[j]): (objective(x_best), x_best[others].copy())
    }
    for side in (grid[grid > x_best[j]], grid[grid < x_best[j]][::-1]):
        path = [(float(x_best[j]), x_best[others].copy())]
        for t in side:
            (t1, y1) = path[-1]
            if len(path) >= 2:  # secant along the ridge walked so far: follows a curved ridge
                (t0, y0) = path[-2]
                start = y1 + (y1 - y0) * (t - t1) / (t1 - t0)
            else:
                start = y1 + (slope * (t - t1) if slope is not None else 0.0)
            start = _better_start(objective, j, t, others, start, bin_width)
            value, y = _minimise_others(
                objective, j, t, others, start, max_evaluations, simplex_size
            )
            points[float(t)] = (value, y)
            path.append((float(t), y))
    ts = np.array(sorted(points))
    values = np.array([points[t][0] for t in ts])
    xs = []
    for t in ts:
        full = np.empty(space.dim)
        full[j] = t
        full[others] = points[float(t)][1]
        xs.append(tuple(full.tolist()))
    interval, bounded = _interval(ts, values, objective.best.objective)
    dev = tuple(objective.evaluate(np.asarray(x)).deviance for x in xs)
    raw = Profile(
        space.names[j],
        "profile",
        tuple(ts.tolist()),
        tuple(values.tolist()),
        dev,
        tuple(xs),
        interval,
        bounded,
        window=0.5 * bin_width,
    )
    return rescore(raw, objective)


def _better_start(
    objective: CRNObjective,
    j: int,
    t: float,
    others: list[int],
    start: FloatArray,
    bin_width: float,
) -> FloatArray:
    """``start``, or the other coordinates of the best point evaluated within ``bin_width`` of
    ``t`` if that is better there: another branch of the ridge found by the Sobol stage."""
    near = [e for e in objective.history if abs(e.x[j] - t) <= bin_width]
    if not near:
        return start
    candidate = min(near, key=lambda e: e.objective).x[others]

    def at(y: FloatArray) -> float:
        x = np.empty(objective.space.dim)
        x[j], x[others] = t, y
        return objective(x)

    return candidate if at(candidate) < at(start) else start


def _minimise_others(
    objective: CRNObjective,
    j: int,
    t: float,
    others: list[int],
    start: FloatArray,
    max_evaluations: int,
    simplex_size: float,
) -> tuple[float, FloatArray]:
    space = objective.space

    def full(y: FloatArray) -> FloatArray:
        x = np.empty(space.dim)
        x[j] = t
        x[others] = y
        return space.clip(x)

    if not others:
        return objective(full(np.zeros(0))), np.zeros(0)
    lo, hi = space.log_lower[others], space.log_upper[others]
    res = nelder_mead(
        lambda y: objective(full(y)),
        start,
        lo,
        hi,
        simplex_size=simplex_size,
        max_evaluations=max_evaluations,
        xatol_fraction=XATOL_FRACTION / 2,
    )
    return float(res.fun), np.clip(np.asarray(res.x), lo, hi)


def direction_slice(
    objective: CRNObjective, x_best: FloatArray, direction: Direction, n_points: int
) -> Profile:
    """The objective on the line x_best + t v across the box (no re-optimisation)."""
    space = objective.space
    v = np.asarray(direction.exponents)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(np.abs(v) > 1e-12, (space.log_lower - x_best) / v, -np.inf)
        b = np.where(np.abs(v) > 1e-12, (space.log_upper - x_best) / v, np.inf)
    t_lo, t_hi = float(np.max(np.minimum(a, b))), float(np.min(np.maximum(a, b)))
    ts = np.unique(np.concatenate([np.linspace(t_lo, t_hi, n_points), [0.0]]))
    xs = [space.clip(x_best + t * v) for t in ts]
    evaluations = [objective.evaluate(x) for x in xs]
    values = np.array([e.objective for e in evaluations])
    interval, bounded = _interval(ts, values, objective.best.objective)
    return Profile(
        direction.name,
        "slice",
        tuple(ts.tolist()),
        tuple(values.tolist()),
        tuple(e.deviance for e in evaluations),
        tuple(tuple(x.tolist()) for x in xs),
        interval,
        bounded,
    )
