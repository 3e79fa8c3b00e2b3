"""The sampling of the moment's direction as a design option: ``sphere`` (the default, drawn
as before) or ``angles``; recorded in the manifest and chosen from the command line."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import run_cli as run
from scipy import stats

from mqr_discover._dataset import load_dataset
from reference_model import CampaignDesign, InputError, moment_angles


def _angles(design: CampaignDesign, seed: int = 3) -> tuple[np.ndarray, np.ndarray]:
    _, elevation, azimuth = moment_angles(design.sample(seed).m0_Am2)
    return elevation, azimuth


def test_the_default_is_the_sphere_and_draws_as_before():
    design = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=500)
    assert design.orientation == "sphere"
    a = design.sample(7)
    b = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=500, orientation="sphere").sample(7)
    np.testing.assert_array_equal(a.m0_Am2, b.m0_Am2)
    # the draw of the sphere: m_z / |m| = 2 u - 1 from the fourth uniform of each roller
    u = np.random.Generator(np.random.PCG64(np.random.SeedSequence(7, spawn_key=(0,)))).random(
        (500, 5)
    )
    np.testing.assert_allclose(a.m0_Am2[:, 2] / np.linalg.norm(a.m0_Am2, axis=1), 2 * u[:, 3] - 1)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_each_orientation_draws_its_distribution(seed):
    n = 20_000
    sphere = CampaignDesign(frequencies_hz=(1.0,), n_per_frequency=n)
    angles = CampaignDesign(frequencies_hz=(1.0,), n_per_frequency=n, orientation="angles")
    el_s, az_s = _angles(sphere, seed)
    el_a, az_a = _angles(angles, seed)
    # sphere: sin(el) uniform on [-1, 1]; angles: el uniform on [-90°, 90°]; azimuth uniform in
    # both (Kolmogorov–Smirnov at a 1e-4 false-alarm rate)
    assert stats.kstest(np.sin(np.radians(el_s)), "uniform", args=(-1, 2)).pvalue > 1e-4
    assert stats.kstest(el_a, "uniform", args=(-90, 180)).pvalue > 1e-4
    for az in (az_s, az_a):
        assert stats.kstest(az, "uniform", args=(-180, 360)).pvalue > 1e-4
    # and they are not each other's: the share beyond |el| > 45° is 29 % against 50 %
    assert abs(np.mean(np.abs(el_s) > 45) - (1 - np.sqrt(0.5))) < 4 * np.sqrt(0.25 / n)
    assert abs(np.mean(np.abs(el_a) > 45) - 0.5) < 4 * np.sqrt(0.25 / n)


def test_an_unknown_orientation_is_refused():
    with pytest.raises(InputError, match="orientation must be one of sphere, angles"):
        CampaignDesign(orientation="cube")


def test_generate_records_the_orientation_in_the_manifest(tmp_path, capsys):
    args = (
        "generate",
        "--preset",
        "quick",
        "--frequencies",
        "1.5",
        "--n-per-frequency",
        "200",
        "--keep-trajectories",
        "0",
        "--quiet",
    )
    assert run(*args, "--out", str(tmp_path / "s")) == 0
    assert run(*args, "--orientation", "angles", "--out", str(tmp_path / "a")) == 0
    s, a = load_dataset(tmp_path / "s"), load_dataset(tmp_path / "a")
    assert s.manifest.design.orientation == "sphere"
    assert a.manifest.design.orientation == "angles"
    # same seed, same magnitudes and speeds; only the directions differ
    np.testing.assert_array_equal(s.rollers["v0_um_s"], a.rollers["v0_um_s"])
    np.testing.assert_allclose(s.rollers["m0_norm_Am2"], a.rollers["m0_norm_Am2"], rtol=1e-12)
    assert not np.allclose(s.rollers["m0_elevation_deg"], a.rollers["m0_elevation_deg"])
    capsys.readouterr()
    assert (
        run(
            "generate",
            "--orientation",
            "angles",
            "--initial-conditions",
            "data/example_initial_conditions.csv",
            "--out",
            str(tmp_path / "x"),
        )
        == 2
    )
    assert "--orientation applies to the random design" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_calibrate_simulates_under_the_orientation_it_is_given(monkeypatch):
    import importlib

    from mqr_discover.calibration import PAPER_TARGET, CalibrationSettings, read_target
    from mqr_discover.cli._calibrate import calibrate as command

    assert {p.name: p.default for p in command.params}["orientation"] == (
        CalibrationSettings().orientation
    )
    # the module, not the function mqr_discover.calibration that shares its package's name
    calibrate_run = importlib.import_module("mqr_discover.calibration._run")
    seen = []

    class StopError(Exception):
        pass

    def objective(target, space, design, *args):
        seen.append(design)
        raise StopError

    monkeypatch.setattr(calibrate_run, "CRNObjective", objective)
    for orientation in ("sphere", "angles"):
        with pytest.raises(StopError):
            calibrate_run.run_calibration(
                read_target(PAPER_TARGET), CalibrationSettings(orientation=orientation)
            )
    assert [d.orientation for d in seen] == ["sphere", "angles"]


def test_a_sweep_grid_draws_with_its_orientation():
    from mqr_discover.sweep._grid import grid_from_mapping

    base = {"rollers_per_point": 10, "axes": {"frequency_hz": [1.5]}}
    default = grid_from_mapping(base)
    angles = grid_from_mapping({**base, "orientation": "angles"})
    (point,) = angles.points()
    assert default.design(point).orientation == "sphere"
    assert angles.design(point).orientation == "angles"
    # a grid at the default keeps the description (and the fingerprint) it had before
    assert "orientation" not in default.to_dict() and angles.to_dict()["orientation"] == "angles"
    assert grid_from_mapping(angles.to_dict()) == angles
    with pytest.raises(ValueError, match="orientation must be one of sphere, angles"):
        grid_from_mapping({**base, "orientation": "cube"})
