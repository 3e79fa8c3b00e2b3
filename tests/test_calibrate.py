"""Calibration: target table, likelihood, identifiability, recovery of known mobilities, CLI."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli
from scipy.stats import binom

from mqr_discover import read_parameters
from mqr_discover.calibration import (
    PAPER_TARGET,
    CalibrationSettings,
    ParameterSpace,
    Target,
    TargetRow,
    load_calibration,
    read_target,
    run_calibration,
)
from mqr_discover.calibration._objective import deviance, label_fractions, peak_penalty
from mqr_discover.calibration._profile import (
    combination_name,
    directions,
    fisher_information,
    nearest_simple,
)
from reference_model import CampaignDesign, RollerParameters, SimulationSettings, simulate

PAPER_FREQUENCIES = (0.2, 0.26, 0.46, 0.6, 0.86, 1.0, 1.5, 2.0, 2.5, 2.75)


def test_paper_target_is_the_papers_numbers_as_disjoint_groups() -> None:
    target = read_target("paper")
    assert target.source == str(PAPER_TARGET)
    assert target.frequencies_hz == PAPER_FREQUENCIES
    overall = next(r for r in target.rows if len(r.frequencies_hz) == 10)
    assert (overall.count, overall.n_rollers) == (3220, 100_000)
    assert target.peak is not None and target.peak.frequencies_hz == (1.5,)
    # No roller counted twice: the 1.5 Hz rollers leave the overall group.
    groups = {g.frequencies_hz: (g.count, g.n_rollers) for g in target.groups}
    assert groups[(1.5,)] == (1000, 10_000)
    assert groups[tuple(f for f in PAPER_FREQUENCIES if f != 1.5)] == (2220, 90_000)
    assert sum(n for _, n in groups.values()) == 100_000


def test_target_rejects_partial_overlap_and_impossible_nesting(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="overlap partly"):
        Target(
            (
                TargetRow("anomalous", (1.0, 1.5), 10, 200),
                TargetRow("anomalous", (1.5, 2.0), 10, 200),
            )
        )
    with pytest.raises(ValueError, match="count more rollers"):
        Target(
            (TargetRow("anomalous", (1.0, 1.5), 10, 200), TargetRow("anomalous", (1.5,), 20, 100))
        )
    with pytest.raises(ValueError, match="count <= n_rollers"):
        TargetRow("anomalous", (1.5,), 20, 10)
    bad = tmp_path / "t.csv"
    bad.write_text("statistic,frequencies_hz,count,n_rollers\nanomalous,1.5,x,100\n")
    with pytest.raises(ValueError, match="line 2"):
        read_target(bad)


def test_deviance_is_twice_the_binomial_log_likelihood_ratio() -> None:
    """With an (almost) infinite simulation the deviance is the textbook binomial one."""
    target = Target(
        (TargetRow("anomalous", (1.0,), 37, 500), TargetRow("anomalous", (2.0,), 80, 400))
    )
    p = np.array([0.06, 0.22])
    got = deviance(target, np.array([1.0, 2.0]), {"anomalous": p, "straight": 0 * p}, 10**12)
    counts, ns = np.array([37, 80]), np.array([500, 400])
    expected = 2 * np.sum(binom.logpmf(counts, ns, counts / ns) - binom.logpmf(counts, ns, p))
    assert got == pytest.approx(expected, rel=1e-6)
    exact = deviance(
        target, np.array([1.0, 2.0]), {"anomalous": counts / ns, "straight": 0 * p}, 10**12
    )
    assert exact == pytest.approx(0.0, abs=1e-9)


def test_peak_penalty_only_when_another_frequency_is_not_significantly_lower() -> None:
    target = Target(
        (
            TargetRow("anomalous", (1.5,), 1000, 10_000, peak=True),
            TargetRow("anomalous", (1.0,), 500, 10_000),
        )
    )
    freqs = np.array([1.0, 1.5])
    clear = {"anomalous": np.array([0.05, 0.10]), "straight": np.zeros(2)}
    above = {"anomalous": np.array([0.11, 0.10]), "straight": np.zeros(2)}
    assert peak_penalty(target, freqs, clear, 10_000) == 0.0
    assert peak_penalty(target, freqs, above, 10_000) > 4.0  # z > 0 plus the 1.96 margin


@dataclass
class _Eval:
    fractions: dict[str, np.ndarray]


@dataclass
class _Design:
    n_per_frequency: int


class _LogisticObjective:
    """Stub with analytic fractions p_f = logistic(a_f . x + b_f) for the Fisher information."""

    def __init__(self, a: np.ndarray, b: np.ndarray, n: int) -> None:
        self.a, self.b = a, b
        self.frequencies_hz = np.arange(len(b), dtype=float)
        self.target = Target(
            tuple(TargetRow("anomalous", (f,), 10, n) for f in self.frequencies_hz)
        )
        self.space = ParameterSpace(("mu_r", "mu_perp", "mu_t"), (1e12,) * 3, (1e16,) * 3)
        self.design = _Design(10**12)

    def p(self, x: np.ndarray) -> np.ndarray:
        return 1 / (1 + np.exp(-(self.a @ (x - 30.0) + self.b)))

    def evaluate(self, x: np.ndarray) -> _Eval:
        return _Eval({"anomalous": self.p(x), "straight": 0 * self.b})


def test_fisher_information_and_its_null_direction_name_the_ridge() -> None:
    # Two statistics depend on ln(mu_r) - ln(mu_t) and on ln(mu_perp): mu_r * mu_t is free.
    a = np.array([[1.0, 0.0, -1.0], [0.3, 2.0, -0.3]])
    obj = _LogisticObjective(a, np.array([-2.0, -3.0]), n=5000)
    x = np.full(3, 30.0)
    info = fisher_information(obj, x, 1e-4)  # type: ignore[arg-type]
    p = obj.p(x)
    expected = (a.T * (5000 * p * (1 - p))) @ a
    np.testing.assert_allclose(info, expected, rtol=1e-5, atol=1e-6 * np.abs(expected).max())
    dirs = directions(obj, x, info)  # type: ignore[arg-type]
    assert [d.determined for d in dirs] == [True, True, False]
    assert dirs[-1].name == "μ_r·μ_t"
    np.testing.assert_allclose(np.abs(dirs[-1].exponents), [2**-0.5, 0, 2**-0.5], atol=1e-6)
    assert combination_name(("mu_r", "mu_t"), np.array([-0.5, 1.0])) == "μ_r^-0.5·μ_t"
    name, cos = nearest_simple(("mu_r", "mu_perp", "mu_t"), np.array([-0.6, 0.1, 0.7]))
    assert name == "μ_t/μ_r" and cos == pytest.approx(1.3 / (2**0.5 * 0.86**0.5))


def _synthetic_target(
    params: RollerParameters,
    freqs: tuple[float, ...],
    n: int,
    settings: SimulationSettings,
    seed: int,
) -> Target:
    initial = CampaignDesign(frequencies_hz=freqs, n_per_frequency=n).sample(seed)
    labels = simulate(initial, params, settings).label
    fractions = label_fractions(labels, initial.frequency_hz, np.array(freqs))["anomalous"]
    return Target(
        tuple(
            TargetRow("anomalous", (f,), round(p * n), n)
            for f, p in zip(freqs, fractions, strict=True)
        )
    )


def _assert_recovered(result, truth: RollerParameters, *, determined: bool) -> None:  # type: ignore[no-untyped-def]
    """Each true value lies in the reported 95 % range (profile joined with the confidence set);
    with ``determined``, that range must also be a real constraint (inside the bounds)."""
    for j, name in enumerate(result.space.names):
        lo, hi = result.parameter_range(j)
        assert lo <= getattr(truth, name) <= hi, (name, lo, hi, getattr(truth, name))
        assert result.determined(j) or not determined, name


def test_recovers_known_mobilities_within_the_profile_region(tmp_path: Path) -> None:
    """Target simulated from known mobilities on other rollers; the fit must contain them."""
    truth = RollerParameters(mu_r=3e13, mu_perp=8e13, mu_t=4e13)
    sim = SimulationSettings(duration_s=2.0)
    target = _synthetic_target(truth, (0.86, 1.5, 2.0, 2.5), 3000, sim, seed=100)
    settings = CalibrationSettings(
        mu_r_bounds=(1.5e13, 6e13),
        mu_perp_bounds=(4e13, 1.6e14),
        mu_t_bounds=(2e13, 8e13),
        n_per_frequency=1500,
        n_sobol=16,
        n_starts=1,
        local_evaluations=30,
        profile_points=3,
        profile_evaluations=6,
        slice_points=3,
        check_n_per_frequency=300,
        simulation=sim,
        seed=3,
    )
    result = run_calibration(target, settings)
    _assert_recovered(result, truth, determined=False)
    # The determined combinations are pinned well inside the box, not just "somewhere".
    assert result.directions[0].determined
    assert result.directions[0].half_width < 0.25 * result.directions[0].box_half_width
    for p in (*result.profiles, *result.slices):
        assert len(p.t) == len(p.objective) == len(p.deviance) == len(p.x)
        assert min(p.objective) >= result.best.objective
    assert all(
        any(abs(t - result.best.x[j]) < 1e-9 for t in p.t) for j, p in enumerate(result.profiles)
    )
    out = result.save(tmp_path / "cal")
    assert (out / "calibration.png").stat().st_size > 0
    assert read_parameters(out / "calibration.json") == result.parameters


@pytest.mark.slow
def test_recovers_known_mobilities_full_duration() -> None:
    truth = RollerParameters(mu_r=2.5e13, mu_perp=9e13, mu_t=3e13)
    target = _synthetic_target(
        truth, (0.46, 0.86, 1.0, 1.5, 2.0, 2.5), 10_000, SimulationSettings(), seed=200
    )
    settings = CalibrationSettings(
        n_per_frequency=3000, n_sobol=32, check_n_per_frequency=2000, seed=5
    )
    result = run_calibration(target, settings)
    _assert_recovered(result, truth, determined=True)
    assert all(d.determined for d in result.directions)


def test_cli_calibrates_and_the_result_feeds_generate(tmp_path: Path) -> None:
    truth = RollerParameters(mu_r=3e13, mu_perp=5e13, mu_t=5e13)
    target = _synthetic_target(truth, (1.5, 2.0), 400, SimulationSettings(), seed=9)
    csv = tmp_path / "target.csv"
    csv.write_text(
        "statistic,frequencies_hz,count,n_rollers\n"
        + "".join(f"anomalous,{r.frequencies_hz[0]},{r.count},{r.n_rollers}\n" for r in target.rows)
    )
    out = tmp_path / "cal"
    code = run_cli(
        "calibrate",
        "--target",
        str(csv),
        "--out",
        str(out),
        "--bounds-slide",
        "5e13,5e13",
        "--bounds-translate",
        "5e13,5e13",
        "--bounds-roll",
        "1.5e13,6e13",
        "--n-per-frequency",
        "200",
        "--sobol-points",
        "4",
        "--starts",
        "1",
        "--local-evaluations",
        "6",
        "--profile-points",
        "3",
        "--profile-evaluations",
        "2",
        "--check-n-per-frequency",
        "100",
        "--quiet",
    )
    assert code == 0
    payload = json.loads((out / "calibration.json").read_text())
    assert payload["free"] == ["mu_r"]
    params = read_parameters(out / "calibration.json")
    assert params.mu_perp == params.mu_t == 5e13
    assert 1.5e13 <= params.mu_r <= 6e13
    record = load_calibration(out)
    assert record.parameters == params and len(record.anomalous) == 2
    assert (out / "calibration.png").stat().st_size > 0
    data = tmp_path / "data"
    assert (
        run_cli(
            "generate",
            "--parameters",
            str(out / "calibration.json"),
            "--frequencies",
            "1.5",
            "--n-per-frequency",
            "5",
            "--keep-trajectories",
            "0",
            "--quiet",
            "--out",
            str(data),
        )
        == 0
    )
    manifest = json.loads((data / "manifest.json").read_text())
    assert manifest["parameters"]["mu_r"] == pytest.approx(params.mu_r)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--target", "missing.csv"], "does not exist"),
        (["--target", "paper", "--bounds-roll", "1,2,3"], "two numbers"),
        (["--target", "paper", "--bounds-roll", "2e14,1e13"], "0 < low <= high"),
        (["--target", "paper", "--seed", "3", "--check-seed", "3"], "must differ"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], message: str
) -> None:
    assert run_cli("calibrate", *args, "--out", str(tmp_path / "o")) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_shipped_calibrated_parameters_feed_read_parameters() -> None:
    """``data/calibrated_parameters.json`` is a parameter file: unequal mobilities in the bounds."""
    params = read_parameters(
        Path(__file__).resolve().parents[1] / "data" / "calibrated_parameters.json"
    )
    assert params.radius_m == RollerParameters().radius_m
    for mu in (params.mu_r, params.mu_perp, params.mu_t):
        assert 1.25e13 <= mu <= 2e14
    assert len({params.mu_r, params.mu_perp, params.mu_t}) == 3
