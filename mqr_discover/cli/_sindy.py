"""``mqr-discover fit-sindy``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from reference_model import InputError

from .._io import check_output

# Light modules (no pysindy): the defaults come from the settings, never typed twice.
from ..sindy._settings import FORMULATIONS, LIBRARIES, TRUTHS, FitOptions, SindySettings
from ._common import (
    SEED,
    FloatList,
    command_line,
    echo_summary,
    fail,
    force_option,
    given_besides,
    out_option,
    threads_option,
)

_RUN = FitOptions()
_EST = SindySettings()


@click.command("fit-sindy")
@click.option(
    "--data",
    type=click.Path(path_type=Path),
    help="Dataset directory with trajectories: mqr-discover generate --preset sindy, or "
    "trajectories from elsewhere in the same format (docs/file-format.md).",
)
@click.option(
    "--tracks",
    "tracks_dirs",
    multiple=True,
    type=click.Path(path_type=Path),
    help="Instead of --data: a tracks --infer output directory (repeat for several "
    "recordings). Positions alone: the moment law is selected from the candidate terms "
    "rolling, spin, alignment, precession and z-spin, fitted jointly with every particle's "
    "hidden state (docs/law.md). Of the other options only --out, --force and --threads apply.",
)
@click.option(
    "--truth",
    type=click.Choice(TRUTHS),
    default=_RUN.truth,
    show_default=True,
    help="manifest: the mobilities the manifest states are a claim, checked against the data "
    "and scored against (a manifest with null mobilities states none); none: fit without "
    "scoring. The mobilities are estimated from the coefficients either way.",
)
@click.option(
    "--noise",
    type=click.FloatRange(min=0),
    default=_RUN.noise,
    show_default=True,
    help="Gaussian noise added before fitting, as a fraction of each variable's std (0 to 10).",
)
@click.option(
    "--noise-sweep",
    type=FloatList(),
    help="Also fit at these noise fractions, e.g. 0,0.1,0.2,0.3: table and PNG.",
)
@click.option(
    "--formulation",
    type=click.Choice(FORMULATIONS),
    default=_EST.formulation,
    show_default=True,
    help="weak: integrals against test functions, no derivatives; strong: differentiated "
    "states (finite differences, Savitzky-Golay under noise). See docs/sindy.md.",
)
@click.option(
    "--library",
    type=click.Choice(LIBRARIES),
    default=_EST.library,
    show_default=True,
    help="symmetric: only terms that turn with the plane (rotation about z), the two "
    "components of a vector equation sharing coefficients; monomial: every monomial in every "
    "equation. See docs/sindy.md.",
)
@click.option(
    "--seed",
    type=SEED,
    default=_RUN.seed,
    show_default=True,
    help="Seed of the noise, the folds, the bootstrap and the held-out rollers.",
)
@threads_option()
@force_option
@out_option("Output directory.", required=True)
def fit_sindy(**opts: Any) -> None:
    """Recover the velocity and moment equations with SINDy, estimate the mobilities from the
    coefficients, and check (and score against) the truth the manifest claims; or, with
    --tracks, select the moment law from tracked positions alone."""
    if opts["tracks_dirs"] or opts["data"] is None:
        _fit_tracks(opts)
        return
    from ..sindy import fit_sindy as run

    try:
        check_output(opts["out"], force=opts["force"], input_paths=[opts["data"]])
        fit = run(
            opts["data"],
            noise=opts["noise"],
            noise_sweep=opts["noise_sweep"],
            seed=opts["seed"],
            truth=opts["truth"],
            settings=SindySettings(formulation=opts["formulation"], library=opts["library"]),
        )
        fit.save(opts["out"], force=opts["force"])
    except (InputError, FileExistsError) as exc:
        fail(str(exc))
    echo_summary(fit.summary())
    click.echo(f"-> {opts['out']} (sindy.json, equations.txt, rollout.png)")


#: The options of ``fit-sindy --tracks`` (any other given is refused).
_TRACKS_OPTIONS = frozenset({"tracks_dirs", "out", "force", "threads"})


def _fit_tracks(opts: dict[str, Any]) -> None:
    """``fit-sindy --tracks``: one library call (:func:`~mqr_discover.law.fit_moment_law`)."""
    if opts["data"] is not None:
        fail("--data and --tracks are two inputs: give one")
    if not opts["tracks_dirs"]:
        fail("give --data (a dataset with trajectories) or --tracks (tracks --infer outputs)")
    given = given_besides(_TRACKS_OPTIONS)
    if given:
        fail(
            f"{', '.join(given)} does not apply to fit-sindy --tracks (it takes --tracks, "
            "--out, --force and --threads)"
        )
    from ..law import fit_moment_law

    try:
        check_output(opts["out"], force=opts["force"], input_paths=list(opts["tracks_dirs"]))
        result = fit_moment_law(
            opts["tracks_dirs"],
            progress=lambda m: click.echo(m, err=True),
            command=command_line(),
        )
        result.save(opts["out"], force=opts["force"])
    except (InputError, FileExistsError) as exc:
        fail(str(exc))
    echo_summary(result.summary())
    click.echo(f"-> {opts['out']} (sindy.json, equations.txt, law.png)")
