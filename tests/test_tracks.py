"""Numerics of ``mqr_discover.tracks``: the phased model against an independent ODE solution,
reading and checking tables, noise and velocity estimates, the normalised label and its
bootstrap, and a small simulate -> track -> infer round trip."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
from scipy.integrate import solve_ivp
from scipy.stats import binom

from mqr_discover.tracks import (
    InferSettings,
    TracksSettings,
    analyze_tracks,
    simulate_tracks,
    split_tracks,
)
from mqr_discover.tracks._label import (
    LABEL_INTERVAL_S,
    bridged_turning,
    end_direction_error,
    label_track,
    normalised_turning,
)
from mqr_discover.tracks._model import Drive, trajectory
from mqr_discover.tracks._velocity import estimate_noise, smooth
from reference_model import CampaignDesign, InputError, RollerParameters, simulate

PARAMS = RollerParameters()


def _ode_positions(theta, t, frequency_hz, field_T, phase_deg, params):
    """Positions [µm] of the continuous model with a field phase, by an adaptive ODE solver.

    theta: m [pA m²] and v_e(0) [µm/s]; field B0 (cos(ωt + φ), -sin(ωt + φ)).
    """
    omega, phase = 2 * np.pi * frequency_hz, np.radians(phase_deg)
    v0 = np.hypot(theta[3], theta[4])
    g = params.g * 1e6 * 1e-12  # µm/s per (pA m² T)

    def rhs(time, y):
        mx, my, mz, angle = y[:4]
        bx = field_T * np.cos(omega * time + phase)
        by = -field_T * np.sin(omega * time + phase)
        vx = v0 * np.cos(angle) + g * mz * bx
        vy = v0 * np.sin(angle) + g * mz * by
        w = np.array(
            [
                -params.c * vy * 1e-6,
                params.c * vx * 1e-6,
                params.mu_perp * (mx * by - my * bx) * 1e-12,
            ]
        )
        dm = np.cross(w, y[:3])
        return [dm[0], dm[1], dm[2], w[2], vx, vy]

    y0 = [*theta[:3], np.arctan2(theta[4], theta[3]), 0.0, 0.0]
    sol = solve_ivp(rhs, (0, t[-1]), y0, t_eval=t, method="DOP853", rtol=1e-11, atol=1e-12)
    return sol.y[4:6].T


@pytest.mark.parametrize("phase_deg", [0.0, 37.0, -120.0])
def test_model_with_field_phase_matches_an_independent_ode_solution(phase_deg):
    dt, n = 1 / 30, 61
    t = np.arange(n) * dt
    thetas = np.array([[3.0, -8.0, 12.0, 60.0, -90.0], [-1.0, 0.5, -2.0, -30.0, 150.0]])
    drive = Drive(1.5, 11.2, dt, PARAMS)
    model, _ = trajectory(thetas, n, drive, phase_deg)
    # one phase per candidate gives the same as one call per phase
    each, _ = trajectory(thetas, n, drive, np.array([phase_deg, phase_deg + 90.0]))
    assert np.allclose(each[0], model[0]) and not np.allclose(each[1], model[1])
    for theta, pos in zip(thetas, model, strict=True):
        ode = _ode_positions(theta, t, 1.5, 11.2e-3, phase_deg, PARAMS)
        other = _ode_positions(theta, t, 1.5, 11.2e-3, phase_deg + 90.0, PARAMS)
        # RK4 at dt/7 ≈ 4.8 ms is converged far below the micrometres that a wrong phase moves
        assert np.max(np.abs(pos - ode)) < 1e-3
        assert np.max(np.abs(other - ode)) > 1.0


def _table(frames_by_particle, rng):
    rows = []
    for pid, frames in frames_by_particle.items():
        for f in frames:
            rows.append((f, pid, 100 + f + rng.normal(0, 0.1), 50 + 0.5 * f))
    return pd.DataFrame(rows, columns=["frame", "particle", "x", "y"])


def test_short_gappy_and_nan_particles_are_reported_not_dropped(rng):
    table = _table(
        {
            1: range(20),
            2: range(5),
            3: [*range(10), *range(12, 20)],
            4: [*range(12), 11],
            5: range(15),
            6: [*range(10), *range(20, 30)],
        },
        rng,
    )
    table.loc[(table.particle == 5) & (table.frame == 7), "x"] = np.nan
    tracks, skipped = split_tracks(table.sample(frac=1.0, random_state=0), pixel_size_um=0.5)
    assert [t.particle for t in tracks] == [1, 3]  # a 2-frame gap is bridged
    assert tracks[1].n_missing == 2 and tracks[1].n_frames == 18 and tracks[1].span == 20
    reasons = {s.particle: s.reason for s in skipped}
    assert set(reasons) == {2, 4, 5, 6}
    assert "fewer than 10" in reasons[2]
    assert "gap of 10 missing frames" in reasons[6] and "--max-gap-frames" in reasons[6]
    assert "more than once" in reasons[4]
    assert "NaN" in reasons[5]
    assert np.allclose(tracks[0].xy_um[:, 1], 0.5 * (50 + 0.5 * np.arange(20)))  # sorted by frame


def test_a_particle_is_cut_at_its_merged_spots_and_its_longest_piece_kept(rng):
    table = _table({1: range(60), 2: range(40), 3: range(30), 4: range(30)}, rng)
    # one spot is about 1000 bright: two rollers in one spot are twice as bright
    table["mass"] = rng.normal(1000.0, 30.0, len(table))
    merged = ((table.particle == 1) & table.frame.isin([20, 21])) | (
        (table.particle == 2) & (table.frame % 8 == 4)
    )
    table.loc[merged, "mass"] = 2000.0
    table.loc[(table.particle == 4) & (table.frame == 9), "mass"] = 1300.0  # bright, not double
    tracks, skipped = split_tracks(table, pixel_size_um=1.0)
    by_id = {t.particle: t for t in tracks}
    assert sorted(by_id) == [1, 3, 4]
    # particle 1: pieces of 20 and 38 frames around the two merged ones; the later is kept
    assert by_id[1].first_frame == 22 and by_id[1].n_frames == 38 and by_id[1].n_merged_cut == 22
    assert by_id[3].n_merged_cut == 0 and by_id[4].n_merged_cut == 0 and by_id[4].n_frames == 30
    (s,) = skipped
    assert s.particle == 2 and s.kind == "merged" and s.n_frames == 40
    assert "first at frame 4" in s.reason and "--merged-mass" in s.reason
    # without the mass column, or with a higher bound, nothing is cut
    assert len(split_tracks(table.drop(columns="mass"), pixel_size_um=1.0)[0]) == 4
    assert len(split_tracks(table, pixel_size_um=1.0, merged_mass=2.5)[0]) == 4
    # a mass column that is no brightness (median not positive) cuts nothing
    assert len(split_tracks(table.assign(mass=-table.mass), pixel_size_um=1.0)[0]) == 4


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda t: t.drop(columns="y"), "lacks column(s) y"),
        (lambda t: t.assign(x=t.x.astype(object).where(t.frame != 3, "oops")), "non-numeric"),
        (lambda t: t.assign(frame=t.frame + 0.5), "whole numbers"),
        (lambda t: t.iloc[:0], "no rows"),
    ],
)
def test_malformed_tables_raise_clear_errors(change, message, rng):
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")):
        split_tracks(change(_table({1: range(20)}, rng)), pixel_size_um=1.0)


def test_noise_estimate_recovers_the_planted_noise():
    """Several seeds of a turning track: σ̂ within 4 standard errors of σ (SE from n)."""
    t = np.arange(400) * 0.04
    clean = np.column_stack((100 * np.sin(1.3 * t) + 20 * t, 80 * np.cos(0.9 * t)))
    for seed, sigma in enumerate((0.1, 0.3, 1.0)):
        noisy = clean + sigma * np.random.default_rng(seed).standard_normal(clean.shape)
        se = sigma / np.sqrt(2 * noisy.size) * 2  # residual df ~ half the samples
        assert abs(estimate_noise(noisy) - sigma) < 4 * se + 0.02 * sigma


@pytest.mark.parametrize("fps", [10.0, 25.0, 30.0])
def test_normalised_turning_is_the_rate_times_ten_ms_at_any_frame_rate(fps):
    rate_deg_s = -37.0  # clockwise circle
    t = np.arange(int(8 * fps) + 1) / fps
    angle = np.radians(rate_deg_s) * t
    velocity = 90.0 * np.column_stack((np.cos(angle), np.sin(angle)))
    assert normalised_turning(velocity, 1 / fps) == pytest.approx(rate_deg_s * 0.01, rel=1e-9)


def _circle(rate_deg_s, n, dt, radius_um=40.0):
    angle = np.radians(rate_deg_s) * np.arange(n) * dt
    return radius_um * np.column_stack((np.sin(angle), -np.cos(angle)))


def _label(raw, dt, *, confidence, rng):
    """The label of a noisy track as ``tracks`` makes it: smoothed, then 200 replicates."""
    s = smooth(raw, dt)
    return label_track(
        raw,
        s.position_um,
        s.velocity_um_s,
        s.window,
        s.noise_um,
        dt,
        threshold_deg=0.01,
        n_bootstrap=200,
        confidence=confidence,
        rng=rng,
    )


def test_bootstrap_interval_covers_the_true_turning_as_often_as_it_claims():
    """40 noise draws of a circle turning at 1.5 °/s (θ̄ = 0.015°): the 90 % interval must cover
    the truth at least as often as the 0.1 % binomial quantile allows."""
    dt, n, truth = 0.04, 101, 0.015
    clean = _circle(1.5, n, dt)
    covered = 0
    for seed in range(40):
        rng = np.random.default_rng(100 + seed)
        raw = clean + 0.3 * rng.standard_normal(clean.shape)
        lab = _label(raw, dt, confidence=0.9, rng=rng)
        covered += lab.low_deg <= truth <= lab.high_deg
    assert covered >= binom.ppf(0.001, 40, 0.9)


def _wiggling(n, dt, *, rate_deg_s, wiggle_deg, wiggle_hz, speed_um_s=50.0, sub=200):
    """A track whose heading turns at ``rate_deg_s`` with an oscillation of ``wiggle_deg`` at
    ``wiggle_hz`` (a roller dragged round by the field), integrated exactly enough on a fine
    grid: positions and the true velocities at the frames."""
    t = np.arange((n - 1) * sub + 1) * dt / sub
    heading = np.radians(rate_deg_s * t + wiggle_deg * np.sin(2 * np.pi * wiggle_hz * t + 0.7))
    v = speed_um_s * np.column_stack((np.cos(heading), np.sin(heading)))
    steps = 0.5 * (v[1:] + v[:-1]) * dt / sub
    xy = np.vstack((np.zeros(2), np.cumsum(steps, axis=0)))
    return xy[::sub], v[::sub]


def test_the_turning_interval_holds_the_smoothers_bias_at_the_ends():
    """A roller dragged round at 3 turns/s, 36° per frame at 30 frames/s, its heading
    wiggling: the Savitzky-Golay end velocities, which set the total turning, are biased by
    more than θ̄ scatters. The interval from the replicates alone covered the truth in 12 of
    these 20 draws; it must cover it as often as 95 % allows."""
    dt, n = 1 / 30, 91
    xy, v = _wiggling(n, dt, rate_deg_s=-1080.0, wiggle_deg=10.0, wiggle_hz=3.0, speed_um_s=80.0)
    truth = float(normalised_turning(v, dt))
    covered, n_draws, estimates = 0, 20, []
    for seed in range(n_draws):
        rng = np.random.default_rng(300 + seed)
        raw = xy + 0.3 * rng.standard_normal(xy.shape)
        lab = _label(raw, dt, confidence=0.95, rng=np.random.default_rng(seed))
        estimates.append(lab.mean_turning_deg)
        covered += lab.low_deg <= truth <= lab.high_deg
    # The case is the smoother's bias: the estimates miss the truth by more than they scatter.
    assert abs(np.mean(estimates) - truth) > np.std(estimates)
    assert covered >= binom.ppf(0.001, n_draws, 0.95)


def test_bridged_turning_keeps_the_turns_made_while_slow():
    """A roller that turns 90° while its speed dips below the floor: the bridged total holds
    the 90°, the step-dropping one loses it; a still particle turns by nothing."""
    dt, n = 0.04, 11
    angle = np.radians(np.r_[np.zeros(5), 90.0 * np.ones(6)])
    speed = np.r_[50.0 * np.ones(4), 1.0, 1.0, 50.0 * np.ones(5)]
    v = speed[:, None] * np.column_stack((np.cos(angle), np.sin(angle)))
    floor = np.full(n, 10.0)
    expected = 90.0 * LABEL_INTERVAL_S / ((n - 1) * dt)
    assert bridged_turning(v, speed, floor, dt) == pytest.approx(expected)
    assert normalised_turning(v, dt, floor) == pytest.approx(0.0)
    still = np.random.default_rng(0).standard_normal((n, 2))
    assert bridged_turning(still, np.hypot(*still.T), floor, dt) == 0.0


def test_the_end_direction_error_vanishes_for_straight_motion_and_grows_with_the_turn():
    errors = [end_direction_error(np.radians(d), at_end=False) for d in (0.0, 5.0, 20.0, 40.0)]
    assert errors[0] == 0.0 and errors[1] < errors[2] < errors[3]
    assert end_direction_error(0.3, at_end=True) == pytest.approx(
        end_direction_error(-0.3, at_end=False)
    )


def test_uncertain_flag_follows_the_noise():
    dt, n = 0.04, 101
    clean = _circle(1.3, n, dt, radius_um=4000.0)  # 90 µm/s, θ̄ = 0.013°: near the threshold
    flags = {}
    for sigma in (0.01, 1.0):
        rng = np.random.default_rng(5)
        raw = clean + sigma * rng.standard_normal(clean.shape)
        lab = _label(raw, dt, confidence=0.95, rng=rng)
        flags[sigma] = lab.uncertain
        if sigma < 0.01:
            assert lab.label == 1 and lab.mean_turning_deg == pytest.approx(0.013, abs=1e-3)
    assert flags == {0.01: False, 1.0: True}


@pytest.fixture(scope="module")
def rollers():
    """Ten rollers of the paper's distribution at 1.5 and 2 Hz (seed not used elsewhere)."""
    return CampaignDesign(frequencies_hz=(1.5, 2.0), n_per_frequency=5).sample(seed=90210)


