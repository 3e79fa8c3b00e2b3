"""``mqr-discover tracks``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from .._io import check_output
from ._common import (
    FloatList,
    fail,
    force_option,
    out_option,
    physics_options,
    roller_parameters,
    seed_option,
)

_POSITIVE = click.FloatRange(min=0, min_open=True)


@click.command()
@click.option(
    "--tracks",
    "tracks_file",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="CSV or Parquet table with trackpy's columns frame, particle, x, y [pixels]; "
    "optional ep [pixels] is taken as the localisation noise; other columns are ignored.",
)
@click.option("--frame-interval-s", type=_POSITIVE, required=True, help="Time between frames [s].")
@click.option("--pixel-size-um", type=_POSITIVE, required=True, help="Pixel size [um].")
@click.option(
    "--frequency-hz",
    type=click.FloatRange(min=0),
    required=True,
    help="Frequency of the clockwise rotating field [Hz].",
)
@click.option(
    "--field-mT", "field_mT", type=_POSITIVE, help="Field magnitude B0 [mT] (default 11.2)."
)
@click.option(
    "--field-phase-deg",
    type=float,
    default=0.0,
    show_default=True,
    help="Field phase phi at each particle's first frame: B = B0 (cos(wt + phi), -sin(wt + phi)), "
    "t = 0 at the first frame.",
)
@click.option(
    "--mirror-y",
    is_flag=True,
    help="Negate y (image rows point down), so that x, y, z-up is right-handed.",
)
@click.option(
    "--infer", is_flag=True, help="Also infer each particle's initial moment, v0 and psi."
)
@click.option(
    "--fit-window-s",
    type=_POSITIVE,
    default=3.0,
    show_default=True,
    help="Duration fitted from each particle's first frame [s] (--infer).",
)
@click.option(
    "--starts",
    type=click.IntRange(min=1),
    default=256,
    show_default=True,
    help="Random starts of the first round of the fit (--infer).",
)
@click.option(
    "--bootstrap",
    type=click.IntRange(min=0),
    default=200,
    show_default=True,
    help="Bootstrap replicates of the mean turning angle (0: no interval).",
)
@click.option(
    "--figure-particles",
    type=FloatList(),
    help="Particle ids drawn in the figure (default: up to 3).",
)
@physics_options
@seed_option("Seed of the bootstrap and of the fit's starts.")
@force_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
@out_option("Output directory to write.", required=True)
def tracks(**opts: Any) -> None:
    """Label tracked rollers (regular / anomalous / straight) and, with --infer, infer each one's
    hidden initial state; writes tracks.parquet, skipped.csv, manifest.json and tracks.png."""
    from ..tracks import InferSettings, TracksSettings, analyze_tracks

    try:
        figure = opts["figure_particles"]
        if figure is not None and any(p != int(p) for p in figure):
            fail("--figure-particles takes whole particle ids")
        check_output(opts["out"], force=opts["force"], input_paths=[opts["tracks_file"]])
        params = roller_parameters(opts)
        settings = TracksSettings(
            frame_interval_s=opts["frame_interval_s"],
            pixel_size_um=opts["pixel_size_um"],
            frequency_hz=opts["frequency_hz"],
            field_mT=opts["field_mT"],
            field_phase_deg=opts["field_phase_deg"],
            mirror_y=opts["mirror_y"],
            infer=opts["infer"],
            fit=InferSettings(fit_window_s=opts["fit_window_s"], n_starts=opts["starts"]),
            n_bootstrap=opts["bootstrap"],
            figure_particles=None if figure is None else tuple(int(p) for p in figure),
            seed=opts["seed"],
        )
        result = analyze_tracks(opts["tracks_file"], settings, params, progress=not opts["quiet"])
        result.save(opts["out"], force=opts["force"])
    except (ValueError, FileExistsError) as exc:
        fail(str(exc))
    click.echo(result.summary())
    click.echo(f"-> {opts['out']}")
