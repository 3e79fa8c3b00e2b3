"""``mqr-discover calibrate``: search, identifiability, final check, outputs."""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable

import numpy as np

from reference_model import CampaignDesign, InitialConditions, InputError, largest_stable_dt

from .._io import check_output
from .._resources import check_memory
from ._check import check
from ._objective import CRNObjective, Evaluation, ParameterSpace
from ._profile import (
    direction_slice,
    directions,
    fisher_information,
    profile,
    rescore,
)
from ._result import CalibrationResult
from ._search import refine, search
from ._settings import CalibrationSettings
from ._target import Target


def parameter_space(settings: CalibrationSettings) -> ParameterSpace:
    """The free parameters with their bounds; fixed ones (equal bounds) go into the base."""
    bounds = settings.bounds
    free = {k: b for k, b in bounds.items() if b[0] < b[1]}
    fixed = {k: b[0] for k, b in bounds.items() if b[0] == b[1]}
    return ParameterSpace(
        names=tuple(free),
        lower=tuple(b[0] for b in free.values()),
        upper=tuple(b[1] for b in free.values()),
        base=settings.base.replace(**fixed),
    )


#: The fastest corner of the box may need a step at most this many times finer than the
#: scheme's dt: beyond it one evaluation takes minutes, and the box is almost surely a mistake.
MAX_STEP_REFINEMENT = 100
#: Memory of one simulated roller in the fixed sets (initial state, labels, fractions) [bytes],
#: generous.
BYTES_PER_ROLLER = 512


def check_sizes(settings: CalibrationSettings, n_frequencies: int) -> None:
    """Before any simulation: the roller sets fit in memory (InputError naming the option)."""
    for option, n in (
        ("--n-per-frequency", settings.n_per_frequency),
        ("--polish-n-per-frequency", settings.polish_n_per_frequency),
        ("--check-n-per-frequency", settings.check_n_per_frequency),
    ):
        check_memory(n * n_frequencies, BYTES_PER_ROLLER, what="simulated rollers", option=option)


def check_box(space: ParameterSpace, design: CampaignDesign, settings: CalibrationSettings) -> None:
    """Before any simulation: the design's fastest-turning roller can be simulated at the upper
    corner of the box (InputError naming the options to change)."""
    corner = space.parameters(np.asarray(space.log_upper))
    fastest = InitialConditions.from_arrays(
        frequency_hz=max(design.frequencies_hz),
        m0_Am2=[[0.0, 0.0, design.moment_range_Am2[1]]],
        v0_um_s=design.speed_range_um_s[1],
        psi_deg=0.0,
        field_mT=corner.default_field_mT,
    )
    dt = settings.simulation.dt
    shown = ", ".join(
        [f"{n} {getattr(corner, n):.3g}" for n in space.names if n != "field_T"]
        + [f"B0 {corner.default_field_mT:.3g} mT"]
    )
    try:
        needed = largest_stable_dt(fastest, corner, settings.simulation)
    except InputError:
        needed = 0.0
    if needed * MAX_STEP_REFINEMENT < dt:
        raise InputError(
            f"at the upper bounds ({shown}) rollers turn too fast to simulate with a step near "
            f"dt {dt:g} s (at most {MAX_STEP_REFINEMENT}x finer): lower the upper bounds "
            "(--bounds-roll, --bounds-slide, --bounds-translate, --field-bounds-mT) or --field-mT"
        )


def run_calibration(
    target: Target,
    settings: CalibrationSettings,
    *,
    progress: Callable[[str], object] | None = None,
    command: str | None = None,
) -> CalibrationResult:
    """Fit the free parameters to ``target`` (no files written; see :func:`calibrate`).

    Stages: a Sobol design and Nelder–Mead refinements on one fixed set of rollers; the Fisher
    information and its eigen-directions at the best point; profiles of each parameter and slices
    along each direction; a final check on fresh rollers at dt and dt / ``dt_factor``.
    """
    say = progress or (lambda _msg: None)
    start = time.perf_counter()
    times: list[tuple[str, float]] = []
    space = parameter_space(settings)
    check_sizes(settings, len(target.frequencies_hz))
    design = CampaignDesign(
        frequencies_hz=target.frequencies_hz,
        fields_mT=(settings.base.default_field_mT,),
        n_per_frequency=settings.n_per_frequency,
        log_uniform_moment=settings.log_uniform_moment,
        orientation=settings.orientation,
    )
    check_box(space, design, settings)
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
        simplex_size=settings.simplex_size,
    )
    t = stage("search", t)
    x0 = objective.best.x
    info = fisher_information(objective, x0, settings.fisher_step)
    dirs = directions(objective, x0, info)
    profiles = [
        profile(
            objective,
            x0,
            info,
            j,
            settings.profile_points,
            settings.profile_evaluations,
            settings.profile_simplex_size,
        )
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
        command=command,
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
    final = refine(
        big, best.x, settings.polish_evaluations, simplex_size=settings.polish_simplex_size
    )
    objective.n_rollers_simulated += big.n_rollers_simulated
    return final, n, big.n_evaluations


def calibrate(
    target: Target,
    settings: CalibrationSettings | None = None,
    *,
    out: str | os.PathLike[str] | None = None,
    force: bool = False,
    progress: Callable[[str], object] | None = None,
    command: str | None = None,
) -> CalibrationResult:
    """Calibrate the model to ``target``; with ``out``, also write the result there.

    Parameters
    ----------
    target : Target
        Observed label counts (:func:`read_target`).
    settings : CalibrationSettings, optional
        What to fit and how hard to look.
    out : path, optional
        Directory for ``calibration.json`` and ``calibration.png``
        (:meth:`CalibrationResult.save`), checked before any simulation.
    force : bool
        Replace an ``out`` that this tool wrote.
    progress : callable, optional
        Called with one line per stage.
    command : str, optional
        The command line, recorded in ``calibration.json``.

    Raises
    ------
    FileExistsError
        If ``out`` exists and ``force`` is false.
    InputError
        For settings that cannot be simulated, or an ``out`` that may not be written.
    """
    settings = settings or CalibrationSettings()
    if out is not None:
        check_output(out, force=force)
    result = run_calibration(target, settings, progress=progress, command=command)
    if out is not None:
        result.save(out, force=force)
    return result