def test_labels_from_tracks_agree_with_the_simulator(rollers):
    truth = simulate(rollers)
    agree, n = 0, 0
    for f in (1.5, 2.0):
        sel = np.flatnonzero(rollers.frequency_hz == f)
        table = simulate_tracks(
            rollers.take(sel), frame_interval_s=0.04, n_frames=251, noise_um=0.3, seed=int(f * 10)
        )
        res = analyze_tracks(table, TracksSettings(0.04, 1.0, f, n_bootstrap=0))
        measured = res.table.set_index("particle").loc[rollers.roller_id[sel], "label"].to_numpy()
        keep = truth.label[sel] != 2
        agree += int(np.sum(measured[keep] == truth.label_names[sel][keep]))
        n += int(keep.sum())
    # the target is 98 %: allow what a 2 % error rate gives at the 99.9 % binomial quantile
    assert n - agree <= binom.ppf(0.999, n, 0.02)


def test_round_trip_infers_the_planted_state_within_its_uncertainty():
    """simulate -> 30 frames/s with 0.3 µm noise -> infer over 2 s: each converged estimate is
    within 5 of its own standard errors of the truth, and the residual matches the noise."""
    initial = CampaignDesign(frequencies_hz=(0.86,), n_per_frequency=3).sample(seed=5150)
    dt, noise = 1 / 30, 0.3
    table = simulate_tracks(initial, frame_interval_s=dt, n_frames=91, noise_um=noise, seed=4)
    settings = TracksSettings(
        dt, 1.0, 0.86, infer=True, n_bootstrap=0, fit=InferSettings(fit_window_s=2.0)
    )
    t = analyze_tracks(table, settings).table.set_index("particle").loc[initial.roller_id]
    assert t["converged"].all()
    # the rms residual of 2n numbers with 7 fitted has a spread of about σ/sqrt(4n)
    assert np.all(np.abs(t["rms_um"] - noise) < 5 * noise / np.sqrt(4 * 61))
    m_true = initial.m0_Am2
    for k, axis in enumerate("xyz"):
        z = (t[f"m0_{axis}_Am2"] - m_true[:, k]) / t[f"m0_{axis}_err_Am2"]
        assert np.all(np.abs(z) < 5), (axis, z)
    z_v0 = (t["v0_um_s"] - initial.v0_um_s) / t["v0_err_um_s"]
    d_psi = (t["psi_deg"] - initial.psi_deg + 180.0) % 360.0 - 180.0
    assert np.all(np.abs(z_v0) < 5) and np.all(np.abs(d_psi / t["psi_err_deg"]) < 5)
    assert (t["predicted_label"] == simulate(initial).label_names).all()


