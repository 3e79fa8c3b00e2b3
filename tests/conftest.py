"""Shared fixtures: small, fast data sets built with the reference simulator."""

from __future__ import annotations

import numpy as np
import pytest

from reference_model import CampaignDesign, InitialConditions


@pytest.fixture(scope="session")
def small_campaign() -> InitialConditions:
    """240 random rollers at three frequencies (paper distributions)."""
    return CampaignDesign(frequencies_hz=(0.46, 1.5, 2.0), n_per_frequency=80).sample(seed=7)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
