"""``mqr-discover calibrate``."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Any

import click

from reference_model import (
    DEFAULT_DT_S,
    MT_PER_T,
    SCHEMES,
    UM_PER_M,
    RollerParameters,
    SimulationSettings,
)

from ._common import FloatList, command_line, fail, force_option, out_option, seed_option

_POSITIVE = click.FloatRange(min=0, min_open=True)


def _bounds(value: tuple[float, ...] | None, name: str) -> tuple[float, float] | None:
    if value is None:
        return None
    if len(value) != 2:
        raise ValueError(f"{name} takes two numbers LOW,HIGH, got {len(value)}")
    return (value[0], value[1])


def _bounds_option(flag: str, what: str) -> Any:
    return click.option(
        flag,
        type=FloatList(),
        help=f"Bounds LOW,HIGH of {what} [1/(N m s)] (default 1.25e13,2e14 = 0.25-4 x 5e13); "
        "LOW = HIGH fixes it.",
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
    help="Bounds of B0 [mT] (default 8,14).",
)
@click.option(
    "--field-mT", "field_mT", type=_POSITIVE, help="B0 when not fitted [mT] (default 11.2)."
)
@click.option("--radius-um", type=_POSITIVE, help="Particle radius a [um] (default 10.8).")
@click.option(
    "--log-uniform-moment", is_flag=True, help="Draw |m0| log-uniformly (default uniform)."
)
@click.option(
    "--n-per-frequency",
    type=click.IntRange(min=1),
    default=2000,
    show_default=True,
    help="Rollers per frequency in the one fixed set the search simulates.",
)
@click.option(
    "--sobol-points",
    type=click.IntRange(min=1),
    default=64,
    show_default=True,
    help="Points of the global Sobol stage (rounded up to a power of 2).",
)
@click.option(
    "--starts",
    type=click.IntRange(min=1),
    default=2,
    show_default=True,
    help="Local Nelder-Mead refinements from the best distinct Sobol points.",
)
@click.option(
    "--local-evaluations",
    type=click.IntRange(min=0),
    default=50,
    show_default=True,
    help="Evaluations per local refinement.",
)
@click.option(
    "--profile-points",
    type=click.IntRange(min=3),
    default=5,
    show_default=True,
    help="Profile grid points across each parameter's bounds (plus up to 2 near the best).",
)
@click.option(
    "--profile-evaluations",
    type=click.IntRange(min=1),
    default=8,
    show_default=True,
    help="Evaluations per profile point (re-optimising the other parameters).",
)
@click.option(
    "--polish-n-per-frequency",
    type=click.IntRange(min=0),
    default=8000,
    show_default=True,
    help="Rollers per frequency of the larger fixed set the best point is refined on last (0: skip).",
)
@click.option(
    "--polish-evaluations",
    type=click.IntRange(min=0),
    default=20,
    show_default=True,
    help="Evaluations of that last refinement.",
)
@click.option(
    "--check-n-per-frequency",
    type=click.IntRange(min=1),
    default=10_000,
    show_default=True,
    help="Fresh rollers per frequency in the final check.",
)
@click.option(
    "--dt-factor",
    type=click.IntRange(min=2),
    default=4,
    show_default=True,
    help="The final check also runs at dt / this factor.",
)
@click.option(
    "--scheme",
    type=click.Choice(SCHEMES),
    default="rk4",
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
    type=click.IntRange(min=0),
    help="Seed of the check's fresh rollers (default: seed + 1).",
)
@click.option("--threads", type=click.IntRange(min=1), help="Worker threads (default: all cores).")
@force_option
@click.option("--quiet", is_flag=True, help="No stage messages on stderr.")
def calibrate(**opts: Any) -> None:
    """Fit the mobilities (and optionally B0) to observed label counts; show what stays open."""
    if opts["tracks_dirs"]:
        _calibrate_tracks(opts)
        return
    if opts["target"] is None:
        fail("give --target (label statistics) or --tracks (tracks --infer outputs)")
    from ..calibrate import MOBILITY_BOUNDS, CalibrationSettings, format_summary, read_target
    from ..calibrate import calibrate as run

    try:
        base = RollerParameters()
        if opts["radius_um"] is not None:
            base = base.replace(radius_m=opts["radius_um"] / UM_PER_M)
        if opts["field_mT"] is not None:
            base = base.replace(field_T=opts["field_mT"] / MT_PER_T)
        field_bounds = _bounds(opts["field_bounds_mT"], "--field-bounds-mT") or (8.0, 14.0)
        settings = CalibrationSettings(
            mu_r_bounds=_bounds(opts["bounds_roll"], "--bounds-roll") or MOBILITY_BOUNDS,
            mu_perp_bounds=_bounds(opts["bounds_slide"], "--bounds-slide") or MOBILITY_BOUNDS,
            mu_t_bounds=_bounds(opts["bounds_translate"], "--bounds-translate") or MOBILITY_BOUNDS,
            fit_field=opts["fit_field"],
            field_bounds_T=(field_bounds[0] / MT_PER_T, field_bounds[1] / MT_PER_T),
            base=base,
            log_uniform_moment=opts["log_uniform_moment"],
            n_per_frequency=opts["n_per_frequency"],
            n_sobol=opts["sobol_points"],
            n_starts=opts["starts"],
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
            opts["out"],
            settings,
            force=opts["force"],
            progress=None if opts["quiet"] else (lambda m: click.echo(m, err=True)),
            command=shlex.join(["mqr-discover", *sys.argv[1:]]),
        )
    except (ValueError, FileExistsError) as exc:
        fail(str(exc))
    click.echo(format_summary(result))
    click.echo(f"-> {result.path}/calibration.json, calibration.png")


def _calibrate_tracks(opts: dict[str, Any]) -> None:
    """``calibrate --tracks``: one library call (:func:`calibrate_from_tracks`)."""
    from reference_model import InputError, check_output

    from ..calibrate._tracks import TracksCalibrationSettings, calibrate_from_tracks

    if opts["target"] is not None:
        fail("--tracks and --target are two calibrations: give one")
    try:
        inputs = [
            d / name
            for d in opts["tracks_dirs"]
            for name in ("manifest.json", "tracks.parquet", "positions.parquet")
        ]
        check_output(opts["out"], force=opts["force"], input_paths=inputs)
        result = calibrate_from_tracks(
            opts["tracks_dirs"],
            TracksCalibrationSettings(seed=opts["seed"]),
            progress=None if opts["quiet"] else (lambda m: click.echo(m, err=True)),
            command=command_line(),
        )
        out = result.save(opts["out"], force=opts["force"])
    except (InputError, FileExistsError) as exc:
        fail(str(exc))
    click.echo(result.summary())
    click.echo(f"-> {out}/calibration.json")