def test_a_field_phase_is_inferred_in_the_field_frame():
    """Tracks of a roller whose field starts at φ = 50° are its φ = 0 tracks turned by -50°;
    the inferred state, given in the field's frame, is the same either way."""
    initial = CampaignDesign(frequencies_hz=(1.0,), n_per_frequency=1).sample(seed=777)
    dt = 0.04
    base = simulate_tracks(
        initial, frame_interval_s=dt, n_frames=51, noise_um=0.2, seed=9, y_axis="up"
    )
    c, s = np.cos(np.radians(-50.0)), np.sin(np.radians(-50.0))
    turned = base.assign(x=c * base.x - s * base.y, y=s * base.x + c * base.y)
    fit = InferSettings(fit_window_s=2.0)
    common = {"infer": True, "n_bootstrap": 0, "fit": fit, "y_axis": "up"}
    plain = analyze_tracks(base, TracksSettings(dt, 1.0, 1.0, **common))
    phased = analyze_tracks(turned, TracksSettings(dt, 1.0, 1.0, field_phase_deg=50.0, **common))
    a, b = plain.table.iloc[0], phased.table.iloc[0]
    for col in ("m0_x_Am2", "m0_y_Am2", "m0_z_Am2"):
        assert b[col] == pytest.approx(a[col], abs=3 * a[col.replace("_Am2", "_err_Am2")] + 1e-15)
    assert abs((b["psi_deg"] - a["psi_deg"] + 180) % 360 - 180) < 3 * a["psi_err_deg"] + 1e-6
    assert b["mean_turning_deg"] == pytest.approx(a["mean_turning_deg"], rel=1e-6)


