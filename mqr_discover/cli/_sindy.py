"""``mqr-discover fit-sindy``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from .._io import check_output
from ._common import FloatList, fail, force_option, out_option, seed_option


@click.command("fit-sindy")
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
    from ..sindy import SindySettings
    from ..sindy import fit_sindy as run

    try:
        check_output(opts["out"], force=opts["force"], input_paths=[opts["data"]])
        fit = run(
            opts["data"],
            noise=opts["noise"],
            noise_sweep=opts["noise_sweep"],
            seed=opts["seed"],
            settings=SindySettings(formulation=opts["formulation"]),
        )
        fit.save(opts["out"], force=opts["force"])
    except (ValueError, FileExistsError) as exc:
        fail(str(exc))
    click.echo(fit.summary())
    click.echo(f"-> {opts['out']} (sindy.json, equations.txt, rollout.png)")
