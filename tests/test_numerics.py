"""Numerics of the reference model: convergence, conserved quantities, known limits."""

from __future__ import annotations

import numpy as np
import pytest

from reference_model import (
    CampaignDesign,
    InitialConditions,
    Label,
    RollerParameters,
    SimulationSettings,
    simulate,
    simulate_trajectories,
)

HORIZON_S = 1.0  # short enough that sensitivity to perturbations does not dominate


def _final_state(ic: InitialConditions, scheme: str, dt: float) -> np.ndarray:
    """(K, 7): position, velocity and moment at the horizon, in µm, µm/s and pAm2."""
    settings = SimulationSettings(
        scheme=scheme, dt_s=dt, duration_s=HORIZON_S, sample_interval_s=0.04
    )  # type: ignore[arg-type]
    tr = simulate_trajectories(ic, settings=settings, trajectory_interval_s=HORIZON_S)
    end = tr.data[:, -1]
    return np.column_stack((end[:, 0:4] * 1e6, end[:, 4:7] * 1e12))


@pytest.fixture(scope="module")
def rollers() -> InitialConditions:
    return CampaignDesign(frequencies_hz=(0.86, 2.0), n_per_frequency=6).sample(seed=3)


@pytest.fixture(scope="module")
def reference(rollers: InitialConditions) -> np.ndarray:
    return _final_state(rollers, "rk4", 2.5e-4)


def _order(errors: list[float], dts: list[float]) -> float:
    return float(np.polyfit(np.log(dts), np.log(errors), 1)[0])


def test_rk4_converges_with_fourth_order(rollers, reference):
    """Global error C dt^4 (1 + O(dt)): the order measured from halving dt is 4 up to a
    correction that shrinks with dt. On 20, 10 and 5 ms the errors (about 5e-2 down to 2e-4 on
    states of order 100) sit far above both rounding (~1e-12 here) and the error of the 0.25 ms
    reference ((0.25/5)^4 ≈ 6e-6 of the smallest error), so neither bends the slope; ±0.5 leaves
    room for the O(dt) correction, while a second- or third-order scheme (slope 2 or 3) fails."""
    dts = [0.02, 0.01, 0.005]
    errors = [np.abs(_final_state(rollers, "rk4", dt) - reference).max() for dt in dts]
    assert errors[-1] < 1e-3 * np.abs(reference).max()
    assert 3.5 <= _order(errors, dts) <= 4.5
    local = np.log2(np.asarray(errors[:-1]) / np.asarray(errors[1:]))  # each halving on its own
    assert np.all((local >= 3.5) & (local <= 4.5))


def test_paper_scheme_is_first_order_and_converges_to_the_same_trajectories(rollers, reference):
    dts = [1e-3, 5e-4, 2.5e-4]
    errors = [np.abs(_final_state(rollers, "paper", dt) - reference).max() for dt in dts]
    assert 0.8 <= _order(errors, dts) <= 1.3
    assert errors[-1] < 2e-2 * np.abs(reference).max()


@pytest.mark.parametrize("scheme", ["rk4", "paper"])
def test_moment_magnitude_and_electric_speed_are_conserved(scheme, rollers):
    settings = SimulationSettings(scheme=scheme, duration_s=2.0)  # type: ignore[arg-type]
    tr = simulate_trajectories(rollers, settings=settings)
    m = np.linalg.norm(tr.moment_Am2, axis=-1)
    np.testing.assert_allclose(m, np.broadcast_to(m[:, :1], m.shape), rtol=1e-12)
    g = RollerParameters().g
    v_e = tr.velocity_m_s - g * tr.moment_Am2[:, :, 2:3] * tr.field_T
    np.testing.assert_allclose(
        np.linalg.norm(v_e, axis=-1) * 1e6,
        np.broadcast_to(rollers.v0_um_s[:, None], m.shape),
        rtol=1e-12,
    )


