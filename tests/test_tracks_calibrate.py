"""``calibrate --tracks``: the mobility ratios from tracks, their symmetry, and the file that
feeds ``tracks --parameters`` and ``generate --parameters``."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from mqr_discover._inputs import read_parameters
from mqr_discover.tracks import (
    CalibratedOrientation,
    InferSettings,
    TracksCalibrationSettings,
    TracksResult,
    TracksSettings,
    analyze_tracks,
    calibrate_from_tracks,
    simulate_tracks,
)
from mqr_discover.tracks._calibrate_result import read_calibrated_orientations
from mqr_discover.tracks._model import Drive, trajectory
from reference_model import CampaignDesign, RollerParameters

TRUTH = RollerParameters(mu_r=5e13, mu_perp=6.5e13, mu_t=4.2e13)  # ratios 1.3, 0.84
DT, PIXEL = 0.04, 0.65


def test_scaling_all_mobilities_and_dividing_the_moment_changes_no_trajectory():
    """The symmetry that leaves the scale to a convention: (m0, μ) -> (m0/k, k μ)."""
    theta = np.array([[4.0, -7.0, 9.0, 50.0, -80.0], [-2.0, 1.0, -15.0, -30.0, 120.0]])
    base = Drive(1.5, 11.2, DT, TRUTH)
    pos, _ = trajectory(theta, 76, base, 33.0)
    for k in (0.5, 3.0):
        scaled = TRUTH.replace(mu_r=k * TRUTH.mu_r, mu_perp=k * TRUTH.mu_perp, mu_t=k * TRUTH.mu_t)
        moved = theta.copy()
        moved[:, :3] /= k
        other, _ = trajectory(moved, 76, Drive(1.5, 11.2, DT, scaled), 33.0)
        assert np.max(np.abs(other - pos)) < 1e-6 * np.max(np.abs(pos))
    # while a change of one ratio moves the rollers by many times the noise
    other, _ = trajectory(
        theta, 76, Drive(1.5, 11.2, DT, TRUTH.replace(mu_t=1.05 * TRUTH.mu_t)), 33.0
    )
    assert np.max(np.abs(other - pos)) > 1.0


@pytest.fixture(scope="module")
def tracks_dirs(tmp_path_factory):
    """Two short recordings of rollers with unequal mobilities, analysed with equal ones."""
    root = tmp_path_factory.mktemp("tracks-calibrate")
    dirs = []
    initial = CampaignDesign(frequencies_hz=(1.0, 2.0), n_per_frequency=3).sample(seed=60221)
    for f in (1.0, 2.0):
        sel = initial.take(np.flatnonzero(initial.frequency_hz == f))
        table = simulate_tracks(
            sel,
            frame_interval_s=DT,
            n_frames=51,
            noise_um=0.3,
            pixel_size_um=PIXEL,
            params=TRUTH,
            seed=int(10 * f),
            field_phase_deg=40.0,
        )
        settings = TracksSettings(
            DT,
            PIXEL,
            f,
            field_phase_deg=40.0,
            infer=True,
            n_bootstrap=0,
            fit=InferSettings(fit_window_s=2.0, n_starts=64, max_rounds=2),
        )
        out = root / f"tracks-{f:g}"
        analyze_tracks(table, settings).save(out)
        dirs.append(out)
    return dirs


def test_the_ratios_are_recovered_within_their_intervals(tracks_dirs):
    result = calibrate_from_tracks(tracks_dirs, TracksCalibrationSettings(seed=1, n_starts=32))
    truth = {"mu_perp/mu_r": 1.3, "mu_t/mu_r": 0.84}
    for r in result.ratios:
        assert r.low <= truth[r.name] <= r.high, r
        assert r.low < r.value < r.high
    assert result.parameters.mu_r == RollerParameters().mu_r  # the convention: μ_r held
    assert result.n_inliers >= 4


def test_calibration_json_feeds_tracks_and_generate(tracks_dirs, tmp_path, capsys):
    out = tmp_path / "cal"
    args = ["calibrate", "--seed", "1", "--quiet", "--out", str(out)]
    for d in tracks_dirs:
        args += ["--tracks", str(d)]
    assert run(*args) == 0
    printed = capsys.readouterr().out
    assert "mu_perp/mu_r" in printed and "tracks fix ratios only" in printed
    payload = json.loads((out / "calibration.json").read_text())
    assert payload["kind"] == "mqr-discover calibrate --tracks" and "convention" in payload
    params = read_parameters(out / "calibration.json")
    assert params.mu_perp != params.mu_t
    ic = tmp_path / "ic.csv"
    pd.DataFrame(
        {
            "frequency_hz": [1.0],
            "m0_x_Am2": [1e-11],
            "m0_y_Am2": [0.0],
            "m0_z_Am2": [2e-12],
            "v0_um_s": [60.0],
            "psi_deg": [0.0],
        }
    ).to_csv(ic, index=False)
    gen = ["generate", "--initial-conditions", str(ic), "--duration", "1", "--quiet"]
    assert (
        run(*gen, "--parameters", str(out / "calibration.json"), "--out", str(tmp_path / "g")) == 0
    )
    table = pd.read_parquet(tracks_dirs[0] / "positions.parquet")
    assert {"particle", "frame", "x_um", "y_um"} <= set(table.columns)
    # each recording's orientation, found again by the digest of the table it was tracked from
    found = read_calibrated_orientations(out / "calibration.json")
    digests = [json.loads((d / "manifest.json").read_text())["table_digest"] for d in tracks_dirs]
    assert [c.table_digest for c in found] == digests and len(set(digests)) == 2
    assert {c.y_axis for c in found} == {"down"}


def test_a_calibrated_table_is_analysed_at_its_calibrated_orientation_without_probes():
    """A table whose digest the calibration lists takes its phase and y axis (no probes), and
    the phase's error widens the states' errors; the same table with one position moved does
    not match."""
    initial = CampaignDesign(frequencies_hz=(1.0,), n_per_frequency=2).sample(seed=5)
    table = simulate_tracks(
        initial,
        frame_interval_s=DT,
        n_frames=41,
        noise_um=0.3,
        pixel_size_um=PIXEL,
        params=TRUTH,
        seed=4,
        field_phase_deg=40.0,
    )
    fit = InferSettings(fit_window_s=1.2, n_starts=32, max_rounds=1)
    given = TracksSettings(DT, PIXEL, 1.0, field_phase_deg=40.0, infer=True, n_bootstrap=0, fit=fit)
    exact = analyze_tracks(table, given, TRUTH)
    digest = exact.table_digest
    assert isinstance(digest, str) and len(digest) == 64

    def calibrated(err: float, t: pd.DataFrame = table) -> TracksResult:
        settings = TracksSettings(
            DT,
            PIXEL,
            1.0,
            field_phase_deg="auto",
            y_axis="auto",
            infer=True,
            n_bootstrap=0,
            fit=fit,
            calibrated=(CalibratedOrientation(digest, "down", 40.0, err),),
        )
        return analyze_tracks(t, settings, TRUTH)

    wide = calibrated(3.0)
    o = wide.orientation
    assert (o.phase_source, o.y_axis_source, o.y_axis) == ("calibrated", "calibrated", "down")
    assert o.field_phase_deg == 40.0 and o.phase_err_deg == 3.0 and not o.probes
    assert np.all(wide.table["m0_norm_err_Am2"] > exact.table["m0_norm_err_Am2"])
    moved = table.copy()
    moved.loc[moved.index[3], "x"] += 1e-3
    got = analyze_tracks(moved, given, TRUTH)
    assert got.table_digest != digest


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (lambda d, t: t / "missing", "not a directory"),
        (lambda d, t: (t / "empty").mkdir() or t / "empty", "manifest.json"),
    ],
)
def test_a_directory_that_is_not_a_tracks_output_is_one_line(
    make, expected, tracks_dirs, tmp_path, capsys
):
    from malformed import assert_one_line_error

    bad = make(tracks_dirs, tmp_path)
    assert run("calibrate", "--tracks", str(bad), "--quiet", "--out", str(tmp_path / "never")) == 2
    assert_one_line_error(capsys.readouterr().err, expected)
    assert not (tmp_path / "never").exists()


def _monotone_each_side(values, deltas) -> bool:
    d = np.asarray(deltas)[np.argsort(values)]
    i0 = int(np.argmin(d))
    return bool(np.all(np.diff(d[: i0 + 1]) <= 0) and np.all(np.diff(d[i0:]) >= 0))


def test_the_stored_profiles_are_monotone_each_side_and_rise_past_the_threshold(
    tracks_dirs, tmp_path
):
    result = calibrate_from_tracks(tracks_dirs, TracksCalibrationSettings(seed=1, n_starts=32))
    out = result.save(tmp_path / "cal")
    payload = json.loads((out / "calibration.json").read_text())
    threshold = payload["fit"]["threshold_delta_chi2"]
    for name, ratio in payload["ratios"].items():
        values, deltas = ratio["profile"]["values"], ratio["profile"]["delta_chi2"]
        assert _monotone_each_side(values, deltas), (name, values, deltas)
        # both sides reach the threshold, so the interval ends are crossings, not the walk's end
        order = np.argsort(values)
        assert deltas[order[0]] > threshold and deltas[order[-1]] > threshold
        low, high = ratio["interval"]
        assert low < ratio["value"] < high
        # the reported interval holds the profile's and the bootstrap's
        assert low <= ratio["profile_interval"][0] and high >= ratio["profile_interval"][1]
    assert (out / "calibration.png").stat().st_size > 0
    # every particle has its outcome: informing, or a reason why not
    assert all(p["informs"] or p["reason"] for p in payload["particles"])
    assert payload["rounds"] and payload["rounds"][-1]["ratios"]


def test_a_particles_errors_include_the_ratios_uncertainty(tracks_dirs):
    """The state's covariance is the joint one: larger than the particle's own block alone."""
    result = calibrate_from_tracks(tracks_dirs, TracksCalibrationSettings(seed=1, n_starts=32))
    informing = [p for p in result.particles if p.informs]
    assert informing and all(p.state["m0_norm_err_Am2"] > 0 for p in informing)
    assert np.all(np.isfinite([p.state["m0_elevation_err_deg"] for p in informing]))


def test_one_recording_given_twice_is_refused_naming_both(tracks_dirs, tmp_path, capsys):
    """By content: a copy under another name counts the same particles twice."""
    import shutil

    from malformed import assert_one_line_error

    copy = tmp_path / "copy"
    shutil.copytree(tracks_dirs[0], copy)
    for again in (str(tracks_dirs[0]) + "/", str(copy)):
        assert (
            run(
                "calibrate",
                "--tracks",
                str(tracks_dirs[0]),
                "--tracks",
                again,
                "--quiet",
                "--out",
                str(tmp_path / "never"),
            )
            == 2
        )
        line = assert_one_line_error(capsys.readouterr().err, "same positions")
        assert str(tracks_dirs[0]) in line
    assert not (tmp_path / "never").exists()


@pytest.mark.parametrize(
    "option", [("--orientation", "angles"), ("--n-per-frequency", "5"), ("--fit-field",)]
)
def test_options_that_do_not_apply_to_tracks_are_refused(option, tracks_dirs, tmp_path, capsys):
    from malformed import assert_one_line_error

    assert (
        run(
            "calibrate",
            "--tracks",
            str(tracks_dirs[0]),
            *option,
            "--quiet",
            "--out",
            str(tmp_path / "never"),
        )
        == 2
    )
    assert_one_line_error(capsys.readouterr().err, option[0], "does not apply")


@pytest.mark.parametrize("table", ["positions.parquet", "tracks.parquet"])
def test_a_tracks_table_changed_after_it_was_written_is_refused(
    table, tracks_dirs, tmp_path, capsys
):
    """A tracks output vouches for its tables: positions doubled after the run (same columns,
    plausible values) would give other ratios; the recorded digest refuses them."""
    import shutil

    from malformed import assert_one_line_error

    copy = tmp_path / "edited"
    shutil.copytree(tracks_dirs[0], copy)
    frame = pd.read_parquet(copy / table)
    column = "x_um" if table == "positions.parquet" else "noise_um"
    frame[column] = 2 * frame[column]
    frame.to_parquet(copy / table, index=False)
    assert (
        run(
            "calibrate",
            "--tracks",
            str(copy),
            "--tracks",
            str(tracks_dirs[1]),
            "--quiet",
            "--out",
            str(tmp_path / "never"),
        )
        == 2
    )
    assert_one_line_error(capsys.readouterr().err, table, "changed or damaged")
    assert not (tmp_path / "never").exists()


def _linear_blocks(info: np.ndarray, rng: np.random.Generator):
    """Schur terms of independent linear-Gaussian particles (unit noise): particle k informs the
    two ratios with information ``info[k]`` (2 x 2), its gradient drawn with that covariance."""
    from mqr_discover.tracks._joint import Blocks

    t = np.array([rng.multivariate_normal(np.zeros(2), s) for s in info])
    return Blocks([None] * len(info), [None] * len(info), [None] * len(info), info, t)


def test_the_robust_variance_is_the_curvatures_for_a_right_model_and_counts_particles():
    """Planted: equal linear particles, each gradient drawn from its own information, give the
    sandwich variance S⁻¹ within its sampling error, and as many effective particles as there
    are; one particle that carries nearly all the information counts as about one."""
    from mqr_discover.tracks._calibrate import _robust

    rng = np.random.default_rng(5)
    n, reps = 40, 200
    info = np.tile(np.array([[4.0, 1.0], [1.0, 2.0]]), (n, 1, 1))
    s_inv = np.linalg.inv(info.sum(axis=0))
    ratios = []
    for _ in range(reps):
        var, n_eff = _robust(_linear_blocks(info, rng), np.ones(n, dtype=bool), scale=0.0)
        ratios.append(var / np.diag(s_inv))
        assert np.allclose(n_eff, n)
    # the mean of a variance estimated from n particles: relative sd sqrt(2/(n-1)) per fit
    tolerance = 4.0 * np.sqrt(2.0 / (n - 1)) / np.sqrt(reps)
    assert np.allclose(np.mean(ratios, axis=0), 1.0, atol=tolerance)
    heavy = info.copy()
    heavy[0] *= 1000.0
    _, n_eff = _robust(_linear_blocks(heavy, rng), np.ones(n, dtype=bool), scale=0.0)
    assert np.all(n_eff < 1.2)


def test_a_particle_that_pulls_the_ratios_its_own_way_widens_the_interval():
    """Planted heterogeneity: gradients 3x larger than the particles' information says (each
    particle's preferred ratios scatter 3x its noise) give a sandwich variance about 9x the
    curvature's; the curvature's (scale x S⁻¹) is the floor."""
    from mqr_discover.tracks._calibrate import _robust

    rng = np.random.default_rng(6)
    n = 400
    info = np.tile(np.eye(2), (n, 1, 1))
    blocks = _linear_blocks(info, rng)
    blocks.t[:] *= 3.0
    var, _ = _robust(blocks, np.ones(n, dtype=bool), scale=1.0)
    assert np.allclose(var * n, 9.0, rtol=5.0 * np.sqrt(2.0 / n) * 3.0)
    var, _ = _robust(_linear_blocks(info, rng), np.ones(n, dtype=bool), scale=100.0)
    assert np.allclose(var * n, 100.0)


def test_a_ratio_covariance_symmetric_to_rounding_is_read_as_symmetric(tmp_path):
    """pinv's result is symmetric only to rounding; calibration.json written so feeds tracks."""
    from mqr_discover.tracks._calibrate_result import read_ratio_covariance

    path = tmp_path / "calibration.json"
    matrix = [
        [0.006617325151004506, -4.800441601243271e-06],
        [-4.8004416006312555e-06, 6.368829155038524e-05],
    ]
    path.write_text(
        json.dumps(
            {
                "kind": "mqr-discover calibrate --tracks",
                "shared_covariance": {
                    "names": ["ln mu_perp/mu_r", "ln mu_t/mu_r"],
                    "matrix": matrix,
                },
            }
        )
    )
    cov = read_ratio_covariance(path)
    assert cov is not None and cov[0][1] == cov[1][0]
    TracksSettings(DT, PIXEL, 1.0, ratio_covariance=((1.0, 0.5 + 1e-12), (0.5, 1.0)))
    with pytest.raises(Exception, match="symmetric"):
        TracksSettings(DT, PIXEL, 1.0, ratio_covariance=((1.0, 0.6), (0.5, 1.0)))


