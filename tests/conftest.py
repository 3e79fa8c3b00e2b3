"""Shared fixtures: small, fast data sets built with the reference simulator."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from helpers import forbidden_kernels

from reference_model import (
    CampaignDesign,
    InitialConditions,
    RollerParameters,
    SimulationSettings,
    simulate_trajectories,
)

#: File units of ``vx vy mx my mz Bx By dBx dBy`` (SI in Trajectories.data) to the scaled units.
TO_SCALED = np.array([1e6, 1e6, 1e12, 1e12, 1e12, 1e3, 1e3, 1e3, 1e3])


@pytest.fixture(scope="session")
def small_campaign() -> InitialConditions:
    """240 random rollers at three frequencies (paper distributions)."""
    return CampaignDesign(frequencies_hz=(0.46, 1.5, 2.0), n_per_frequency=80).sample(seed=7)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def small_trajectories() -> tuple[list[np.ndarray], list[np.ndarray]]:
    """36 noise-free rollers (3 frequencies x 3 field magnitudes x 4), 0.5 s every 5 ms, scaled.

    Two field magnitudes instead of three leave the library nearly singular (condition number
    1e8 instead of 2e4), and 1 % noise then defeats every equation.
    """
    design = CampaignDesign(
        frequencies_hz=(0.86, 1.5, 2.75), fields_mT=(6.0, 11.2, 16.0), n_per_frequency=4
    )
    traj = simulate_trajectories(
        design.sample(11),
        RollerParameters(),
        SimulationSettings(duration_s=0.5),
        trajectory_interval_s=0.005,
    )
    z = [traj.data[k, :, 2:] * TO_SCALED for k in range(len(traj.roller_id))]
    return z, [traj.t_s] * len(z)


@pytest.fixture
def no_simulation() -> Iterator[None]:
    """Any simulation fails the test: for inputs that must be refused before computing."""
    with forbidden_kernels():
        yield