@pytest.mark.parametrize("scheme", ["rk4", "paper"])
def test_no_field_gives_a_straight_line_at_v0(scheme):
    ic = InitialConditions.from_arrays(
        frequency_hz=1.0,
        field_mT=0.0,
        m0_Am2=[[1e-11, 2e-12, 5e-12]] * 2,
        v0_um_s=[50.0, 150.0],
        psi_deg=[20.0, 250.0],
    )
    settings = SimulationSettings(scheme=scheme, duration_s=3.0)  # type: ignore[arg-type]
    tr = simulate_trajectories(ic, settings=settings)
    psi = np.radians(ic.psi_deg)
    expected = (ic.v0_um_s[:, None, None] * tr.t_s[None, :, None]) * np.stack(
        (np.cos(psi), np.sin(psi)), axis=-1
    )[:, None, :]
    np.testing.assert_allclose(tr.position_m * 1e6, expected, atol=1e-9)
    result = simulate(ic, settings=settings)
    assert np.all(result.mean_turning_deg == 0.0)
    assert np.all(result.label == Label.STRAIGHT)


@pytest.mark.parametrize("scheme", ["rk4", "paper"])
def test_static_field_rolls_perpendicular_to_the_field(scheme):
    ic = InitialConditions.from_arrays(
        frequency_hz=0.0,
        m0_Am2=[[1e-11, 0.0, 0.0]] * 3,
        v0_um_s=100.0,
        psi_deg=[30.0, 100.0, 200.0],
    )
    settings = SimulationSettings(scheme=scheme, duration_s=10.0)  # type: ignore[arg-type]
    v = simulate_trajectories(ic, settings=settings).velocity_m_s[:, -1]
    angle = np.degrees(np.arctan2(v[:, 1], v[:, 0]))
    np.testing.assert_allclose(np.abs(angle), 90.0, atol=0.01)  # B is along x
    np.testing.assert_allclose(np.linalg.norm(v, axis=1) * 1e6, 100.0, rtol=1e-6)


def test_strong_moment_circles_clockwise_with_radius_v_over_omega():
    f, v0 = 0.5, 100.0
    ic = InitialConditions.from_arrays(
        frequency_hz=f, m0_Am2=[[3e-10, 0.0, 0.0]], v0_um_s=v0, psi_deg=30.0
    )
    # 10x the campaign's largest moment: the RK4 step guard asks for dt <= 2.5 ms
    settings = SimulationSettings(duration_s=10.0, dt_s=2.5e-3)
    result = simulate(ic, settings=settings)
    assert result.label[0] == Label.REGULAR
    # locked to the field, the velocity turns clockwise at ω: -360 f Δt_s degrees per sample
    np.testing.assert_allclose(result.mean_turning_deg[0], -360 * f * 0.01, rtol=0.05)
    late = simulate_trajectories(ic, settings=settings).position_m[0, 600:1000] * 1e6  # 2 turns
    radius = np.linalg.norm(late - late.mean(axis=0), axis=1)
    np.testing.assert_allclose(radius.mean(), v0 / (2 * np.pi * f), rtol=0.03)
    assert radius.std() < 0.05 * radius.mean()  # a circle, not a drifting helix


def test_schemes_agree_on_label_statistics():
    """paper at 0.1 ms and rk4 at 5 ms: the same anomalous fraction within the known spread."""
    ic = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=2000).sample(seed=11)
    rk4 = simulate(ic, settings=SimulationSettings())
    paper = simulate(ic, settings=SimulationSettings(scheme="paper", dt_s=1e-4))
    a_rk4, a_paper = rk4.label == Label.ANOMALOUS, paper.label == Label.ANOMALOUS
    n_rk4, n_paper = int(a_rk4.sum()), int(a_paper.sum())
    assert n_rk4 > 50  # enough anomalous rollers for the comparison to mean something
    # Paired rollers (McNemar): only the discordant ones move the counts, each by ±1, so
    # without a systematic difference n_paper - n_rk4 has standard deviation sqrt(discordant).
    # Rotate–project at 0.1 ms runs a few per cent high (relative) at this frequency: allow 4 %
    # of n_rk4 for that, plus three standard deviations.
    discordant = int((a_rk4 != a_paper).sum())
    assert abs(n_paper - n_rk4) <= 0.04 * n_rk4 + 3 * np.sqrt(max(discordant, 1))
    assert (rk4.label != paper.label).mean() < 0.02


def test_paper_scheme_rejects_a_step_that_turns_a_roller_too_far(small_campaign):
    settings = SimulationSettings(scheme="paper", dt_s=0.05, sample_interval_s=0.05)
    with pytest.raises(ValueError, match="too large for the paper scheme"):
        simulate(small_campaign, settings=settings)
