"""``mqr-discover explain``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from .._io import check_output
from ..explanation._settings import FIGURE_FILE, JSON_FILE, REPORT_FILE, ExplainSettings
from ._common import echo_summary, force_option, out_option, seed_option, threads_option

_DEFAULTS = ExplainSettings()


@click.command("explain")
@click.option(
    "--data",
    type=click.Path(path_type=Path),
    multiple=True,
    required=True,
    help="Dataset directory (repeatable). Models are trained on the first one, at one field, "
    "and scored on every other (dataset, field).",
)
@click.option(
    "--train-field-mT",
    "train_field_mT",
    type=click.FloatRange(min=0, min_open=True),
    default=_DEFAULTS.train_field_mT,
    help="Field B0 [mT] of the first dataset to train on (default: its most common field).",
)
@click.option(
    "--n-boot",
    type=click.IntRange(min=1),
    default=_DEFAULTS.n_boot,
    show_default=True,
    help="Bootstrap resamples of the onset threshold pi_omega*.",
)
@seed_option("Seed of the split, the models and the bootstrap.")
@threads_option()
@force_option
@out_option(f"Output directory: {REPORT_FILE}, {JSON_FILE}, {FIGURE_FILE}.", required=True)
def explain(**opts: Any) -> None:
    """Why rollers go against the field: collapse of the anomalous rate onto the dimensionless
    groups, the onset pi_omega*, a short rule, and raw vs groups models across fields."""
    from ..explanation import explain as run

    check_output(opts["out"], force=opts["force"], input_paths=list(opts["data"]))
    settings = ExplainSettings(train_field_mT=opts["train_field_mT"], n_boot=opts["n_boot"])
    result = run(list(opts["data"]), settings, seed=opts["seed"])
    out = result.save(opts["out"], force=opts["force"])
    echo_summary(result.summary())
    for name in (REPORT_FILE, JSON_FILE, FIGURE_FILE):
        click.echo(f"{name:<13} {out / name}")
