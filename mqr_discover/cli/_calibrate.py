"""``mqr-discover calibrate``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from reference_model import (
    DEFAULT_DT_S,
    MT_PER_T,
    SCHEMES,
    UM_PER_M,
    InputError,
    RollerParameters,
    SimulationSettings,
)

from ..calibration._settings import FIELD_BOUNDS_T, MOBILITY_BOUNDS, CalibrationSettings
from ._common import (
    SEED,
    FloatList,
    command_line,
    echo_summary,
    force_option,
    given_besides,
    orientation_option,
    out_option,
    radius_m,
    seed_option,
    threads_option,
)

_POSITIVE = click.FloatRange(min=0, min_open=True)
_DEFAULTS = CalibrationSettings()
_PARAMETERS = RollerParameters()
_FIELD_BOUNDS_MT = tuple(b * MT_PER_T for b in FIELD_BOUNDS_T)


def _bounds(value: tuple[float, ...] | None, flag: str) -> tuple[float, float] | None:
    if value is None:
        return None
    if len(value) != 2:
        raise click.BadParameter(f"takes two numbers LOW,HIGH, got {len(value)}", param_hint=flag)
    return (value[0], value[1])


def _bounds_option(flag: str, what: str) -> Any:
    low, high = MOBILITY_BOUNDS
    return click.option(
        flag,
        type=FloatList(),
        help=f"Bounds LOW,HIGH of {what} [1/(N m s)] (default {low:g},{high:g}); LOW = HIGH "
        "fixes it.",
    )


def _count_option(flag: str, name: str, minimum: int, text: str) -> Any:
    """An integer option whose default is the :class:`CalibrationSettings` field ``name``."""
    return click.option(
        flag,
        name,
        type=click.IntRange(min=minimum),
        default=getattr(_DEFAULTS, name),
        show_default=True,
        help=text,
    )


@click.command()
@click.option(
    "--target",
    help="CSV of observed label counts (statistic, frequencies_hz, count, n_rollers[, peak, "
    "note]); 'paper' is the seed paper's reported statistics (mqr_discover/data/paper_target.csv).",
)
@click.option(
    "--tracks",
    "tracks_dirs",
    multiple=True,
    type=click.Path(file_okay=False, path_type=Path),
    help="Instead of --target: a tracks --infer output directory (repeat for several "
    "recordings); fits mu_perp/mu_r and mu_t/mu_r jointly with every particle's state, mu_r held "
    "at the tracks' own value (tracks fix ratios only). Of the other options only --out, "
    "--force, --seed and --quiet apply.",
)
@out_option("Directory to write (calibration.json, calibration.png).", required=True)
@_bounds_option("--bounds-roll", "the rolling mobility mu_r")
@_bounds_option("--bounds-slide", "the sliding mobility mu_perp")
@_bounds_option("--bounds-translate", "the tangential mobility mu_t")
@click.option("--fit-field", is_flag=True, help="Also fit the field magnitude B0.")
@click.option(
    "--field-bounds-mT",
    "field_bounds_mT",
    type=FloatList(),
    help=f"Bounds of B0 [mT] (default {_FIELD_BOUNDS_MT[0]:g},{_FIELD_BOUNDS_MT[1]:g}).",
)
@click.option(
    "--field-mT",
    "field_mT",
    type=_POSITIVE,
    help=f"B0 when not fitted [mT] (default {_PARAMETERS.default_field_mT:g}).",
)
@click.option(
    "--radius-um",
    type=_POSITIVE,
    help=f"Particle radius a [um] (default {_PARAMETERS.radius_m * UM_PER_M:g}).",
)
@click.option(
    "--log-uniform-moment", is_flag=True, help="Draw |m0| log-uniformly (default uniform)."
)
@orientation_option(_DEFAULTS.orientation, what="the calibration's campaign")
@_count_option(
    "--n-per-frequency",
    "n_per_frequency",
    1,
    "Rollers per frequency in the one fixed set the search simulates.",
)
@_count_option(
    "--sobol-points", "n_sobol", 1, "Points of the global Sobol stage (rounded up to a power of 2)."
)
@_count_option(
    "--starts", "n_starts", 1, "Local Nelder-Mead refinements from the best distinct Sobol points."
)
@_count_option("--local-evaluations", "local_evaluations", 0, "Evaluations per local refinement.")
@_count_option(
    "--profile-points",
    "profile_points",
    3,
    "Profile grid points across each parameter's bounds (plus up to 2 near the best).",
)
@_count_option(
    "--profile-evaluations",
    "profile_evaluations",
    1,
    "Evaluations per profile point (re-optimising the other parameters).",
)
@_count_option(
    "--polish-n-per-frequency",
    "polish_n_per_frequency",
    0,
    "Rollers per frequency of the larger fixed set the best point is refined on last (0: skip).",
)
@_count_option(
    "--polish-evaluations", "polish_evaluations", 0, "Evaluations of that last refinement."
)
@_count_option(
    "--check-n-per-frequency",
    "check_n_per_frequency",
    1,
    "Fresh rollers per frequency in the final check.",
)
@_count_option("--dt-factor", "dt_factor", 2, "The final check also runs at dt / this factor.")
@click.option(
    "--scheme",
    type=click.Choice(SCHEMES),
    default=_DEFAULTS.simulation.scheme,
    show_default=True,
    help="Integration scheme.",
)
@click.option(
    "--dt",
    type=_POSITIVE,
    help=f"Time step [s] (default {DEFAULT_DT_S['rk4']:g} for rk4, {DEFAULT_DT_S['paper']:g} for paper).",
)
@seed_option("Seed of the search's rollers and of the Sobol design.")
@click.option(
    "--check-seed",
    type=SEED,
    help="Seed of the check's fresh rollers (default: seed + 1).",
)
@threads_option(pass_value=True)
@force_option
@click.option("--quiet", is_flag=True, help="No stage messages on stderr.")
def calibrate(**opts: Any) -> None:
    """Fit the mobilities (and optionally B0) to observed label counts; show what stays open."""
    if opts["tracks_dirs"]:
        _calibrate_tracks(opts)
        return
    if opts["target"] is None:
        raise InputError("give --target (label statistics) or --tracks (tracks --infer outputs)")
    from ..calibration import calibrate as run
    from ..calibration import read_target

    base = _PARAMETERS
    if opts["radius_um"] is not None:
        base = base.replace(radius_m=radius_m(opts["radius_um"]))
    if opts["field_mT"] is not None:
        base = base.replace(field_T=opts["field_mT"] / MT_PER_T)
    field_bounds = _bounds(opts["field_bounds_mT"], "--field-bounds-mT") or _FIELD_BOUNDS_MT
    settings = CalibrationSettings(
        mu_r_bounds=_bounds(opts["bounds_roll"], "--bounds-roll") or MOBILITY_BOUNDS,
        mu_perp_bounds=_bounds(opts["bounds_slide"], "--bounds-slide") or MOBILITY_BOUNDS,
        mu_t_bounds=_bounds(opts["bounds_translate"], "--bounds-translate") or MOBILITY_BOUNDS,
        fit_field=opts["fit_field"],
        field_bounds_T=(field_bounds[0] / MT_PER_T, field_bounds[1] / MT_PER_T),
        base=base,
        log_uniform_moment=opts["log_uniform_moment"],
        orientation=opts["orientation"],
        n_per_frequency=opts["n_per_frequency"],
        n_sobol=opts["n_sobol"],
        n_starts=opts["n_starts"],
        local_evaluations=opts["local_evaluations"],
        profile_points=opts["profile_points"],
        profile_evaluations=opts["profile_evaluations"],
        polish_n_per_frequency=opts["polish_n_per_frequency"],
        polish_evaluations=opts["polish_evaluations"],
        check_n_per_frequency=opts["check_n_per_frequency"],
        dt_factor=opts["dt_factor"],
        seed=opts["seed"],
        check_seed=opts["check_seed"],
        simulation=SimulationSettings(scheme=opts["scheme"], dt_s=opts["dt"]),
        n_threads=opts["threads"],
    )
    result = run(
        read_target(opts["target"]),
        settings,
        out=opts["out"],
        force=opts["force"],
        progress=None if opts["quiet"] else (lambda m: click.echo(m, err=True)),
        command=command_line(),
    )
    echo_summary(result.summary())
    click.echo(f"-> {opts['out']}/calibration.json, calibration.png")


#: The options that apply to ``calibrate --tracks``; any other given with it is refused.
_TRACKS_OPTIONS = frozenset({"tracks_dirs", "out", "force", "seed", "quiet", "threads"})


def _calibrate_tracks(opts: dict[str, Any]) -> None:
    """``calibrate --tracks``: one library call (:func:`calibrate_from_tracks`)."""
    from ..tracks import TracksCalibrationSettings, calibrate_from_tracks

    if opts["target"] is not None:
        raise InputError("--tracks and --target are two calibrations: give one")
    given = given_besides(_TRACKS_OPTIONS)
    if given:
        raise InputError(
            f"{', '.join(given)} does not apply to calibrate --tracks (it takes --tracks, "
            "--out, --force, --seed, --threads and --quiet)"
        )
    result = calibrate_from_tracks(
        opts["tracks_dirs"],
        TracksCalibrationSettings(seed=opts["seed"], n_workers=opts["threads"]),
        progress=None if opts["quiet"] else (lambda m: click.echo(m, err=True)),
        command=command_line(),
    )
    out = result.save(opts["out"], force=opts["force"])
    echo_summary(result.summary())
    for line in dropped_recordings(result.sources, result.particles):
        click.echo(f"mqr-discover: warning: {line}", err=True)
    click.echo(f"-> {out}/calibration.json, calibration.png")


def dropped_recordings(sources: list[str], particles: list[Any]) -> list[str]:
    """A warning for each recording that informs the fit with no particle (all of them left
    out: beyond ``max_particles``, or not fitted within their noise), naming it.

    Parameters
    ----------
    sources : list of str
        The tracks directories, in the order of the recordings.
    particles : list of ParticleOutcome
        Each particle's outcome (``recording``, ``informs``, ``reason``).
    """
    lines = []
    for index, path in enumerate(sources):
        own = [p for p in particles if p.recording == index]
        if any(p.informs for p in own):
            continue
        reasons = sorted({str(p.reason) for p in own if p.reason})
        why = f" ({'; '.join(reasons[:2])})" if reasons else ""
        lines.append(
            f"recording {path} was dropped: none of its {len(own)} particle(s) informs the "
            f"ratios{why}; they rest on the other recordings (calibration.json 'particles')"
        )
    return lines
