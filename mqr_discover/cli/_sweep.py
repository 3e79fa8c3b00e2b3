"""``mqr-discover sweep``."""

from __future__ import annotations

import shlex
import sys
from pathlib import Path
from typing import Any

import click

from ._common import fail, force_option, out_option


@click.command()
@click.option(
    "--grid",
    "grid_file",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="TOML file of the sweep: rollers_per_point, seed and an [axes] table (any of "
    "frequency_hz, field_mT, mobility, mu_r, mu_perp, mu_t, moment_range_Am2, "
    "speed_range_um_s, dt_s); see docs/sweep.md.",
)
@out_option("Sweep directory: created, or resumed if it holds the same grid.", required=True)
@click.option(
    "--scheduler",
    help="Address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: start a "
    "local cluster).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    help="Worker processes of the local cluster, one thread each (default: the cores).",
)
@click.option("--serial", is_flag=True, help="No Dask: simulate the points one by one here.")
@force_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
def sweep(**opts: Any) -> None:
    """Simulate a grid of campaigns (a phase diagram) on Dask; rerun to resume after a crash."""
    from ..sweep import read_grid, run_sweep

    if opts["scheduler"] and (opts["workers"] or opts["serial"]):
        fail("--scheduler cannot be combined with --workers or --serial")
    try:
        grid = read_grid(opts["grid_file"])
        if not opts["quiet"]:
            click.echo(f"{grid.n_points} points x {grid.rollers_per_point} rollers", err=True)
        result = run_sweep(
            grid,
            opts["out"],
            scheduler=opts["scheduler"],
            workers=opts["workers"],
            serial=opts["serial"],
            force=opts["force"],
            progress=not opts["quiet"],
            command=shlex.join(["mqr-discover", *sys.argv[1:]]),
        )
    except (ValueError, FileExistsError) as exc:
        fail(str(exc))
    except KeyboardInterrupt:
        click.echo(
            "mqr-discover: interrupted; finished points are kept, rerun the same command to resume",
            err=True,
        )
        sys.exit(130)
    overall = result.summary["n_anomalous"].sum() / result.summary["n_rollers"].sum()
    line = f"{result.n_computed} points simulated, {result.n_skipped} skipped (already done)"
    if result.n_computed:
        line += (
            f"; {result.n_rollers_computed} rollers in {result.compute_time_s:.2f} s "
            f"({result.rollers_per_s:,.0f} rollers/s, {result.executor})"
        )
    click.echo(line)
    click.echo(
        f"anomalous overall {100 * overall:.2f} % over {result.n_points} points -> {result.path}"
        + (f" (figure: {result.figure})" if result.figure else "")
    )
