"""The label rule (docs/model.md) on synthetic series, and the kernels' version of it."""

from __future__ import annotations

import numpy as np
import pytest

from reference_model import (
    Label,
    SimulationSettings,
    classify,
    mean_turning_angle,
    simulate,
    simulate_trajectories,
)


def _circle(turn_deg_per_sample: float, n: int = 1001) -> np.ndarray:
    angle = np.radians(37.0 + turn_deg_per_sample * np.arange(n))
    return 80.0 * np.column_stack((np.cos(angle), np.sin(angle)))


@pytest.mark.parametrize(
    ("series", "label"),
    [
        (_circle(-2.0), Label.REGULAR),  # clockwise, with the field
        (_circle(+2.0), Label.ANOMALOUS),  # counter-clockwise
        (np.tile([[3.0, -4.0]], (1001, 1)), Label.STRAIGHT),
        (_circle(-0.005), Label.STRAIGHT),  # below the 0.01° threshold
    ],
)
def test_label_rule_on_synthetic_velocities(series, label):
    assert classify(mean_turning_angle(series))[()] == label


def test_turning_angle_wraps_each_increment():
    # increments of 170° CCW are not confused with 190° CW across the ±180° cut
    theta = mean_turning_angle(_circle(170.0, n=50))
    np.testing.assert_allclose(theta, 170.0)
    np.testing.assert_allclose(mean_turning_angle(_circle(-179.0, n=50)), -179.0)


def test_threshold_is_respected():
    assert list(classify([0.02, -0.02, 0.01, -0.01, 0.0], 0.01)) == [1, 0, 2, 2, 2]


def test_kernel_winding_equals_atan2_sum(small_campaign):
    """The call-free winding count in the kernels equals the wrapped-atan2 reference."""
    settings = SimulationSettings(duration_s=4.0)
    result = simulate(small_campaign, settings=settings)
    tr = simulate_trajectories(small_campaign, settings=settings)
    np.testing.assert_allclose(
        result.mean_turning_deg, mean_turning_angle(tr.velocity_m_s), atol=1e-9
    )
    speed = np.linalg.norm(tr.velocity_m_s, axis=-1).mean(axis=1)
    np.testing.assert_allclose(result.mean_speed_m_s, speed, rtol=1e-12)