def test_results_do_not_depend_on_row_order_and_ep_sets_the_noise_when_the_data_agree():
    initial = CampaignDesign(frequencies_hz=(2.0,), n_per_frequency=3).sample(seed=31337)
    table = simulate_tracks(initial, frame_interval_s=0.04, n_frames=200, noise_um=0.3, seed=1)
    settings = TracksSettings(0.04, 1.0, 2.0, n_bootstrap=50, seed=3)
    a = analyze_tracks(table, settings).table
    b = analyze_tracks(table.sample(frac=1.0, random_state=1), settings).table
    pd.testing.assert_frame_equal(a, b)
    assert (a["noise_source"] == "estimate").all()
    # an ep within the estimate's standard error is trackpy's word, and is used
    c = analyze_tracks(table.assign(ep=0.3), settings).table
    assert np.allclose(c["noise_um"], 0.3) and (c["noise_source"] == "ep").all()
    # an ep 30 % low (as trackpy's often is) disagrees with the data: the estimate is used
    d = analyze_tracks(table.assign(ep=0.21), settings).table
    assert (d["noise_source"] == "estimate (ep disagrees)").all()
    assert np.allclose(d["noise_um"], a["noise_um"])
    assert np.all(np.abs(d["noise_um"] - 0.3) < 4 * d["noise_estimated_err_um"])


