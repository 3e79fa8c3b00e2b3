"""``mqr-discover generate``."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Any

import click

from reference_model import DEFAULT_DT_S, SCHEMES

from ..campaign import PRESETS
from ._common import (
    FloatList,
    fail,
    force_option,
    out_option,
    physics_options,
    roller_parameters,
    seed_option,
)


@click.command()
@click.option(
    "--preset",
    type=click.Choice(sorted(PRESETS)),
    default="paper",
    show_default=True,
    help="; ".join(f"{p.name}: {p.description}" for p in PRESETS.values()),
)
@click.option("--frequencies", type=FloatList(), help="Field frequencies [Hz], e.g. 0.2,0.46,1.5.")
@click.option(
    "--field-mT", "field_mT", type=FloatList(), help="Field magnitudes B0 [mT], e.g. 6,11.2,16."
)
@click.option(
    "--n-per-frequency", type=click.IntRange(min=1), help="Rollers per frequency (and B0)."
)
@seed_option("Seed of the random design.")
@click.option(
    "--scheme",
    type=click.Choice(SCHEMES),
    help="rk4: converged RK4 on the continuous ODE (default); paper: the paper's rotate-project.",
)
@click.option(
    "--dt",
    type=click.FloatRange(min=0, min_open=True),
    help=f"Time step [s] (default {DEFAULT_DT_S['rk4']:g} for rk4, {DEFAULT_DT_S['paper']:g} for paper).",
)
@click.option(
    "--duration",
    type=click.FloatRange(min=0, min_open=True),
    help="Simulated time T [s] (preset: 10).",
)
@physics_options
@click.option("--log-uniform-moment", is_flag=True, default=None, help="Draw |m0| log-uniformly.")
@click.option(
    "--initial-conditions",
    type=click.Path(dir_okay=False, path_type=Path),
    help="CSV/Parquet of rollers to simulate (frequency_hz, m0_x_Am2, m0_y_Am2, m0_z_Am2, "
    "v0_um_s, psi_deg; optional roller_id, field_mT) instead of the random design.",
)
@click.option(
    "--keep-trajectories",
    type=click.IntRange(min=0),
    help="Trajectories kept per frequency (half anomalous where there are any).",
)
@click.option(
    "--trajectory-interval",
    type=click.FloatRange(min=0, min_open=True),
    help="Interval of kept trajectories [s] (default: the 0.01 s label interval).",
)
@click.option("--threads", type=click.IntRange(min=1), help="Worker threads (default: all cores).")
@force_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
@out_option("Dataset directory to write.", required=True)
def generate(**opts: Any) -> None:
    """Simulate a campaign of rollers and write a dataset directory (DESIGN §4)."""
    from ..campaign import format_counts
    from ..campaign import generate as run

    try:
        preset = PRESETS[opts["preset"]].with_overrides(
            frequencies_hz=opts["frequencies"],
            fields_mT=opts["field_mT"],
            n_per_frequency=opts["n_per_frequency"],
            log_uniform_moment=opts["log_uniform_moment"],
            scheme=opts["scheme"],
            dt_s=opts["dt"],
            duration_s=opts["duration"],
            keep_per_frequency=opts["keep_trajectories"],
            trajectory_interval_s=opts["trajectory_interval"],
        )
        params = roller_parameters(opts)
        summary = run(
            opts["out"],
            preset,
            params=params,
            initial_conditions=opts["initial_conditions"],
            seed=opts["seed"],
            n_threads=opts["threads"],
            force=opts["force"],
            progress=not opts["quiet"],
            command=shlex.join(["mqr-discover", *sys.argv[1:]]),
        )
    except (ValueError, FileExistsError) as exc:
        fail(str(exc))
    click.echo(format_counts(summary.counts))
    click.echo(
        f"{summary.n_rollers} rollers simulated in {summary.wall_time_s:.2f} s -> {summary.path}"
        + (f" (figure: {summary.figure})" if summary.figure else "")
    )
