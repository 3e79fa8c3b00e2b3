"""``mqr-discover calibrate``: search, identifiability, final check, outputs."""

from __future__ import annotations

import dataclasses
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from reference_model import CampaignDesign, RollerParameters, SimulationSettings

from .._io import atomic_directory, check_output
from ._check import CheckResult, check
from ._objective import CRNObjective, Evaluation, FloatArray, ParameterSpace
from ._profile import (
    PROFILE_THRESHOLD,
    Direction,
    Profile,
    direction_slice,
    directions,
    fisher_information,
    profile,
    rescore,
)
from ._search import refine, search
from ._target import Target

#: Default bounds of each mobility [1/(N m s)]: 0.25–4 times the common value 5e13.
MOBILITY_BOUNDS = (1.25e13, 2e14)


@dataclass(frozen=True)
class CalibrationSettings:
    """What to fit and how hard to look.

    Attributes
    ----------
    mu_r_bounds, mu_perp_bounds, mu_t_bounds : tuple of float
        Bounds of each mobility [1/(N m s)]; equal bounds fix it at that value.
    fit_field : bool
        Also fit the field magnitude B0, within ``field_bounds_T``.
    field_bounds_T : tuple of float
        Bounds of B0 [T].
    base : RollerParameters
        Radius, and the field when it is not fitted.
    log_uniform_moment : bool
        Draw ‖m0‖ log-uniformly instead of uniformly (the moment distribution of the campaign).
    n_per_frequency : int
        Simulated rollers per frequency in the fixed set of the search.
    n_sobol : int
        Points of the global Sobol stage (rounded up to a power of 2).
    n_starts : int
        Local refinements, each from one of the best distinct Sobol points.
    local_evaluations : int
        Evaluations per local refinement.
    profile_points : int
        Profile grid points across each parameter's bounds (plus up to 2 near the best point).
    profile_evaluations : int
        Evaluations per profile point (the other parameters re-optimised).
    slice_points : int
        Points per slice along an eigen-direction.
    fisher_step : float
        Finite-difference step of the Fisher information [natural-log units].
    polish_n_per_frequency : int
        Rollers per frequency of the larger fixed set on which the best point is refined last
        (its estimate is then less fitted to the noise of the search's rollers); 0 skips it.
    polish_evaluations : int
        Evaluations of that refinement.
    check_n_per_frequency : int
        Fresh rollers per frequency in the final check.
    dt_factor : int
        The final check also runs at dt / dt_factor.
    seed : int
        Seed of the search's rollers and of the Sobol scrambling.
    check_seed : int or None
        Seed of the fresh rollers of the check (default ``seed + 1``).
    simulation : SimulationSettings
        Scheme, dt [s], duration [s], label rule.
    n_threads : int or None
        Worker threads (default all cores); results do not depend on it.
    """

    mu_r_bounds: tuple[float, float] = MOBILITY_BOUNDS
    mu_perp_bounds: tuple[float, float] = MOBILITY_BOUNDS
    mu_t_bounds: tuple[float, float] = MOBILITY_BOUNDS
    fit_field: bool = False
    field_bounds_T: tuple[float, float] = (8e-3, 14e-3)
    base: RollerParameters = field(default_factory=RollerParameters)
    log_uniform_moment: bool = False
    n_per_frequency: int = 2000
    n_sobol: int = 64
    n_starts: int = 2
    local_evaluations: int = 50
    profile_points: int = 7
    profile_evaluations: int = 6
    slice_points: int = 7
    fisher_step: float = 0.1
    polish_n_per_frequency: int = 8000
    polish_evaluations: int = 20
    check_n_per_frequency: int = 10_000
    dt_factor: int = 4
    seed: int = 0
    check_seed: int | None = None
    simulation: SimulationSettings = field(default_factory=SimulationSettings)
    n_threads: int | None = None

    def __post_init__(self) -> None:
        for name in ("n_per_frequency", "n_sobol", "n_starts", "check_n_per_frequency"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1")
        if self.polish_n_per_frequency < 0 or self.polish_evaluations < 0:
            raise ValueError("polish_n_per_frequency and polish_evaluations must be >= 0")
        if self.local_evaluations < 0 or self.profile_evaluations < 1:
            raise ValueError("local_evaluations must be >= 0 and profile_evaluations >= 1")
        if self.profile_points < 3 or self.slice_points < 3:
            raise ValueError("profile_points and slice_points must be >= 3")
        if not (math.isfinite(self.fisher_step) and self.fisher_step > 0):
            raise ValueError("fisher_step must be positive")
        if self.dt_factor < 2:
            raise ValueError("dt_factor must be >= 2")
        for name in ("mu_r_bounds", "mu_perp_bounds", "mu_t_bounds", "field_bounds_T"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise ValueError(f"{name} must satisfy 0 < low <= high, got {lo}, {hi}")
        if self.check_seed is not None and self.check_seed == self.seed:
            raise ValueError("check_seed must differ from seed (the check needs fresh rollers)")

    @property
    def fresh_seed(self) -> int:
        """Seed of the final check's rollers."""
        return self.seed + 1 if self.check_seed is None else self.check_seed

    def space(self) -> ParameterSpace:
        """The free parameters with their bounds; fixed ones go into the base parameters."""
        bounds = {
            "mu_r": self.mu_r_bounds,
            "mu_perp": self.mu_perp_bounds,
            "mu_t": self.mu_t_bounds,
        }
        if self.fit_field:
            bounds["field_T"] = self.field_bounds_T
        free = {k: b for k, b in bounds.items() if b[0] < b[1]}
        fixed = {k: b[0] for k, b in bounds.items() if b[0] == b[1]}
        return ParameterSpace(
            names=tuple(free),
            lower=tuple(b[0] for b in free.values()),
            upper=tuple(b[1] for b in free.values()),
            base=self.base.replace(**fixed),
        )


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Everything ``calibrate`` found.

    Attributes
    ----------
    target : Target
    space : ParameterSpace
    settings : CalibrationSettings
    best : Evaluation
        The best point on the search's rollers (the profiles and directions refer to it).
    final : Evaluation
        The calibrated point: ``best`` refined on the larger polishing set (or ``best``).
    final_n_per_frequency : int
        Rollers per frequency behind ``final``.
    parameters : RollerParameters
        The calibrated parameters (SI).
    information : ndarray, shape (dim, dim)
        Fisher information at the best point [1/ln-unit²].
    directions : tuple of Direction
        Its eigen-directions, best determined first.
    profiles : tuple of Profile
        One per free parameter.
    slices : tuple of Profile
        One per eigen-direction.
    evaluated_x : ndarray, shape (E, dim)
        Every point simulated on the search's rollers [natural logs of the parameters].
    evaluated_objective : ndarray, shape (E,)
        Its objective.
    check : CheckResult
    wall_time_s : float
    stage_times_s : tuple of (str, float)
        Wall time of each stage [s].
    n_evaluations : int
        Parameter points simulated on the search's rollers.
    n_rollers_simulated : int
    path : Path or None
        The output directory, once written.
    """

    target: Target
    space: ParameterSpace
    settings: CalibrationSettings
    best: Evaluation
    final: Evaluation
    final_n_per_frequency: int
    parameters: RollerParameters
    information: FloatArray
    directions: tuple[Direction, ...]
    profiles: tuple[Profile, ...]
    slices: tuple[Profile, ...]
    evaluated_x: FloatArray
    evaluated_objective: FloatArray
    check: CheckResult
    wall_time_s: float
    stage_times_s: tuple[tuple[str, float], ...]
    n_evaluations: int
    n_rollers_simulated: int
    path: Path | None = None

    @property
    def confidence_set(self) -> FloatArray:
        """Evaluated points within the 95 % threshold of the best, shape (K, dim) [ln units].

        Together with the profiles this shows the ridge: the parameter sets the target cannot
        tell apart from the best one.
        """
        keep = self.evaluated_objective <= self.best.objective + PROFILE_THRESHOLD
        return self.evaluated_x[keep]  # type: ignore[no-any-return]

    def parameter_range(self, j: int) -> tuple[float, float]:
        """95 % range of free parameter ``j`` [SI]: its profile interval joined with the range of
        the confidence set."""
        xs = np.concatenate([self.confidence_set[:, j], self.profiles[j].interval])
        return (float(np.exp(np.nanmin(xs))), float(np.exp(np.nanmax(xs))))

    def determined(self, j: int) -> bool:
        """Free parameter ``j`` is pinned inside its bounds: its profile rises above the threshold
        on both sides and no accepted point reaches a bound."""
        lo, hi = self.parameter_range(j)
        width = (
            0.5
            * (self.space.log_upper[j] - self.space.log_lower[j])
            / (self.settings.profile_points - 1)
        )
        inside = (
            math.log(lo) > self.space.log_lower[j] + width
            and math.log(hi) < self.space.log_upper[j] - width
        )
        return bool(self.profiles[j].bounded and inside)

    @property
    def undetermined(self) -> tuple[Direction, ...]:
        """Directions the target does not pin down inside the bounds."""
        return tuple(d for d in self.directions if not d.determined)


def run_calibration(
    target: Target,
    settings: CalibrationSettings,
    *,
    progress: Callable[[str], object] | None = None,
) -> CalibrationResult:
    """Fit the free parameters to ``target`` (no files written; see :func:`calibrate`).

    Stages: a Sobol design and Nelder–Mead refinements on one fixed set of rollers; the Fisher
    information and its eigen-directions at the best point; profiles of each parameter and slices
    along each direction; a final check on fresh rollers at dt and dt / ``dt_factor``.
    """
    say = progress or (lambda _msg: None)
    start = time.perf_counter()
    times: list[tuple[str, float]] = []
    space = settings.space()
    design = CampaignDesign(
        fields_mT=(settings.base.default_field_mT,),
        n_per_frequency=settings.n_per_frequency,
        log_uniform_moment=settings.log_uniform_moment,
    )
    objective = CRNObjective(
        target, space, design, settings.seed, settings.simulation, settings.n_threads
    )

    def stage(name: str, t0: float) -> float:
        now = time.perf_counter()
        times.append((name, round(now - t0, 3)))
        say(
            f"{name}: {now - t0:.1f} s, {objective.n_evaluations} evaluations, "
            f"best objective {objective.best.objective:.3g}"
        )
        return now

    t = time.perf_counter()
    search(
        objective,
        n_sobol=settings.n_sobol,
        n_starts=settings.n_starts,
        max_evaluations=settings.local_evaluations,
        seed=settings.seed,
    )
    t = stage("search", t)
    x0 = objective.best.x
    info = fisher_information(objective, x0, settings.fisher_step)
    dirs = directions(objective, x0, info)
    profiles = [
        profile(objective, x0, info, j, settings.profile_points, settings.profile_evaluations)
        for j in range(space.dim)
    ]
    slices = [direction_slice(objective, x0, d, settings.slice_points) for d in dirs]
    t = stage("profiles", t)
    best = objective.best
    if not np.allclose(best.x, x0):  # a profile found a better point: recompute there
        info = fisher_information(objective, best.x, settings.fisher_step)
        dirs = directions(objective, best.x, info)
        best = objective.best
    profiles = [rescore(p, objective) for p in profiles]
    slices = [rescore(s, objective) for s in slices]
    final, final_n, n_polish = _polish(objective, best, design, settings)
    if n_polish:
        say(f"polish on {final_n} rollers per frequency: objective {final.objective:.3g}")
        t = stage("polish", t)
    params = space.parameters(final.x)
    checked = check(
        objective,
        params,
        seed=settings.fresh_seed,
        n_per_frequency=settings.check_n_per_frequency,
        dt_factor=settings.dt_factor,
    )
    stage("check", t)
    return CalibrationResult(
        target=target,
        space=space,
        settings=settings,
        best=best,
        final=final,
        final_n_per_frequency=final_n,
        parameters=params,
        information=info,
        directions=dirs,
        profiles=tuple(profiles),
        slices=tuple(slices),
        evaluated_x=np.array([e.x for e in objective.history]),
        evaluated_objective=np.array([e.objective for e in objective.history]),
        check=checked,
        wall_time_s=round(time.perf_counter() - start, 3),
        stage_times_s=tuple(times),
        n_evaluations=objective.n_evaluations + n_polish,
        n_rollers_simulated=objective.n_rollers_simulated,
    )


def _polish(
    objective: CRNObjective,
    best: Evaluation,
    design: CampaignDesign,
    settings: CalibrationSettings,
) -> tuple[Evaluation, int, int]:
    """Refine the best point on a larger fixed set of rollers, so that the estimate is less
    fitted to the search set's noise; returns the final point, its rollers per frequency and
    the evaluations it took (0 when the settings skip this stage)."""
    n = settings.polish_n_per_frequency
    if n <= settings.n_per_frequency or settings.polish_evaluations <= 0:
        return best, settings.n_per_frequency, 0
    big = CRNObjective(
        objective.target,
        objective.space,
        dataclasses.replace(design, n_per_frequency=n),
        settings.seed,
        settings.simulation,
        settings.n_threads,
    )
    final = refine(big, best.x, settings.polish_evaluations, simplex_size=0.03)
    objective.n_rollers_simulated += big.n_rollers_simulated
    return final, n, big.n_evaluations


def calibrate(
    target: Target,
    out: str | os.PathLike[str],
    settings: CalibrationSettings | None = None,
    *,
    force: bool = False,
    progress: Callable[[str], object] | None = None,
    command: str | None = None,
) -> CalibrationResult:
    """Calibrate and write ``out/calibration.json`` and ``out/calibration.png`` atomically.

    ``calibration.json`` has a top-level ``"parameters"`` object in SI, so that
    ``generate --parameters out/calibration.json`` simulates the calibrated model.

    Raises
    ------
    FileExistsError
        If ``out`` exists and ``force`` is false (checked before any simulation).
    ValueError
        For inconsistent settings.
    """
    from ._report import plot_calibration, write_json

    settings = settings or CalibrationSettings()
    out = check_output(out, force=force)
    result = run_calibration(target, settings, progress=progress)
    with atomic_directory(out, force=force) as staging:
        write_json(result, staging / "calibration.json", command=command)
        plot_calibration(result, staging / "calibration.png")
    return CalibrationResult(**{**result.__dict__, "path": out})
