"""``mqr-discover predict-anomaly``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from .._io import InputError, check_output
from ..anomaly._settings import DEFAULT_SETTINGS
from ..features import FEATURE_SETS
from ._common import echo_summary, force_option, out_option, seed_option, threads_option

#: What training writes, in the order the command lists it.
_TRAINING_FILES = (
    "model.skops",
    "metrics.json",
    "paper_comparison.md",
    "paper_comparison.json",
    "fig4.png",
)


@click.command("predict-anomaly")
@click.option("--data", type=click.Path(path_type=Path), help="Dataset directory to train on.")
@click.option(
    "--model", type=click.Path(path_type=Path), help="Trained model.skops to predict with."
)
@click.option(
    "--initial-conditions",
    type=click.Path(path_type=Path),
    help="CSV/Parquet of rollers to predict (columns as for generate --initial-conditions).",
)
@click.option(
    "--features",
    type=click.Choice(FEATURE_SETS),
    default=DEFAULT_SETTINGS.features,
    show_default=True,
    help="Training: raw (the six features of Fig. 4) or groups (the dimensionless groups "
    "pi_omega, pi_v, sin2_elevation, computed from the dataset's parameters).",
)
@click.option(
    "--compare-with",
    type=click.Path(path_type=Path),
    multiple=True,
    help="Training: another dataset (e.g. simulated with --parameters "
    "data/calibrated_parameters.json, or with --orientation angles) whose simulation the paper "
    "comparison sets beside this one's, statement by statement; repeatable.",
)
@seed_option("Seed of split and forest.")
@threads_option()
@force_option
@out_option("Training: output directory (required). Prediction: CSV file (default: stdout).")
def predict_anomaly(**opts: Any) -> None:
    """Train a random forest for anomalous motion (--data, --out), or predict with one
    (--model, --initial-conditions [--out FILE.csv]).

    Training writes model.skops, metrics.json, Fig. 4 (fig4.png and one PNG per panel) and the
    paper's Fig. 4 statements against the campaign: paper_comparison.md and
    paper_comparison.json (one entry per statement: status agrees | close | partly | differs |
    no-statement, and the reason; docs/anomaly.md).
    """
    training = opts["data"] is not None
    predicting = opts["model"] is not None or opts["initial_conditions"] is not None
    if training == predicting:
        raise InputError(
            "give either --data and --out (train) or --model and --initial-conditions (predict)"
        )
    if training:
        _train(opts)
    else:
        _predict(opts)


def _train(opts: dict[str, Any]) -> None:
    from ..anomaly import AnomalySettings, train_anomaly_model

    if opts["out"] is None:
        raise InputError("training needs --out DIR")
    settings = AnomalySettings(features=opts["features"])
    check_output(
        opts["out"], force=opts["force"], input_paths=[opts["data"], *opts["compare_with"]]
    )
    fit = train_anomaly_model(
        opts["data"], seed=opts["seed"], settings=settings, compare_with=opts["compare_with"]
    )
    out = fit.save(opts["out"], force=opts["force"])
    echo_summary(fit.summary())
    for name in _TRAINING_FILES:
        if (out / name).is_file():
            click.echo(f"{name:<22} {out / name}")


def _predict(opts: dict[str, Any]) -> None:
    from .._io import write_csv
    from ..anomaly import predict_anomaly as run

    if opts["model"] is None or opts["initial_conditions"] is None:
        raise InputError("prediction needs both --model FILE and --initial-conditions FILE")
    if opts["compare_with"]:
        raise InputError("--compare-with is a training option")
    source = click.get_current_context().get_parameter_source("features")
    if source is not None and source != click.core.ParameterSource.DEFAULT:
        raise InputError("--features is a training option (the model file records its features)")
    inputs = [opts["model"], opts["initial_conditions"]]
    if opts["out"] is not None:
        check_output(opts["out"], force=opts["force"], input_paths=inputs, directory=False)
    table = run(opts["model"], opts["initial_conditions"])
    if opts["out"] is None:
        click.echo(table.to_csv(index=False), nl=False)
    else:
        write_csv(table, opts["out"], force=opts["force"], input_paths=inputs)
        click.echo(f"{len(table)} predictions -> {opts['out']}")