@pytest.mark.parametrize(("window", "order"), [(5, 3), (7, 4), (23, 3)])
def test_vectorised_savitzky_golay_equals_scipy_interp_mode(window, order):
    from scipy.signal import savgol_filter

    from mqr_discover.tracks._velocity import smooth_track

    xy = np.random.default_rng(window).standard_normal((4, 57, 2)).cumsum(axis=1)
    pos, vel = smooth_track(xy, 0.04, window, order)
    ref_pos = savgol_filter(xy, window, order, axis=1, mode="interp")
    ref_vel = savgol_filter(xy, window, order, deriv=1, delta=0.04, axis=1, mode="interp")
    assert np.allclose(pos, ref_pos, atol=1e-10) and np.allclose(vel, ref_vel, atol=1e-8)


@pytest.mark.parametrize("noise", [0.0, 1e-9, 0.3])
def test_a_particle_stuck_in_place_is_straight(noise):
    """Pure noise (or none: rounding alone) has no direction: its velocities are below the noise
    they carry, so the particle is straight, never a turn."""
    rng = np.random.default_rng(11)
    n = 100
    table = pd.DataFrame(
        {
            "frame": np.arange(n),
            "particle": 3,
            "x": 512.3 + noise * rng.standard_normal(n),
            "y": 500.7 + noise * rng.standard_normal(n),
        }
    )
    row = analyze_tracks(table, TracksSettings(0.04, 0.65, 1.0, infer=True)).table.iloc[0]
    assert row["label"] == "straight" and not row["label_uncertain"]
    assert row["mean_turning_deg"] == 0.0
    assert np.isfinite(row["rms_um"]) and row["v0_um_s"] >= 0


