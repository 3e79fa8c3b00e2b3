"""The ``mqr-discover`` command line: parse and validate options, then call one library function.

Heavy libraries (pysindy, scikit-learn) are imported inside the subcommand that needs them, so
that ``generate`` starts fast.
"""

from __future__ import annotations

import shlex
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import click

from reference_model import DEFAULT_DT_S, SCHEMES, RollerParameters

from ._presets import PRESETS

EXIT_BAD_INPUT = 2

F = TypeVar("F", bound=Callable[..., Any])


class FloatList(click.ParamType):
    """Comma-separated numbers, e.g. ``0.2,0.46,1.5``."""

    name = "LIST"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, tuple):
            return value
        try:
            items = tuple(float(v) for v in str(value).split(",") if v.strip())
        except ValueError:
            self.fail(f"{value!r} is not a comma-separated list of numbers", param, ctx)
        if not items:
            self.fail("the list is empty", param, ctx)
        return items


def seed_option(help: str) -> Callable[[F], F]:
    """``--seed``: a non-negative integer, default 0."""
    return click.option(
        "--seed", type=click.IntRange(min=0), default=0, show_default=True, help=help
    )


def out_option(help: str, *, required: bool = False) -> Callable[[F], F]:
    """``--out``: the output path."""
    return click.option("--out", type=click.Path(path_type=Path), required=required, help=help)


force_option = click.option("--force", is_flag=True, help="Replace an existing output.")


def _fail(message: str) -> NoReturn:
    click.echo(f"mqr-discover: error: {message}", err=True)
    sys.exit(EXIT_BAD_INPUT)


@click.group(context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100})
@click.version_option(package_name="mqr-discover")
def cli() -> None:
    """Model discovery and validation for magnetic Quincke rollers in a rotating field."""


@cli.command()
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
@click.option(
    "--mobility",
    type=click.FloatRange(min=0, min_open=True),
    help="Set all three mobilities mu_r = mu_perp = mu_t [1/(N m s)] (default: calibrated 5e13).",
)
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
    from ._generate import format_counts
    from ._generate import generate as run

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
        mu = opts["mobility"]
        params = (
            RollerParameters() if mu is None else RollerParameters(mu_r=mu, mu_perp=mu, mu_t=mu)
        )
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
        _fail(str(exc))
    click.echo(format_counts(summary.counts))
    click.echo(
        f"{summary.n_rollers} rollers simulated in {summary.wall_time_s:.2f} s -> {summary.path}"
        + (f" (figure: {summary.figure})" if summary.figure else "")
    )


@cli.command("fit-sindy")
@click.option(
    "--data",
    type=click.Path(path_type=Path),
    required=True,
    help="Dataset directory with trajectories (mqr-discover generate --preset sindy).",
)
@click.option(
    "--noise",
    type=click.FloatRange(min=0),
    default=0.0,
    show_default=True,
    help="Gaussian noise added before fitting, as a fraction of each variable's std.",
)
@click.option(
    "--noise-sweep",
    type=FloatList(),
    help="Also fit at these noise fractions, e.g. 0,0.01,0.02,0.05,0.1: table and PNG.",
)
@click.option(
    "--formulation",
    type=click.Choice(["weak", "strong"]),
    default="weak",
    show_default=True,
    help="weak: integrals against test functions, no derivatives; strong: differentiated "
    "states (finite differences, Savitzky-Golay under noise). See docs/sindy.md.",
)
@seed_option("Seed of the noise.")
@force_option
@out_option("Output directory.", required=True)
def fit_sindy(**opts: Any) -> None:
    """Recover the velocity and moment equations with SINDy and score them against the truth."""
    from ._sindy import SindySettings
    from ._sindy import fit_sindy as run

    try:
        report = run(
            opts["data"],
            opts["out"],
            noise=opts["noise"],
            noise_sweep=opts["noise_sweep"],
            seed=opts["seed"],
            force=opts["force"],
            settings=SindySettings(formulation=opts["formulation"]),
        )
    except (ValueError, FileExistsError) as exc:
        _fail(str(exc))
    click.echo(report.summary())


@cli.command("predict-anomaly")
@click.option("--data", type=click.Path(path_type=Path), help="Dataset directory to train on.")
@click.option(
    "--model", type=click.Path(path_type=Path), help="Trained model.skops to predict with."
)
@click.option(
    "--initial-conditions",
    type=click.Path(path_type=Path),
    help="CSV/Parquet of rollers to predict (columns as for generate --initial-conditions).",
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
        _fail("give either --data and --out (train) or --model and --initial-conditions (predict)")
    try:
        if training:
            if opts["out"] is None:
                _fail("training needs --out DIR")
            from ._anomaly import train_anomaly_model

            report = train_anomaly_model(
                opts["data"], opts["out"], seed=opts["seed"], force=opts["force"]
            )
            click.echo(report.summary())
        else:
            if opts["model"] is None or opts["initial_conditions"] is None:
                _fail("prediction needs both --model FILE and --initial-conditions FILE")
            from ._anomaly import predict_anomaly as run

            table = run(
                opts["model"], opts["initial_conditions"], out=opts["out"], force=opts["force"]
            )
            if opts["out"] is None:
                click.echo(table.to_csv(index=False), nl=False)
            else:
                click.echo(f"{len(table)} predictions -> {opts['out']}")
    except (ValueError, FileExistsError) as exc:
        _fail(str(exc))


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    click.echo(f"mqr-discover: warning: {message}", err=True)


def main(argv: list[str] | None = None) -> None:
    """Entry point: click's own usage errors are also reported on one line, with exit code 2;
    warnings (e.g. rollers outside a model's training range) are one line each."""
    warnings.showwarning = _show_warning
    try:
        cli.main(args=argv, prog_name="mqr-discover", standalone_mode=False)
    except click.exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    except click.UsageError as exc:
        _fail(exc.format_message().replace("\n", " "))
    except click.Abort:
        click.echo("mqr-discover: aborted", err=True)
        sys.exit(1)
