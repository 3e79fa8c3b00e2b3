"""``mqr-discover relabel``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from .._io import check_output
from ._common import command_line, force_option, out_option, threads_option


@click.command()
@click.option(
    "--data",
    type=click.Path(path_type=Path),
    required=True,
    help="Dataset directory to re-label (written by generate).",
)
@click.option(
    "--label-threshold-deg",
    type=click.FloatRange(min=0),
    required=True,
    help="New straightness threshold [deg]: anomalous if the stored mean turning angle is "
    "above it, regular if below minus it, else straight.",
)
@threads_option()
@force_option
@out_option("Dataset directory to write (the input is never replaced).", required=True)
def relabel(**opts: Any) -> None:
    """Re-label a dataset at another threshold from its stored mean turning angles, without
    re-simulating: roller for roller the labels a fresh campaign with that threshold gives."""
    from .._dataset import load_dataset

    check_output(opts["out"], force=opts["force"], input_paths=[opts["data"]])
    dataset = load_dataset(opts["data"]).relabel(
        opts["label_threshold_deg"], command=command_line()
    )
    dataset.save(opts["out"], force=opts["force"])
    click.echo(dataset.summary())
    click.echo(f"{len(dataset.rollers)} rollers re-labelled -> {opts['out']}")
