"""``mqr-discover tracks``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import click

from reference_model import MAX_ROLLER_ID, InputError, RollerParameters

from .._io import check_output
from ..tracks._settings import MIN_FRAMES, InferSettings, TracksSettings
from ._common import (
    echo_summary,
    force_option,
    out_option,
    physics_options,
    roller_parameters,
    seed_option,
    threads_option,
)

_POSITIVE = click.FloatRange(min=0, min_open=True)
_TRACKS = TracksSettings(frame_interval_s=1.0, pixel_size_um=1.0, frequency_hz=1.0)
_FIT = InferSettings()


class IdList(click.ParamType):
    """Comma-separated whole particle ids, e.g. ``3,17,42`` (exact, int64)."""

    name = "IDS"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, tuple):
            return value
        out = []
        for item in str(value).split(","):
            text = item.strip()
            if not text:
                continue
            try:
                number = int(text)
            except ValueError:
                self.fail(
                    f"{text!r} is not a whole particle id (give ids such as 3,17,42)", param, ctx
                )
            if abs(number) > MAX_ROLLER_ID:
                self.fail(f"{text} is outside the particle ids (within +-2^53)", param, ctx)
            out.append(number)
        if not out:
            self.fail("the list is empty", param, ctx)
        return tuple(out)


class Phase(click.ParamType):
    """A phase in degrees, or ``auto``."""

    name = "DEG|auto"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> Any:
        if isinstance(value, float) or value == "auto":
            return value
        try:
            return float(value)
        except ValueError:
            self.fail(f"{value!r} is neither a number of degrees nor 'auto'", param, ctx)


@click.command()
@click.option(
    "--tracks",
    "tracks_file",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="CSV or Parquet table with trackpy's columns frame, particle, x, y [pixels]; optional "
    "ep [pixels] is taken as the localisation noise unless the track's own estimate disagrees; "
    "other columns are ignored.",
)
@click.option(
    "--frame-interval-s",
    type=_POSITIVE,
    help="Time between frames [s] (or give --fps).",
)
@click.option(
    "--fps", type=_POSITIVE, help="Frame rate [frames/s]: the same as --frame-interval-s 1/FPS."
)
@click.option("--pixel-size-um", type=_POSITIVE, required=True, help="Pixel size [um].")
@click.option(
    "--frequency-hz",
    type=click.FloatRange(min=0),
    required=True,
    help="Frequency of the clockwise rotating field [Hz].",
)
@click.option(
    "--field-mT",
    "field_mT",
    type=_POSITIVE,
    help=f"Field magnitude B0 [mT] (default {RollerParameters().default_field_mT:g}).",
)
@click.option(
    "--field-phase-deg",
    type=Phase(),
    default=_TRACKS.field_phase_deg,
    show_default=True,
    help="Phase phi of the field at frame 0 of the recording: B = B0 (cos(wt + phi), "
    "-sin(wt + phi)) with t = frame x frame interval, so a particle first seen at frame k starts "
    "at phase w k dt + phi. 'auto' fits it over the recording's particles (known modulo 180 deg: "
    "the model is unchanged by (m, B) -> (-m, -B)). With --parameters calibration.json of "
    "calibrate --tracks, a table calibrated there is analysed at its calibrated phase (and y "
    "axis, when 'auto') instead, its error carried into the states' errors.",
)
@click.option(
    "--y-axis",
    type=click.Choice(["up", "down", "auto"]),
    default=None,
    help=f"Direction of the table's y axis seen from +z (default {_TRACKS.y_axis}): 'down' is "
    "trackpy's convention, y the image row counted down from the top (negated here so that "
    "x, y, z-up is right-handed); 'up' for a right-handed table or an image the optics mirror "
    "(a mirror swaps regular and anomalous); 'auto' fits it (and warns when the probes decide "
    "weakly).",
)
@click.option("--mirror-y", is_flag=True, help="The same as --y-axis down.")
@click.option(
    "--infer", is_flag=True, help="Also infer each particle's initial moment, v0 and psi."
)
@click.option(
    "--fit-window-s",
    type=float,
    default=_FIT.fit_window_s,
    show_default=True,
    help="Duration fitted from each particle's first frame [s] (--infer).",
)
@click.option(
    "--starts",
    type=int,
    default=_FIT.n_starts,
    show_default=True,
    help="Random starts of the first round of the fit (--infer).",
)
@click.option(
    "--fit-budget-s",
    type=float,
    default=_FIT.max_seconds,
    show_default=True,
    help="Time budget of one particle's fit [s]: past it the fit keeps its best state so far "
    "and says so in fit_status.",
)
@click.option(
    "--bootstrap",
    type=int,
    default=_TRACKS.n_bootstrap,
    show_default=True,
    help="Bootstrap replicates of the mean turning angle (0: no interval).",
)
@click.option(
    "--max-gap-frames",
    type=int,
    default=_TRACKS.max_gap_frames,
    show_default=True,
    help="Longest run of missing frames bridged inside a particle (trackpy's memory); "
    "particles with longer gaps are skipped.",
)
@click.option(
    "--merged-mass",
    type=float,
    default=_TRACKS.merged_mass,
    show_default=True,
    help="With trackpy's mass column: a spot brighter than this x its particle's median mass "
    "is two rollers in one spot; the particle is cut there and its longest piece analysed.",
)
@click.option(
    "--min-frames",
    type=int,
    default=_TRACKS.min_frames,
    show_default=True,
    help=f"Particles with fewer frames are skipped (at least {MIN_FRAMES}).",
)
@click.option(
    "--orientation-particles",
    type=int,
    default=_TRACKS.orientation_particles,
    show_default=True,
    help="Particles fitted to find --y-axis auto and --field-phase-deg auto.",
)
@click.option(
    "--figure-particles",
    type=IdList(),
    help="Particle ids drawn in the figure (default: up to 3).",
)
@physics_options
@seed_option("Seed of the bootstrap and of the fit's starts.")
@threads_option(pass_value=True)
@force_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
@out_option("Output directory to write.", required=True)
def tracks(**opts: Any) -> None:
    """Label tracked rollers (regular / anomalous / straight) and, with --infer, infer each one's
    hidden initial state; writes tracks.parquet, skipped.csv, manifest.json and tracks.png
    (and positions.parquet with --infer, for calibrate --tracks)."""
    from ..tracks import analyze_tracks

    y_axis = opts["y_axis"]
    if opts["mirror_y"]:
        if y_axis not in (None, "down"):
            raise InputError(f"--mirror-y means --y-axis down; it contradicts --y-axis {y_axis}")
        y_axis = "down"
    interval, fps = opts["frame_interval_s"], opts["fps"]
    if (interval is None) == (fps is None):
        raise InputError(
            "give the frame rate once: --frame-interval-s SECONDS or --fps FRAMES_PER_SECOND"
            + (f" (given both: {interval:g} s and {fps:g} /s)" if interval is not None else "")
        )
    if fps is not None and not (math.isfinite(fps) and 1.0 / 60.0 <= fps <= 1e6):
        raise InputError(f"--fps must be a frame rate from 1/60 to 1e6 frames/s, got {fps!r}")
    check_output(opts["out"], force=opts["force"], input_paths=[opts["tracks_file"]])
    params = roller_parameters(opts)
    covariance = None
    calibrated: tuple[Any, ...] = ()
    if opts["parameters_file"] is not None:  # a calibrate --tracks file carries more
        from ..tracks._calibrate_result import (
            read_calibrated_orientations,
            read_ratio_covariance,
        )

        covariance = read_ratio_covariance(opts["parameters_file"])
        calibrated = read_calibrated_orientations(opts["parameters_file"])
    settings = TracksSettings(
        frame_interval_s=interval if interval is not None else 1.0 / fps,
        pixel_size_um=opts["pixel_size_um"],
        frequency_hz=opts["frequency_hz"],
        field_mT=opts["field_mT"],
        field_phase_deg=opts["field_phase_deg"],
        y_axis=y_axis or _TRACKS.y_axis,
        infer=opts["infer"],
        fit=InferSettings(
            fit_window_s=opts["fit_window_s"],
            n_starts=opts["starts"],
            max_seconds=opts["fit_budget_s"],
        ),
        n_bootstrap=opts["bootstrap"],
        min_frames=opts["min_frames"],
        max_gap_frames=opts["max_gap_frames"],
        merged_mass=opts["merged_mass"],
        orientation_particles=opts["orientation_particles"],
        figure_particles=opts["figure_particles"],
        seed=opts["seed"],
        ratio_covariance=covariance,
        calibrated=calibrated,
        n_workers=opts["threads"],
    )
    result = analyze_tracks(opts["tracks_file"], settings, params, progress=not opts["quiet"])
    result.save(opts["out"], force=opts["force"])
    echo_summary(result.summary())
    click.echo(f"-> {opts['out']}")
