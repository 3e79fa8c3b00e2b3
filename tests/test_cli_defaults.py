"""Every default the command line shows is the library's: read from the settings objects and
from the signatures of the functions the commands call (the other commands test theirs beside
their own tests: test_anomaly, test_explain, test_sindy_model, test_sweep, test_tracks_cli)."""

from __future__ import annotations

import inspect

import click

from mqr_discover import campaign, generate
from mqr_discover.calibration import CalibrationSettings, calibrate
from mqr_discover.cli import cli
from reference_model import SimulationSettings


def _defaults(name: str) -> dict[str, object]:
    return {
        p.name: p.default
        for p in cli.commands[name].params
        if isinstance(p, click.Option)
        and p.default is not None
        and not p.is_flag
        and p.default is not click.core.UNSET  # type: ignore[attr-defined]
    }


def test_calibrate_defaults_are_calibration_settings() -> None:
    shown = _defaults("calibrate")
    settings = CalibrationSettings()
    for name, value in shown.items():
        if name == "scheme":
            assert value == settings.simulation.scheme == SimulationSettings().scheme
        elif name == "seed":
            assert value == settings.seed
        else:
            assert value == getattr(settings, name), name
    assert inspect.signature(calibrate).parameters["force"].default is False


def test_generate_defaults_are_the_library_functions() -> None:
    shown = _defaults("generate")
    signature = inspect.signature(generate).parameters
    assert shown.pop("seed") == signature["seed"].default
    # The one default of the command line itself: the campaign it runs without --preset.
    assert shown.pop("preset") == "paper" and "paper" in campaign.PRESETS
    assert shown == {}, f"defaults with no library source: {shown}"


#: The defaults a user reads (``--help``, docs/tracks.md, docs/calibrate.md, docs/sindy.md),
#: typed here on purpose: the tests above compare what the command line shows with the
#: settings it reads them from, which cannot catch a default changed by accident (and then
#: out of step with the pages that state it). Change a value here together with its pages.
DOCUMENTED: dict[str, dict[str, object]] = {
    "calibrate": {
        "orientation": "sphere",
        "n_per_frequency": 2000,
        "n_sobol": 64,
        "n_starts": 2,
        "local_evaluations": 50,
        "profile_points": 7,
        "profile_evaluations": 6,
        "polish_n_per_frequency": 8000,
        "polish_evaluations": 20,
        "check_n_per_frequency": 10000,
        "dt_factor": 4,
        "scheme": "rk4",
        "seed": 0,
    },
    "explain": {"n_boot": 2000, "seed": 0},
    "fit-sindy": {
        "truth": "manifest",
        "noise": 0.0,
        "formulation": "weak",
        "library": "symmetric",
        "seed": 0,
    },
    "generate": {"preset": "paper", "seed": 0},
    "predict-anomaly": {"features": "raw", "seed": 0},
    "relabel": {},
    "sweep": {},
    "tracks": {
        "field_phase_deg": 0.0,
        "fit_window_s": 3.0,
        "starts": 256,
        "fit_budget_s": 60.0,
        "bootstrap": 200,
        "max_gap_frames": 5,
        "merged_mass": 1.5,
        "min_frames": 10,
        "orientation_particles": 12,
        "seed": 0,
    },
}


def test_every_default_shown_is_the_documented_value() -> None:
    assert sorted(DOCUMENTED) == sorted(cli.commands)
    for name, documented in DOCUMENTED.items():
        assert _defaults(name) == documented, name


def _help(command: str, option: str) -> str:
    (param,) = [p for p in cli.commands[command].params if option in getattr(p, "opts", [])]
    return str(param.help)


def test_the_defaults_written_in_help_texts_are_the_documented_values() -> None:
    """Help texts that name a default in words (no show_default) derive it from the settings."""
    for command, option, text in (
        ("generate", "--radius-um", "(default 10.8)"),
        ("generate", "--mobility", "common mobility 5e+13"),
        ("generate", "--keep-trajectories", "(default 4; sindy 8)"),
        ("generate", "--trajectory-interval", "the 0.01 s label interval; sindy 0.005"),
        ("generate", "--field-mT", "(default 11.2)"),
        ("tracks", "--field-mT", "(default 11.2)"),
        ("tracks", "--radius-um", "(default 10.8)"),
    ):
        assert text in _help(command, option), (command, option)
