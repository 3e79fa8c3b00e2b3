"""SINDy scores, truth and library on hand-made inputs (no fitting)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mqr_discover.sindy._diagnostics import dependent_input_monomials, gram_diagnostics
from mqr_discover.sindy._library import (
    STATE,
    evaluate_monomials,
    monomial_name,
    parse_monomial,
    tensor_exponents,
)
from mqr_discover.sindy._metrics import (
    coef_rel_error,
    per_equation_errors,
    support_scores,
    trajectory_rel_error,
)
from mqr_discover.sindy._truth import true_equations
from reference_model import RollerParameters, rotating_field

TRUTH = np.array([[0.0, 2.0, -1.0, 0.0], [0.5, 0.0, 0.0, 0.0]])  # 3 true terms


def test_exact_match_scores_perfectly():
    s = support_scores(TRUTH, TRUTH)
    assert (s["support_precision"], s["support_recall"], s["support_f1"]) == (1.0, 1.0, 1.0)
    assert coef_rel_error(TRUTH, TRUTH) == 0.0


def test_a_missing_term_costs_recall_and_its_coefficient():
    rec = TRUTH.copy()
    rec[0, 2] = 0.0  # the -1.0 term is missed
    s = support_scores(rec, TRUTH)
    assert s["support_precision"] == 1.0
    assert s["support_recall"] == pytest.approx(2 / 3)
    assert s["support_f1"] == pytest.approx(2 * (2 / 3) / (1 + 2 / 3))
    assert coef_rel_error(rec, TRUTH) == pytest.approx(1.0 / math.sqrt(4 + 1 + 0.25))


def test_an_extra_term_costs_precision_and_its_size():
    rec = TRUTH.copy()
    rec[1, 3] = 0.1  # spurious
    s = support_scores(rec, TRUTH)
    assert s["support_recall"] == 1.0
    assert s["support_precision"] == pytest.approx(3 / 4)
    assert s["support_f1"] == pytest.approx(2 * 0.75 / 1.75)
    assert coef_rel_error(rec, TRUTH) == pytest.approx(0.1 / math.sqrt(5.25))
    per = per_equation_errors(rec, TRUTH, ["a", "b"])
    assert per["a"]["coef_rel_error"] == 0.0
    assert per["b"]["coef_rel_error"] == pytest.approx(0.1 / 0.5)
    assert per["b"]["support_f1"] == pytest.approx(2 / 3)


def test_an_empty_model_has_zero_f1():
    s = support_scores(np.zeros_like(TRUTH), TRUTH)
    assert s["support_f1"] == 0.0 and s["support_recall"] == 0.0


def test_trajectory_error_is_relative_and_flags_blow_ups():
    ref = np.ones((10, 2)) * [1.0, 100.0]
    assert trajectory_rel_error(ref * 1.01, ref, [1.0, 100.0]) == pytest.approx(0.01)
    bad = ref.copy()
    bad[5:] = np.nan
    assert trajectory_rel_error(bad, ref, [1.0, 100.0]) == math.inf


def test_truth_has_the_18_terms_of_design_section_5_with_the_default_parameters():
    truth = true_equations(RollerParameters())
    assert sum(len(v) for v in truth.values()) == 18
    c, mu, g = 1 / 10.8, 0.05, 0.54
    assert truth["mx"] == pytest.approx({"vx mz": c, "mx my By": -mu, "my^2 Bx": mu})
    assert truth["my"] == pytest.approx({"vy mz": c, "mx^2 By": mu, "mx my Bx": -mu})
    assert truth["mz"] == pytest.approx({"vx mx": -c, "vy my": -c})
    assert truth["vx"] == pytest.approx(
        {
            "vx mx Bx": -mu,
            "vy mx By": -mu,
            "mx mz By^2": mu * g,
            "my mz Bx By": -mu * g,
            "mz dBx": g,
        }
    )
    assert truth["vy"] == pytest.approx(
        {
            "vx my Bx": -mu,
            "vy my By": -mu,
            "mx mz Bx By": -mu * g,
            "my mz Bx^2": mu * g,
            "mz dBy": g,
        }
    )


def test_truth_follows_the_parameters_when_mobilities_differ():
    """With μ_⊥ ≠ μ_r the two cancelled terms come back: 18 + 2 = 20 terms (an earlier count
    said 22, but the expansion, and the simulator below, give 20)."""
    params = RollerParameters(mu_r=5e13, mu_perp=3e13, mu_t=4e13)
    truth = true_equations(params)
    assert sum(len(v) for v in truth.values()) == 20
    assert truth["vx"]["vy my Bx"] == pytest.approx(0.03 - 0.05)
    assert truth["vy"]["vx mx By"] == pytest.approx(0.03 - 0.05)
    assert truth["mx"]["vx mz"] == pytest.approx(params.c * 1e-6)
    assert truth["vx"]["mz dBx"] == pytest.approx(params.g * 1e-9)


def test_truth_matches_the_simulator_derivative():
    """The expanded truth, evaluated on a state, equals the structural equations of §2."""
    params = RollerParameters()
    rng = np.random.default_rng(3)
    x = rng.normal(size=(20, 5)) * [100, 100, 10, 10, 10]
    b, db = rotating_field(rng.uniform(0, 1, 20), 1.5, 11.2)
    z = np.hstack([x, b, db])
    exps = tensor_exponents(2, 2)
    names = [monomial_name(e) for e in exps]
    truth = true_equations(params)
    coef = np.zeros((5, len(names)))
    for i, eq in enumerate(STATE):
        for term, value in truth[eq].items():
            coef[i, names.index(term)] = value
    rhs = evaluate_monomials(exps, z) @ coef.T
    vx, vy, mx, my, mz = x.T
    c, mu, g = params.c * 1e-6, 0.05, 0.54
    oz = mu * (mx * b[:, 1] - my * b[:, 0])
    p = vx * mx + vy * my
    expected = np.column_stack(
        [
            -oz * (vy - g * mz * b[:, 1]) - mu * p * b[:, 0] + g * mz * db[:, 0],
            oz * (vx - g * mz * b[:, 0]) - mu * p * b[:, 1] + g * mz * db[:, 1],
            c * vx * mz - oz * my,
            c * vy * mz + oz * mx,
            -c * p,
        ]
    )
    np.testing.assert_allclose(rhs, expected, rtol=1e-12, atol=1e-9)


def test_truth_matches_the_reference_simulator_with_unequal_mobilities():
    """Finite differences of simulated trajectories equal the truth evaluated on them."""
    import pysindy as ps

    from reference_model import CampaignDesign, SimulationSettings, simulate_trajectories

    params = RollerParameters(mu_r=5e13, mu_perp=3e13, mu_t=4e13)
    ic = CampaignDesign(frequencies_hz=(0.86, 2.0), fields_mT=(6.0, 16.0), n_per_frequency=2)
    settings = SimulationSettings(duration_s=0.5, dt_s=1e-3)
    traj = simulate_trajectories(ic.sample(1), params, settings, trajectory_interval_s=0.002)
    exps = tensor_exponents(2, 2)
    names = [monomial_name(e) for e in exps]
    coef = np.zeros((5, len(names)))
    for i, eq in enumerate(STATE):
        for term, value in true_equations(params)[eq].items():
            coef[i, names.index(term)] = value
    to_scaled = np.array([1e6, 1e6, 1e12, 1e12, 1e12, 1e3, 1e3, 1e3, 1e3])
    for k in range(len(traj.roller_id)):
        z = traj.data[k, :, 2:] * to_scaled
        dx = ps.FiniteDifference(order=4)(z[:, :5], t=traj.t_s)
        rhs = evaluate_monomials(exps, z) @ coef.T
        rel = np.abs(dx - rhs)[3:-3].max(axis=0) / np.abs(rhs).max(axis=0)
        assert np.all(rel < 1e-4)


def test_monomial_names_follow_design_section_7():
    assert monomial_name((0, 0, 1, 1, 0, 0, 1, 0, 0)) == "mx my By"
    assert monomial_name((0, 0, 0, 2, 0, 1, 0, 0, 0)) == "my^2 Bx"
    assert monomial_name((0,) * 9) == "1"
    for e in tensor_exponents(2, 2):
        assert parse_monomial(monomial_name(e)) == tuple(e)
    with pytest.raises(ValueError, match="unknown variable"):
        parse_monomial("vz mx")


def test_the_rotating_field_identities_are_found_and_named():
    t = np.linspace(0, 2, 401)
    parts = [np.hstack(rotating_field(t, f, b)) for f in (0.5, 1.5, 2.5) for b in (6.0, 16.0)]
    dep = dependent_input_monomials(tensor_exponents(1, 2), np.concatenate(parts))
    assert [d["term"] for d in dep] == ["By dBy"]
    assert "Bx dBx" in str(dep[0]["relation"])
    # One frequency and one field: dB is collinear with B and |B| is constant.
    single = dependent_input_monomials(tensor_exponents(1, 2), parts[0])
    names = {d["term"] for d in single}
    assert {"dBx", "dBy", "By^2", "By dBy"} <= names


def test_gram_diagnostics_names_a_collinear_group():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(500, 3))
    a = np.column_stack([a, a[:, 0] + a[:, 1] + 1e-4 * rng.normal(size=500)])
    a /= np.sqrt(np.mean(a**2, axis=0))
    d = gram_diagnostics(a.T @ a / len(a), ["p", "q", "r", "s"])
    assert d["condition_number"] > 1e3
    assert set(d["collinear_groups"][0]["terms"]) == {"p", "q", "s"}
