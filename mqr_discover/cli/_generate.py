"""``mqr-discover generate``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from reference_model import DEFAULT_DT_S, MT_PER_T, PLAUSIBLE_FIELD_T, SCHEMES, field_slip_mT

from ..campaign import PRESETS
from ._common import (
    FloatList,
    command_line,
    force_option,
    orientation_option,
    out_option,
    physics_options,
    roller_parameters,
    seed_option,
    threads_option,
)

_PAPER = PRESETS["paper"]
_RANDOM_DESIGN_OPTIONS = (
    "frequencies",
    "n_per_frequency",
    "log_uniform_moment",
    "orientation",
    "seed",
)

_EPILOG = f"""
Random design (each option overrides the preset): per (field, frequency) block,
n rollers with v0 uniform in {_PAPER.design.speed_range_um_s[0]:g}-{_PAPER.design.speed_range_um_s[1]:g}
um/s; |m0| uniform (or log-uniform) in {_PAPER.design.moment_range_Am2[0]:g}-{_PAPER.design.moment_range_Am2[1]:g}
A m^2; the moment direction uniform on the sphere (--orientation angles: azimuth and elevation
uniform in angle); psi uniform in [0, 360) deg. psi is the
initial direction of the electric (Quincke) velocity v_e, counter-clockwise from +x, the
direction of the field at t = 0; the field B0 (cos 2 pi f t, -sin 2 pi f t) turns clockwise
seen from above. Labels: mean turning angle over 0.01 s samples > +threshold anomalous,
< -threshold regular, else straight. The paper preset: frequencies
{",".join(f"{f:g}" for f in _PAPER.design.frequencies_hz)} Hz x {_PAPER.design.n_per_frequency}
rollers at {_PAPER.design.fields_mT[0]:g} mT for {_PAPER.settings.duration_s:g} s. File
formats: docs/file-format.md.
"""


@click.command(epilog=_EPILOG)
@click.option(
    "--preset",
    type=click.Choice(sorted(PRESETS)),
    default="paper",
    show_default=True,
    help="; ".join(f"{p.name}: {p.description}" for p in PRESETS.values()),
)
@click.option(
    "--frequencies",
    type=FloatList(),
    help="Field frequencies [Hz], e.g. 0.2,0.46,1.5 (default: the preset's).",
)
@click.option(
    "--field-mT",
    "field_mT",
    type=FloatList(),
    help=f"Field magnitudes B0 [mT], e.g. 6,11.2,16 (default {_PAPER.design.fields_mT[0]:g}). "
    "With --initial-conditions, one value: the field of rollers the file gives none.",
)
@click.option(
    "--n-per-frequency",
    type=click.IntRange(min=1),
    help="Rollers per frequency and field (preset paper: 10000, quick: 400, sindy: 8).",
)
@seed_option("Seed of the random design.")
@click.option(
    "--scheme",
    type=click.Choice(SCHEMES),
    help="rk4 (default): converged RK4 on the continuous ODE; paper: the paper's "
    "rotate-project update.",
)
@click.option(
    "--dt",
    type=click.FloatRange(min=0, min_open=True),
    help=f"Time step [s] (default {DEFAULT_DT_S['rk4']:g} for rk4, "
    f"{DEFAULT_DT_S['paper']:g} for paper); must divide the 0.01 s label interval.",
)
@click.option(
    "--duration",
    type=click.FloatRange(min=0, min_open=True),
    help="Simulated time T [s] (default: the preset's; paper 10, sindy 2).",
)
@click.option(
    "--label-threshold-deg",
    type=click.FloatRange(min=0),
    help=f"Straightness threshold of the label [deg] (default "
    f"{_PAPER.settings.label_threshold_deg:g}); see also mqr-discover relabel.",
)
@click.option(
    "--prealign-s",
    type=click.FloatRange(min=0),
    help="Pre-alignment [s]: the field turns alone for this long before the electric field "
    "is switched on at t = 0 (no rolling meanwhile; the moment relaxes under the magnetic "
    "torque). Default 0: both fields on together.",
)
@physics_options
@click.option("--log-uniform-moment", is_flag=True, default=None, help="Draw |m0| log-uniformly.")
@orientation_option(None, what="the random design (default: the preset's, sphere)")
@click.option(
    "--initial-conditions",
    type=click.Path(dir_okay=False, path_type=Path),
    help="CSV/Parquet of rollers to simulate (frequency_hz, m0_x_Am2, m0_y_Am2, m0_z_Am2, "
    "v0_um_s, psi_deg; optional roller_id, field_mT) instead of the random design; e.g. "
    "data/example_initial_conditions.csv or a rollers.parquet.",
)
@click.option(
    "--keep-trajectories",
    type=click.IntRange(min=0),
    help="Trajectories kept per frequency and field, half anomalous where there are any "
    f"(default {_PAPER.keep_per_frequency}; sindy {PRESETS['sindy'].keep_per_frequency}).",
)
@click.option(
    "--trajectory-interval",
    type=click.FloatRange(min=0, min_open=True),
    help=f"Interval of kept trajectories [s] (default: the {_PAPER.settings.sample_interval_s:g} "
    f"s label interval; sindy {PRESETS['sindy'].trajectory_interval_s:g}).",
)
@threads_option(pass_value=True)
@force_option
@click.option("--quiet", is_flag=True, help="No progress bar.")
@out_option("Dataset directory to write.", required=True)
def generate(**opts: Any) -> None:
    """Simulate a campaign of rollers and write a dataset directory."""
    from ..campaign import generate as run

    params = roller_parameters(opts)
    fields = opts["field_mT"]
    for field in fields or ():  # above the range: refused (no step simulates it); below: warned
        slip = field_slip_mT(field) if field > 0 else None
        if slip is not None and field > PLAUSIBLE_FIELD_T[1] * MT_PER_T:
            raise click.BadParameter(slip, param_hint="--field-mT")
        if slip is not None:
            click.echo(f"mqr-discover: warning: --field-mT {slip}", err=True)
    if opts["initial_conditions"] is not None:
        _refuse_design_options(opts)
        if fields is not None:  # the field of rollers the file gives none
            if len(fields) != 1:
                raise click.BadParameter(
                    "with --initial-conditions it takes one value", param_hint="--field-mT"
                )
            params = params.replace(field_T=fields[0] / MT_PER_T)
            fields = None
    preset = PRESETS[opts["preset"]].with_overrides(
        frequencies_hz=opts["frequencies"],
        fields_mT=fields,
        n_per_frequency=opts["n_per_frequency"],
        log_uniform_moment=opts["log_uniform_moment"],
        orientation=opts["orientation"],
        scheme=opts["scheme"],
        dt_s=opts["dt"],
        duration_s=opts["duration"],
        label_threshold_deg=opts["label_threshold_deg"],
        prealign_s=opts["prealign_s"],
        keep_per_frequency=opts["keep_trajectories"],
        trajectory_interval_s=opts["trajectory_interval"],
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
        command=command_line(),
    )
    click.echo(summary.summary())


def _refuse_design_options(opts: dict[str, Any]) -> None:
    """Options of the random design do not apply to given rollers: say so, never ignore."""
    ctx = click.get_current_context()
    for name in _RANDOM_DESIGN_OPTIONS:
        source = ctx.get_parameter_source(name)
        if source is not None and source != click.core.ParameterSource.DEFAULT:
            flag = "--" + name.replace("_", "-")
            raise click.UsageError(
                f"{flag} applies to the random design, not to --initial-conditions (the file "
                "gives every roller)"
            )
