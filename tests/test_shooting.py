"""The shooting kernel: the simulator's own arithmetic, checked once per drive."""

from __future__ import annotations

import numpy as np
import pytest

from reference_model import (
    UM_PER_M,
    InitialConditions,
    InputError,
    RollerParameters,
    Shooter,
    SimulationSettings,
    simulate_trajectories,
)

PARAMS = RollerParameters(mu_perp=1.3e14, mu_t=3.1e13)
DT, FRAME, N = 1.0 / 30.0 / 7.0, 1.0 / 30.0, 46


def test_the_shooter_gives_the_simulators_positions_to_rounding():
    rng = np.random.default_rng(5)
    m = rng.normal(size=(9, 3)) * 5e-12
    v = rng.normal(size=(9, 2)) * 60.0
    pos = Shooter(2.0, 11.2, PARAMS, DT, FRAME, N).positions(m, v)
    initial = InitialConditions.from_arrays(
        frequency_hz=2.0,
        field_mT=11.2,
        m0_Am2=m,
        v0_um_s=np.hypot(v[:, 0], v[:, 1]),
        psi_deg=np.degrees(np.arctan2(v[:, 1], v[:, 0])) % 360.0,
    )
    settings = SimulationSettings(dt_s=DT, duration_s=(N - 1) * FRAME, sample_interval_s=FRAME)
    reference = simulate_trajectories(initial, PARAMS, settings, trajectory_interval_s=FRAME)
    scale = np.max(np.abs(pos))
    assert np.max(np.abs(reference.position_m * UM_PER_M - pos)) < 1e-12 * scale


def test_a_candidate_the_step_cannot_integrate_is_inf_not_an_error():
    m = np.array([[1e-12, 0.0, 0.0], [1e-6, 0.0, 0.0], [np.nan, 0.0, 0.0]])
    pos = Shooter(1.0, 11.2, PARAMS, DT, FRAME, N).positions(m, np.full((3, 2), 30.0))
    assert np.all(np.isfinite(pos[0])) and np.all(np.isinf(pos[1:]))


@pytest.mark.parametrize(
    "change", [{"dt_s": 0.011}, {"dt_s": -1.0}, {"n_frames": 1}, {"frequency_hz": np.inf}]
)
def test_a_drive_it_cannot_integrate_is_refused_once(change):
    kwargs = {
        "frequency_hz": 1.0,
        "field_mT": 11.2,
        "params": PARAMS,
        "dt_s": DT,
        "frame_interval_s": FRAME,
        "n_frames": N,
    } | change
    with pytest.raises(InputError):
        Shooter(**kwargs)
