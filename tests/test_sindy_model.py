"""The pieces of the SINDy estimator against independent answers: pysindy's STLSQ, the truth
in the symmetric candidates, the initial state of a rollout, the command line's defaults."""

from __future__ import annotations

import inspect
import re
import warnings

import numpy as np
import pytest

from mqr_discover.sindy import FitOptions, MQRSindy, SindySettings, fit_sindy, initial_state
from mqr_discover.sindy._library import STATE, monomial_name, tensor_exponents
from mqr_discover.sindy._regression import stlsq
from mqr_discover.sindy._symmetry import symmetric_groups
from mqr_discover.sindy._truth import scaled_constants, true_equations
from reference_model import (
    CampaignDesign,
    RollerParameters,
    SimulationSettings,
    simulate_trajectories,
)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stlsq_on_the_gram_form_equals_pysindys_stlsq(seed):
    import pysindy as ps
    from sklearn.exceptions import ConvergenceWarning

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(400, 30))
    xi = np.where(rng.random(30) < 0.3, rng.normal(size=30), 0.0)
    y = a @ xi + 0.05 * rng.normal(size=400)
    opt = ps.STLSQ(threshold=0.2, alpha=0.0, max_iter=20)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=ConvergenceWarning)
        opt.fit(a, y)
    mine = stlsq(a.T @ a, a.T @ y, 0.2, 20)
    np.testing.assert_array_equal(mine != 0, opt.coef_[0] != 0)
    np.testing.assert_allclose(mine, opt.coef_[0], rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize(
    "params",
    [RollerParameters(), RollerParameters(mu_r=1e13, mu_perp=1e14, mu_t=5e13)],
)
def test_the_truth_is_a_combination_of_the_symmetric_candidates(params):
    full = tensor_exponents(2, 2)
    names = [monomial_name(e) for e in full]
    truth = true_equations(params)
    for g in symmetric_groups(full):
        m = np.concatenate(list(g.maps))
        y = np.concatenate([[truth[STATE[e]].get(n, 0.0) for n in names] for e in g.equations])
        p = np.linalg.lstsq(m, y, rcond=None)[0]
        np.testing.assert_allclose(m @ p, y, atol=1e-14)
    # ... and a term that breaks the symmetry is not: mz Bx By in dvy/dt.
    g = symmetric_groups(full)[0]
    y = np.zeros(2 * len(names))
    y[len(names) + names.index("mz Bx By")] = 1.0
    m = np.concatenate(list(g.maps))
    assert np.linalg.norm(m @ np.linalg.lstsq(m, y, rcond=None)[0] - y) > 0.5


def test_the_initial_state_holds_the_total_velocity_and_a_rollout_from_it_is_exact():
    """From v0, psi, m0 and the field the state is v = v_e + g mz B(t0); the simulator's first
    sample is that state, and a model with the true coefficients integrates like it."""
    params = RollerParameters(mu_r=3e13, mu_perp=8e13, mu_t=4e13)
    ic = CampaignDesign(frequencies_hz=(1.5,), fields_mT=(11.2,), n_per_frequency=4).sample(2)
    traj = simulate_trajectories(
        ic, params, SimulationSettings(duration_s=1.0), trajectory_interval_s=0.005
    )
    scaled = np.array([1e6, 1e6, 1e12, 1e12, 1e12])
    g = scaled_constants(params)["g"]
    x0 = initial_state(
        ic.v0_um_s, ic.psi_deg, ic.m0_Am2, frequency_hz=ic.frequency_hz, field_mT=ic.field_mT, g=g
    )
    np.testing.assert_allclose(x0, traj.data[:, 0, 2:7] * scaled, rtol=1e-9, atol=1e-9)
    full = tensor_exponents(2, 2)
    names = [monomial_name(e) for e in full]
    truth = true_equations(params)
    coef = np.array([[truth[eq].get(n, 0.0) for n in names] for eq in STATE])
    ref = traj.data[:, :, 2:7] * scaled
    model = MQRSindy.from_coefficients(names, full, coef, ref.reshape(-1, 5).std(axis=0))
    assert model.drift() == pytest.approx(g)
    naive = np.column_stack(
        [
            ic.v0_um_s * np.cos(np.radians(ic.psi_deg)),
            ic.v0_um_s * np.sin(np.radians(ic.psi_deg)),
            ic.m0_Am2 * 1e12,
        ]
    )
    for k in range(len(ic)):
        start = model.initial_state(
            ic.v0_um_s[k], ic.psi_deg[k], ic.m0_Am2[k], frequency_hz=1.5, field_mT=11.2
        )
        good = model.simulate(start, traj.t_s, frequency_hz=1.5, field_mT=11.2)
        bad = model.simulate(naive[k], traj.t_s, frequency_hz=1.5, field_mT=11.2)
        err = np.linalg.norm(good - ref[k]) / np.linalg.norm(ref[k])
        err_naive = np.linalg.norm(bad - ref[k]) / np.linalg.norm(ref[k])
        assert err < 1e-5 and err_naive > 100 * err


def test_the_command_lines_defaults_are_the_librarys():
    from mqr_discover.cli._sindy import fit_sindy as command

    defaults = {p.name: p.default for p in command.params}
    run, est = FitOptions(), SindySettings()
    assert defaults["truth"] == run.truth
    assert defaults["noise"] == run.noise
    assert defaults["seed"] == run.seed
    assert defaults["formulation"] == est.formulation
    assert defaults["library"] == est.library
    sig = inspect.signature(fit_sindy)
    for name in ("truth", "noise", "seed"):
        assert sig.parameters[name].default == getattr(run, name)


def test_the_truth_module_says_20_terms_with_unequal_mobilities():
    doc = inspect.getdoc(true_equations) or ""
    assert re.search(r"18 terms with μ_⊥ = μ_r, 20 otherwise", doc)
    assert sum(len(v) for v in true_equations(RollerParameters(mu_perp=3e13)).values()) == 20