def test_the_phase_belongs_to_the_recording():
    """A particle first seen at frame k starts with the field at phase ω k Δt + φ."""
    drive = Drive(1.5, 11.2, 0.04, PARAMS)
    assert drive.start_phase_deg(30.0, 0) == pytest.approx(30.0)
    assert drive.start_phase_deg(30.0, 5) == pytest.approx((30.0 + 360.0 * 1.5 * 0.2) % 360.0)
    # exact for frames far into a long recording (no loss to the size of ω k Δt)
    assert drive.start_phase_deg(0.0, 10**9) == pytest.approx(0.0, abs=1e-6)


def test_the_noise_estimates_standard_error_is_what_its_spread_is():
    """Over 200 noise draws of a moving track, the spread of σ̂ matches its computed standard
    error within the sampling error of a standard deviation from 200 values (±15 % at 3 SE)."""
    from mqr_discover.tracks._velocity import noise_estimate

    t = np.arange(150) * 0.04
    clean = np.column_stack((60 * t + 5 * np.sin(2 * t), 30 * np.cos(1.1 * t)))
    rng = np.random.default_rng(2024)
    draws = [noise_estimate(clean + 0.3 * rng.standard_normal(clean.shape)) for _ in range(200)]
    sigma, se = np.array(draws).T
    assert abs(np.mean(sigma) - 0.3) < 3 * np.std(sigma) / np.sqrt(200) + 0.003
    assert np.std(sigma) == pytest.approx(np.median(se), rel=3 * np.sqrt(1 / (2 * 199)))


