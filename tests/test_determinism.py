"""Same seed, same dataset: whatever the chunking, threads or recording."""

from __future__ import annotations

import numpy as np
import pytest

from mqr_discover import read_initial_conditions
from mqr_discover._dataset import write_dataset
from reference_model import (
    CampaignDesign,
    SimulationSettings,
    label_flip_rate,
    rollers_frame,
    simulate,
    simulate_trajectories,
)


@pytest.mark.parametrize("scheme", ["rk4", "paper"])
def test_results_do_not_depend_on_chunks_or_threads(scheme, small_campaign):
    settings = SimulationSettings(
        scheme=scheme, duration_s=2.0, dt_s=5e-3 if scheme == "rk4" else 1e-3
    )  # type: ignore[arg-type]
    a = rollers_frame(simulate(small_campaign, settings=settings, chunk_size=7, n_threads=1))
    b = rollers_frame(simulate(small_campaign, settings=settings, chunk_size=1000, n_threads=2))
    c = rollers_frame(simulate(small_campaign, settings=settings, chunk_size=33, n_threads=3))
    assert a.equals(b) and a.equals(c)


@pytest.mark.parametrize("scheme", ["rk4", "paper"])
def test_recording_kernel_reproduces_the_fast_kernel_bit_for_bit(scheme, small_campaign):
    """Two kernels (labels only, and labels plus trajectories) give the same θ̄ and mean speed
    to the last bit, whether the trajectories are asked for directly or through ``keep``."""
    settings = SimulationSettings(
        scheme=scheme, duration_s=3.0, dt_s=5e-3 if scheme == "rk4" else 1e-3
    )  # type: ignore[arg-type]
    fast = simulate(small_campaign, settings=settings)
    picked = np.arange(0, len(small_campaign), 7)
    tr = simulate_trajectories(small_campaign.take(picked), settings=settings)
    assert tr.mean_turning_deg is not None and tr.mean_speed_m_s is not None
    assert np.array_equal(tr.mean_turning_deg, fast.mean_turning_deg[picked])
    assert np.array_equal(tr.mean_speed_m_s, fast.mean_speed_m_s[picked])
    # the comparison has teeth: the campaign holds rollers of all three labels
    assert len(np.unique(fast.label[picked])) == 3
    kept = simulate(small_campaign, settings=settings, keep=small_campaign.roller_id[picked])
    assert kept.trajectories is not None
    assert np.array_equal(kept.trajectories.mean_turning_deg, fast.mean_turning_deg[picked])
    # the recorded velocity is the one the labels are computed from: its mean norm over the
    # label samples (every row here) is the kernel's mean speed
    speed = np.linalg.norm(tr.velocity_m_s, axis=-1).mean(axis=1)
    np.testing.assert_allclose(speed, fast.mean_speed_m_s[picked], rtol=1e-12)


def test_same_seed_same_initial_conditions_and_different_seed_differs():
    design = CampaignDesign(frequencies_hz=(1.0, 2.0), n_per_frequency=50)
    a, b, c = design.sample(5), design.sample(5), design.sample(6)
    assert np.array_equal(a.m0_Am2, b.m0_Am2) and np.array_equal(a.v0_um_s, b.v0_um_s)
    assert not np.array_equal(a.m0_Am2, c.m0_Am2)
    # a block's first rollers stay when the block grows or frequencies are appended
    bigger = CampaignDesign(frequencies_hz=(1.0, 2.0, 3.0), n_per_frequency=80).sample(5)
    assert np.array_equal(a.m0_Am2[:50], bigger.m0_Am2[:50])
    assert np.array_equal(a.psi_deg[50:], bigger.psi_deg[80:130])


def test_campaign_distributions_follow_the_paper():
    """Sample means against the paper's distributions, each within four standard errors of the
    mean (so a wrong distribution, not the luck of the draw, fails)."""
    n = 20000
    ic = CampaignDesign(frequencies_hz=(1.0,), n_per_frequency=n).sample(1)
    norm = np.linalg.norm(ic.m0_Am2, axis=1)
    assert norm.min() >= 3e-13 and norm.max() <= 3e-11
    assert ic.v0_um_s.min() >= 20 and ic.v0_um_s.max() <= 200

    def close(sample: np.ndarray, mean: float, variance: float) -> bool:
        return bool(abs(sample.mean() - mean) < 4 * np.sqrt(variance / n))

    lo, hi = 3e-13, 3e-11  # |m0| and v0 uniform: mean (lo + hi) / 2, variance (hi - lo)² / 12
    assert close(norm, (lo + hi) / 2, (hi - lo) ** 2 / 12)
    assert close(ic.v0_um_s, 110.0, 180.0**2 / 12)
    unit_z = ic.m0_Am2[:, 2] / norm  # uniform on the sphere: m_z/|m| uniform in [-1, 1]
    assert close(unit_z, 0.0, 1 / 3) and close(unit_z**2, 1 / 3, 1 / 5 - 1 / 9)
    azimuth = np.arctan2(ic.m0_Am2[:, 1], ic.m0_Am2[:, 0])  # uniform: cos and sin average 0
    psi = np.radians(ic.psi_deg)
    for angle in (azimuth, psi):
        assert close(np.cos(angle), 0.0, 0.5) and close(np.sin(angle), 0.0, 0.5)
        assert close(np.cos(2 * angle), 0.0, 0.5)
    assert ic.psi_deg.min() >= 0.0 and ic.psi_deg.max() < 360.0


def test_label_flip_rate_is_zero_without_perturbation_and_bounded_with_one(small_campaign):
    settings = SimulationSettings(duration_s=2.0)
    labels, flips = label_flip_rate(small_campaign, settings=settings, relative=0.0, repeats=2)
    assert np.array_equal(labels, simulate(small_campaign, settings=settings).label)
    assert np.all(flips == 0.0)
    _, flips = label_flip_rate(small_campaign, settings=settings, relative=1e-9, repeats=2)
    assert flips.mean() < 0.05 and set(np.unique(flips)) <= {0.0, 0.5, 1.0}


def test_keep_returns_the_named_rollers_in_order_and_rejects_unknown_ids(small_campaign):
    settings = SimulationSettings(duration_s=1.0)
    ids = small_campaign.roller_id[[9, 2]]
    result = simulate(small_campaign, settings=settings, keep=ids)
    assert result.trajectories is not None
    assert result.trajectories.roller_id.tolist() == ids.tolist()
    with pytest.raises(ValueError, match="unknown roller ids"):
        simulate(small_campaign, settings=settings, keep=[10**9])


def test_write_dataset_round_trips_through_the_file_contract(small_campaign, tmp_path):
    from mqr_discover import load_dataset
    from reference_model import RollerParameters

    settings = SimulationSettings(duration_s=1.0)
    result = simulate(small_campaign, settings=settings, keep=small_campaign.roller_id[:3])
    out = write_dataset(tmp_path / "d", result, RollerParameters(), settings, seed=7)
    ds = load_dataset(out, need_trajectories=True)
    assert ds.manifest.seed == 7 and ds.manifest.n_trajectories == 3
    assert ds.rollers.equals(rollers_frame(result).astype({"label": str}))
    again = read_initial_conditions(out / "rollers.parquet")
    assert np.array_equal(again.m0_Am2, small_campaign.m0_Am2)
    assert np.array_equal(again.psi_deg, small_campaign.psi_deg)