def test_the_ratio_search_leaves_far_ratios_for_the_grid_point_the_particles_fit(tracks_dirs):
    """Planted: started at μ_⊥/μ_r = 8, μ̃_t/μ_r = 0.35 (far from the truth 1.3, 0.84), the
    search moves the ratios to a grid point nearer the truth in both, where the particles fit
    better than at the start."""
    from mqr_discover.tracks._calibrate import _Fitter
    from mqr_discover.tracks._recording import read_recordings

    fitter = _Fitter(
        read_recordings(tracks_dirs), TracksCalibrationSettings(seed=3, n_starts=32), print
    )
    fitter.q[:2] = np.log([8.0, 0.35])
    assert fitter.search_ratios(0.5)
    moved = np.exp(fitter.q[:2])
    truth = np.array([TRUTH.mu_perp, TRUTH.mu_t]) / TRUTH.mu_r
    assert np.all(np.abs(np.log(moved / truth)) < np.abs(np.log(np.array([8.0, 0.35]) / truth)))
    assert np.all(np.abs(np.log(moved / truth)) <= np.log(2.0))


def test_a_particle_a_joint_step_throws_out_of_its_basin_keeps_its_state():
    """Two noise-free particles at their true states (chi2 0): a joint step that moves one far
    off and the other onto its truth from a near miss keeps, per particle, the better state."""
    from mqr_discover.tracks._joint import (
        Group,
        JointParticle,
        _keep_better_states,
        chi2_per_particle,
        margin_steps,
        particles_of,
        shared_start,
    )
    from mqr_discover.tracks._model import positions

    params = RollerParameters()
    drive = Drive(1.5, 11.2, 0.04, params)
    truth = np.array([[0.3, 0.1, 0.5, 20.0, 5.0], [-0.2, 0.4, -0.3, 10.0, -15.0]])
    q = shared_start(params, 1)
    probe = Group(
        drive,
        [
            JointParticle(
                (0, i), np.zeros((60, 2)), np.arange(60), 60, 0.1, 0.0, truth[i].copy(), 200.0
            )
            for i in range(2)
        ],
    )
    (dt_s,) = margin_steps([probe], params, q)
    data = positions(truth, 60, drive, np.zeros(2), params, dt_s)
    for p, xy in zip(probe.particles, data, strict=True):
        p.data = xy
    groups = [probe]
    a, b = particles_of(groups)
    old = [truth[0].copy(), truth[1] + np.array([0.0, 0.0, 0.02, 0.0, 0.0])]
    a.theta = truth[0] + np.array([0.3, -0.3, 0.2, 5.0, -5.0])  # thrown out of its basin
    b.theta = truth[1].copy()  # onto its truth
    trial = chi2_per_particle(groups, params, q, [dt_s])
    assert trial[0] > 1e3 and trial[1] < 1e-6
    chi = _keep_better_states(groups, params, q, [dt_s], old, trial, np.array([True, True]))
    np.testing.assert_array_equal(a.theta, old[0])  # back to its old (true) state
    np.testing.assert_array_equal(b.theta, truth[1])  # its step fitted better: kept
    assert chi[0] < 1e-6 and chi[1] == trial[1]