def test_gaps_are_bridged_for_the_label_and_left_out_of_the_fit():
    """A track with trackpy-style gaps (memory) gives the same label and state as the whole
    track, within the state's standard errors."""
    initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=1).sample(seed=4711)
    full = simulate_tracks(initial, frame_interval_s=0.04, n_frames=101, noise_um=0.3, seed=8)
    first = int(full["frame"].min())
    gappy = full[~full["frame"].isin(first + np.array([7, 8, 30, 31, 32, 55, 80, 81]))]
    settings = TracksSettings(
        0.04, 1.0, 1.5, infer=True, n_bootstrap=0, fit=InferSettings(fit_window_s=2.0)
    )
    a = analyze_tracks(full, settings).table.iloc[0]
    b = analyze_tracks(gappy, settings).table.iloc[0]
    assert b["n_missing_frames"] == 8 and b["label"] == a["label"] and b["converged"]
    assert b["fit_frames"] == a["fit_frames"] - 5  # the frames missing in the 2 s window
    for col in ("m0_x_Am2", "m0_y_Am2", "m0_z_Am2", "v0_um_s"):
        err = col.replace("_Am2", "_err_Am2").replace("_um_s", "_err_um_s")
        assert abs(b[col] - a[col]) < 3 * b[err]


def test_most_particles_fragments_warns_with_the_search_range_the_data_need():
    """Tracks cut every 5 frames, as a too small search_range leaves them: the warning gives the
    step the data imply (the planted speed) and a search range above it."""
    n, speed_px = 60, 7.0  # px per frame
    rows = []
    for pid in range(6):
        for f in range(n):
            rows.append((f, pid * 100 + f // 5, 50 + speed_px * f, 100 + 80 * pid))
    table = pd.DataFrame(rows, columns=["frame", "particle", "x", "y"])
    whole = table.assign(particle=table["particle"] // 100)
    extra = whole.assign(particle=whole["particle"] + 1000, y=whole["y"] + 5000)
    result = analyze_tracks(
        pd.concat([table, extra]), TracksSettings(0.04, 0.5, 1.0, n_bootstrap=0)
    )
    (warning,) = [w for w in result.warnings if "fragments" in w]
    assert "72 of 78" in warning
    step = float(warning.split(" apart")[0].split("are ")[-1].split(" px")[0])
    assert step == pytest.approx(speed_px, rel=1e-6)
    needed = float(warning.split("search_range of at least ")[1].split(" px")[0])
    assert needed > speed_px
    assert not any(
        "fragments" in w
        for w in analyze_tracks(extra, TracksSettings(0.04, 0.5, 1.0, n_bootstrap=0)).warnings
    )


def test_a_mirrored_recording_says_which_options_to_check():
    initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=4).sample(seed=1618)
    table = simulate_tracks(
        initial, frame_interval_s=0.04, n_frames=76, noise_um=0.3, seed=2, y_axis="up"
    )
    settings = TracksSettings(
        0.04, 1.0, 1.5, infer=True, n_bootstrap=0, fit=InferSettings(fit_window_s=2.0, max_rounds=1)
    )
    result = analyze_tracks(table, settings)
    assert any("most fits did not converge" in w and "--y-axis" in w for w in result.warnings)
    assert "warning: most fits did not converge" in result.summary()
    fixed = analyze_tracks(table, dataclasses.replace(settings, y_axis="up"))
    assert not fixed.warnings and fixed.table["converged"].all()


def test_the_fits_do_not_depend_on_the_number_of_processes():
    """Each particle's fit draws from its own stream: one process or two, the same table."""
    initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=8).sample(seed=4242)
    table = simulate_tracks(initial, frame_interval_s=0.04, n_frames=40, noise_um=0.3, seed=3)
    fit = InferSettings(fit_window_s=1.0, n_starts=16, max_rounds=1, n_stages=1)
    results = [
        analyze_tracks(
            table, TracksSettings(0.04, 1.0, 1.5, infer=True, n_bootstrap=0, fit=fit, n_workers=n)
        ).table
        for n in (1, 2)
    ]
    pd.testing.assert_frame_equal(results[0], results[1])


def test_the_ratios_uncertainty_widens_each_states_errors_as_propagated():
    """A state's covariance carries the ratios' covariance through G = -(JᵀJ)⁻¹ Jᵀ ∂r/∂q: a
    known covariance widens every error, the estimates stay where they are."""
    initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=3).sample(seed=2718)
    table = simulate_tracks(initial, frame_interval_s=0.04, n_frames=51, noise_um=0.3, seed=8)
    fit = InferSettings(fit_window_s=2.0, n_starts=64, max_rounds=2)
    plain = TracksSettings(0.04, 1.0, 1.5, infer=True, n_bootstrap=0, fit=fit)
    a = analyze_tracks(table, plain).table
    covariance = ((0.02**2, 0.0), (0.0, 0.01**2))
    b = analyze_tracks(table, dataclasses.replace(plain, ratio_covariance=covariance)).table
    np.testing.assert_allclose(b["m0_norm_Am2"], a["m0_norm_Am2"], rtol=1e-12)
    for col in ("m0_norm_err_Am2", "m0_elevation_err_deg", "v0_err_um_s"):
        assert np.all(b[col] >= a[col] * (1 - 1e-9)) and np.any(b[col] > 1.01 * a[col]), col
    with pytest.raises(InputError):
        dataclasses.replace(plain, ratio_covariance=((1.0, 2.0), (2.0, 1.0)))


