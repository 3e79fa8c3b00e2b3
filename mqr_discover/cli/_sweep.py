"""``mqr-discover sweep``."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import click

from ..sweep._settings import AXES, SweepSettings
from ._common import (
    Terminated,
    command_line,
    echo_summary,
    fail,
    force_option,
    out_option,
    threads_option,
)

_DEFAULTS = SweepSettings()


@click.command()
@click.option(
    "--grid",
    "grid_file",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="TOML file of the sweep: rollers_per_point, seed and an [axes] table (any of "
    f"{', '.join(AXES)}); see docs/sweep.md.",
)
@out_option("Sweep directory: created, or resumed if it holds the same grid.", required=True)
@click.option(
    "--scheduler",
    default=_DEFAULTS.scheduler,
    help="Address of a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: start a "
    "local cluster).",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=_DEFAULTS.workers,
    help="Worker processes of the local cluster, one thread each (default: the cores; never "
    "more than the points nor the cores).",
)
@click.option(
    "--serial",
    is_flag=True,
    default=_DEFAULTS.serial,
    help="No Dask: simulate the points one by one here.",
)
@threads_option()
@force_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
def sweep(**opts: Any) -> None:
    """Simulate a grid of campaigns (a phase diagram) on Dask; rerun to resume after a crash.

    With --force an existing sweep is replaced only once the new one is complete.
    """
    from ..sweep import run_sweep
    from ..sweep._report import stop_note

    if opts["scheduler"] and (opts["workers"] or opts["serial"]):
        fail("--scheduler cannot be combined with --workers or --serial")
    try:
        settings = SweepSettings(
            scheduler=opts["scheduler"], workers=opts["workers"], serial=opts["serial"]
        )
        result = run_sweep(
            opts["grid_file"],
            opts["out"],
            settings,
            force=opts["force"],
            progress=not opts["quiet"],
            command=command_line(),
        )
    except KeyboardInterrupt as exc:
        click.echo(
            f"mqr-discover: interrupted; {stop_note(getattr(exc, '__notes__', None))}", err=True
        )
        sys.exit(130)
    except Terminated as exc:
        exc.outcome = stop_note(getattr(exc, "__notes__", None))
        raise
    echo_summary(result.summary())
