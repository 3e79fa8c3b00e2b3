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