def _four_rollers_at_1_5_hz() -> pd.DataFrame:
    """Four rollers of the default mobilities at 1.5 Hz, 2 s at 25 frames/s, 0.3 µm noise."""
    initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=4).sample(seed=4040)
    return simulate_tracks(initial, frame_interval_s=0.04, n_frames=51, noise_um=0.3, seed=1)


def test_a_weak_orientation_decision_is_a_warning_with_the_counts():
    """At a wrong frequency few probes converge in either handedness: the y axis chosen is a
    guess, and the summary says so with the counts (it used to decide on one probe)."""
    table = _four_rollers_at_1_5_hz()
    settings = TracksSettings(
        0.04,
        1.0,
        4.0,
        y_axis="auto",
        n_bootstrap=0,
        orientation_particles=4,
        fit=InferSettings(fit_window_s=2.0, n_starts=32),
    )
    result = analyze_tracks(table, settings)
    assert not result.orientation.determined
    assert any("decided weakly" in w and "converged" in w for w in result.warnings)
    right = analyze_tracks(table, dataclasses.replace(settings, frequency_hz=1.5))
    assert right.orientation.determined and right.orientation.y_axis == "down"
    assert not any("decided weakly" in w for w in right.warnings)


def test_at_mobilities_where_few_probes_converge_each_particle_gets_one_round_of_starts():
    """Planted: tracks of the default mobilities analysed with a far slip mobility: the probes
    mostly fail, so the particles are fitted with one round of starts and a warning says why;
    at the right mobilities the fits use their rounds as set (and no such warning)."""
    table = _four_rollers_at_1_5_hz()
    settings = TracksSettings(
        0.04,
        1.0,
        1.5,
        y_axis="auto",
        infer=True,
        n_bootstrap=0,
        orientation_particles=4,
        fit=InferSettings(fit_window_s=2.0, n_starts=32, max_rounds=2),
    )
    wrong = analyze_tracks(table, settings, PARAMS.replace(mu_perp=8 * PARAMS.mu_perp))
    probes = [p for p in wrong.orientation.probes if p.y_axis == wrong.orientation.y_axis]
    assert 2 * sum(p.converged for p in probes) < len(probes)
    assert any("one round of starts" in w for w in wrong.warnings)
    assert (wrong.table["n_starts"] == 32).all()
    right = analyze_tracks(table, settings, PARAMS)
    assert not any("one round of starts" in w for w in right.warnings)
    assert right.table["converged"].all()
