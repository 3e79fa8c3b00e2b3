"""``mqr-discover predict-anomaly``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from .._io import check_output
from ._common import fail, force_option, out_option, seed_option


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
    type=click.Choice(["raw", "groups"]),
    help="Training: raw (the six features of Fig. 4, default) or groups (the dimensionless "
    "groups pi_omega, pi_v, sin2_elevation, computed from the dataset's parameters).",
)
@click.option(
    "--compare-with",
    type=click.Path(path_type=Path),
    multiple=True,
    help="Training: another dataset (e.g. simulated with --parameters "
    "data/calibrated_parameters.json) whose simulation paper_comparison.md sets beside this "
    "one's; repeatable.",
)
@seed_option("Seed of split and forest.")
@force_option
@out_option("Training: output directory (required). Prediction: CSV file (default: stdout).")
def predict_anomaly(**opts: Any) -> None:
    """Train a random forest for anomalous motion (--data, --out), or predict with one
    (--model, --initial-conditions [--out FILE.csv])."""
    training = opts["data"] is not None
    predicting = opts["model"] is not None or opts["initial_conditions"] is not None
    if training == predicting:
        fail("give either --data and --out (train) or --model and --initial-conditions (predict)")
    from .._dataset import load_dataset
    from .._output import write_csv

    try:
        if training:
            if opts["out"] is None:
                fail("training needs --out DIR")
            from ..anomaly import AnomalySettings, train_anomaly_model

            settings = AnomalySettings(features=opts["features"] or "raw")
            inputs = [opts["data"], *opts["compare_with"]]
            check_output(opts["out"], force=opts["force"], input_paths=inputs)
            others = [load_dataset(d) for d in opts["compare_with"]]
            fit = train_anomaly_model(opts["data"], seed=opts["seed"], settings=settings)
            files = fit.save(opts["out"], force=opts["force"], compare_with=others)
            click.echo(fit.summary())
            for name in ("model", "metrics", "fig4", "paper_comparison"):
                if name in files:
                    click.echo(f"{name:<17} {files[name]}")
        else:
            if opts["model"] is None or opts["initial_conditions"] is None:
                fail("prediction needs both --model FILE and --initial-conditions FILE")
            if opts["compare_with"]:
                fail("--compare-with is a training option")
            if opts["features"] is not None:
                fail("--features is a training option (the model file records its features)")
            from ..anomaly import predict_anomaly as run

            if opts["out"] is not None:
                check_output(
                    opts["out"],
                    force=opts["force"],
                    input_paths=[opts["model"], opts["initial_conditions"]],
                    directory=False,
                )
            table = run(opts["model"], opts["initial_conditions"])
            if opts["out"] is None:
                click.echo(table.to_csv(index=False), nl=False)
            else:
                write_csv(
                    table,
                    opts["out"],
                    force=opts["force"],
                    input_paths=[opts["model"], opts["initial_conditions"]],
                )
                click.echo(f"{len(table)} predictions -> {opts['out']}")
    except (ValueError, FileExistsError) as exc:
        fail(str(exc))
