"""The pre-alignment (``SimulationSettings.prealign_s``, ``generate --prealign-s``): the field
turns alone before the electric field comes on, and the moment relaxes under the magnetic torque.

Checked against an analytic solution (a static field, equal mobilities), an independent
integration (SciPy's ``solve_ivp`` of the same equations with a rotating field) and the time scale
1 / (μ ‖m‖ B0); ``prealign_s = 0`` is the campaign without it, bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from helpers import run_cli
from scipy.integrate import solve_ivp

from mqr_discover.campaign import PRESETS, simulate_campaign
from mqr_discover.cli import cli
from reference_model import (
    ROLLER_COLUMNS,
    CampaignDesign,
    InitialConditions,
    InputError,
    RollerParameters,
    SimulationSettings,
    prealign,
    simulate,
    simulate_trajectories,
)

B0 = 11.2e-3
MU = 5e13


def _rollers(m: list[list[float]], f: float = 0.0) -> InitialConditions:
    return InitialConditions.from_arrays(
        frequency_hz=f, m0_Am2=m, v0_um_s=100.0, psi_deg=30.0, field_mT=B0 * 1e3
    )


def _elevation(m: np.ndarray) -> np.ndarray:
    return np.arcsin(m[:, 2] / np.linalg.norm(m, axis=1))


def test_zero_prealignment_is_the_campaign_without_it() -> None:
    quick = PRESETS["quick"].with_overrides(n_per_frequency=60, keep_per_frequency=2)
    plain = simulate_campaign(quick, seed=3, n_threads=1)
    zero = simulate_campaign(quick.with_overrides(prealign_s=0.0), seed=3, n_threads=1)
    columns = list(ROLLER_COLUMNS)
    pd.testing.assert_frame_equal(plain.rollers[columns], zero.rollers[columns], check_exact=True)
    assert plain.trajectories is not None and zero.trajectories is not None
    pd.testing.assert_frame_equal(plain.trajectories, zero.trajectories, check_exact=True)
    for axis in "xyz":
        np.testing.assert_array_equal(
            zero.rollers[f"m_on_{axis}_Am2"], zero.rollers[f"m0_{axis}_Am2"]
        )


def test_static_field_follows_the_analytic_relaxation() -> None:
    """f = 0, μ_r = μ_⊥ = μ: dθ/dt = -μ ‖m‖ B0 sin θ, so tan(θ/2) = tan(θ0/2) e^(-μ‖m‖B0 t)."""
    norm = 1e-11
    theta0 = np.radians([10.0, 45.0, 80.0, 120.0, 170.0])
    m = norm * np.column_stack([np.cos(theta0), np.zeros(5), np.sin(theta0)])
    for t in (0.05, 0.2, 1.0):
        m_on = prealign(_rollers(m.tolist()), settings=SimulationSettings(prealign_s=t))
        theta = np.arctan2(m_on[:, 2], m_on[:, 0])
        expected = 2 * np.arctan(np.tan(theta0 / 2) * np.exp(-MU * norm * B0 * t))
        # RK4 at 5 ms with a rate μ‖m‖B0 = 5.6 /s: a local error of (0.028)^5 per step
        np.testing.assert_allclose(theta, expected, rtol=0, atol=1e-7)
        np.testing.assert_allclose(np.linalg.norm(m_on, axis=1), norm, rtol=1e-12)


def _independent(m0: np.ndarray, f: float, t: float, params: RollerParameters) -> np.ndarray:
    """The field-only equations written from the torques, integrated by SciPy from t = -T."""
    omega = 2 * np.pi * f

    def rhs(time: float, m: np.ndarray) -> np.ndarray:
        b = B0 * np.array([np.cos(omega * time), -np.sin(omega * time), 0.0])
        torque = np.cross(m, b)
        w = np.array([params.mu_r * torque[0], params.mu_r * torque[1], params.mu_perp * torque[2]])
        return np.cross(w, m)  # type: ignore[no-any-return]

    sol = solve_ivp(rhs, (-t, 0.0), m0, method="DOP853", rtol=1e-12, atol=1e-24)
    return sol.y[:, -1]  # type: ignore[no-any-return]


@pytest.mark.parametrize("scheme", ["rk4", "paper"])
def test_rotating_field_matches_an_independent_integration(scheme: str) -> None:
    rng = np.random.default_rng(7)
    direction = rng.normal(size=(6, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    m = direction * np.array([3e-13, 1e-12, 3e-12, 1e-11, 2e-11, 3e-11])[:, None]
    params = RollerParameters(mu_perp=2e13)  # unequal mobilities: both rates are used
    dt = 1e-3 if scheme == "rk4" else 1e-5
    for f in (0.46, 2.0):
        settings = SimulationSettings(scheme=scheme, dt_s=dt, prealign_s=0.7)  # type: ignore[arg-type]
        m_on = prealign(_rollers(m.tolist(), f), params, settings)
        expected = np.array([_independent(mi, f, 0.7, params) for mi in m])
        # RK4 at 1 ms is exact to ~1e-9 relative; rotate–project is first order: |Ω| dt ≈ 2e-5
        tol = 1e-7 if scheme == "rk4" else 2e-3
        np.testing.assert_allclose(
            m_on / np.linalg.norm(m, axis=1)[:, None],
            expected / np.linalg.norm(m, axis=1)[:, None],
            rtol=0,
            atol=tol,
        )


def test_elevation_decays_on_the_magnetic_time_scale() -> None:
    """A slow field (ω ≪ μ‖m‖B0): once the moment lags the field by its steady angle,
    sin(lag) = ω / (μ‖m‖B0), m_z decays at the rate μ‖m‖B0 cos(lag).

    Each run starts with the moment's in-plane part along the field at t = -T (the same start
    up to a rotation), so the runs differ by their duration alone."""
    norm, f, el = 3e-11, 0.2, 0.3
    rate = MU * norm * B0
    omega = 2 * np.pi * f
    times = np.array([0.4, 0.6, 0.8])
    logs = []
    for t in times:
        # B(-T) points along (cos ωT, sin ωT)
        m = norm * np.array(
            [[np.cos(el) * np.cos(omega * t), np.cos(el) * np.sin(omega * t), np.sin(el)]]
        )
        m_on = prealign(_rollers(m.tolist(), f), settings=SimulationSettings(prealign_s=t))
        logs.append(np.log(np.tan(abs(_elevation(m_on)[0]) / 2)))
    slope = np.polyfit(times, logs, 1)[0]
    lag = np.arcsin(omega / rate)
    assert slope == pytest.approx(-rate * np.cos(lag), rel=2e-3)


def test_prealignment_is_the_same_whatever_threads_and_chunks() -> None:
    initial = CampaignDesign(frequencies_hz=(1.5, 2.0), n_per_frequency=150).sample(seed=1)
    settings = SimulationSettings(prealign_s=0.37)
    one = simulate(initial, settings=settings, n_threads=1)
    two = simulate(initial, settings=settings, n_threads=2, chunk_size=37)
    assert one.m_on_Am2 is not None and two.m_on_Am2 is not None
    np.testing.assert_array_equal(one.m_on_Am2, two.m_on_Am2)
    np.testing.assert_array_equal(one.mean_turning_deg, two.mean_turning_deg)
    np.testing.assert_array_equal(one.m_on_Am2, prealign(initial, settings=settings))
    kept = simulate_trajectories(initial.take(slice(0, 5)), settings=settings)
    np.testing.assert_array_equal(kept.mean_turning_deg, one.mean_turning_deg[:5])
    np.testing.assert_array_equal(kept.moment_Am2[:, 0], one.m_on_Am2[:5])


@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf"), True])
def test_bad_prealignment_is_refused(value: float) -> None:
    with pytest.raises(InputError, match="prealign_s"):
        SimulationSettings(prealign_s=value)


def test_cli_refuses_a_negative_prealignment(tmp_path: object) -> None:
    out = f"{tmp_path}/run"
    result = CliRunner().invoke(
        cli, ["generate", "--preset", "quick", "--prealign-s", "-1", "--out", out]
    )
    assert result.exit_code == 2
    assert "--prealign-s" in result.output


def _curve(k0: int, k1: int, n: int = 10_000) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "prealign_s": [0.0, 2.0],
            "n": [n, n],
            "anomalous": [k0, k1],
            "anomalous_pct": [100 * k0 / n, 100 * k1 / n],
            "anomalous_low_pct": [0.0, 0.0],
            "anomalous_high_pct": [1.0, 1.0],
            "mean_abs_elevation_on_deg": [33.0, 10.0],
        }
    )


def test_the_discussions_verdict_comes_out_either_way() -> None:
    from mqr_discover.modes import prealign_verdict

    assert prealign_verdict(_curve(300, 100))["status"] == "agrees"
    assert prealign_verdict(_curve(300, 200))["status"] == "partly"
    assert prealign_verdict(_curve(300, 290))["status"] == "differs"
    assert prealign_verdict(_curve(300, 400))["status"] == "differs"


def test_the_curve_draws_the_same_rollers_for_every_time() -> None:
    from mqr_discover.modes import prealign_curve

    design = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=200)
    curve = prealign_curve([0.0, 0.5], design, seed=4, n_threads=1)
    plain = simulate(design.sample(seed=4), n_threads=1)
    assert curve["anomalous"].iloc[0] == int(np.sum(plain.label == 1))
    assert curve["mean_abs_elevation_on_deg"].iloc[1] < curve["mean_abs_elevation_on_deg"].iloc[0]


def test_sweep_axis_prealign_s() -> None:
    from mqr_discover.sweep._grid import grid_from_mapping

    grid = grid_from_mapping(
        {
            "rollers_per_point": 10,
            "axes": {"prealign_s": [0.0, 0.5]},
            "fixed": {"frequency_hz": 1.5},
        }
    )
    points = list(grid.points())
    assert [grid.settings(p).prealign_s for p in points] == [0.0, 0.5]
    with pytest.raises(InputError, match="prealign_s"):
        grid_from_mapping(
            {
                "rollers_per_point": 10,
                "axes": {"prealign_s": [-1.0]},
                "fixed": {"frequency_hz": 1.5},
            }
        )


def test_cli_refuses_a_nan_prealignment(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert run_cli("generate", "--preset", "quick", "--prealign-s", "nan", "--out", str(out)) == 2
    assert "prealign_s" in capsys.readouterr().err
    assert not out.exists()
