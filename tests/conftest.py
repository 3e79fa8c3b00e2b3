"""Shared fixtures: small, fast data sets built with the reference simulator."""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator
from pathlib import Path

# Two test workers share two cores: OpenBLAS's own threads on top of them oversubscribe the
# cores, and its threads spin while they wait (the weak-form SINDy fit took 8 s alone with one
# thread, 15 s with two, and over 15 minutes beside a second worker). The variable reaches the
# xdist workers and the command-line subprocesses; threadpoolctl covers a BLAS already loaded.
# Numba's threads are left alone: tests ask for them explicitly (n_threads, --threads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import pytest
from helpers import forbidden_kernels
from threadpoolctl import threadpool_limits

from reference_model import (
    CampaignDesign,
    InitialConditions,
    RollerParameters,
    SimulationSettings,
    simulate_trajectories,
)

threadpool_limits(int(os.environ["OPENBLAS_NUM_THREADS"]), user_api="blas")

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


@pytest.fixture(scope="session")
def tiny_sindy_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A SINDy dataset on disk: 12 rollers (3 frequencies x 2 fields x 2), 1 s."""
    from mqr_discover import PRESETS, generate

    out = tmp_path_factory.mktemp("sindy") / "data"
    preset = PRESETS["sindy"].with_overrides(
        frequencies_hz=(0.86, 1.5, 2.75),
        fields_mT=(6.0, 16.0),
        n_per_frequency=2,
        keep_per_frequency=2,
        duration_s=1.0,
    )
    generate(out, preset, seed=3)
    return out


@pytest.fixture
def few_resamples(monkeypatch: pytest.MonkeyPatch) -> None:
    """``fit-sindy`` on the command line bootstraps ``FEW_RESAMPLES`` times: for tests of the
    command, not of the bootstrap. The options it passes (formulation, library) still reach the
    settings, and everything else keeps its default."""
    from helpers import FEW_RESAMPLES

    import mqr_discover.cli._sindy as command
    from mqr_discover.sindy._settings import SindySettings

    few = functools.partial(
        SindySettings, n_bootstrap=FEW_RESAMPLES, n_bootstrap_estimate=FEW_RESAMPLES
    )
    monkeypatch.setattr(command, "SindySettings", few)
