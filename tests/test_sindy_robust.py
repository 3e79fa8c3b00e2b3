"""``fit-sindy`` where it used to fail silently or exit: the noise correction of the weak form,
the unstable-support warning, diverging estimates and rollouts, the claim check against the
estimated intervals, and ``--threads`` on every command."""

from __future__ import annotations

import math
import os
from pathlib import Path
from types import SimpleNamespace

import click
import numpy as np
import pytest
from click.testing import CliRunner
from helpers import FEW_RESAMPLES
from sindy_independent import write_independent_dataset
from threadpoolctl import threadpool_info

from mqr_discover.cli import cli
from mqr_discover.cli._common import THREAD_VARIABLES, threads_option, usable_cores
from mqr_discover.sindy import SindySettings, fit_sindy
from mqr_discover.sindy._estimate import (
    check_claim,
    estimate_mobilities,
    fit_mobilities,
    structure,
)
from mqr_discover.sindy._library import STATE, tensor_exponents
from mqr_discover.sindy._metrics import support_scores
from mqr_discover.sindy._model import MQRSindy
from mqr_discover.sindy._noise import corrected_statistics, hermite_powers
from mqr_discover.sindy._regression import Statistics
from mqr_discover.sindy._rollout import diverged_note, safe_simulate
from mqr_discover.sindy._run import structure_warning, support_warning, truth_matrix
from mqr_discover.sindy._truth import true_equations
from reference_model import RollerParameters

UNEQUAL = {"mu_r": 3e13, "mu_perp": 8e13, "mu_t": 4e13}
FEW = SindySettings(n_bootstrap=FEW_RESAMPLES, n_bootstrap_estimate=FEW_RESAMPLES)


# -- the noise correction ------------------------------------------------------------------


def test_hermite_powers_are_unbiased_for_the_powers_of_the_clean_value():
    rng = np.random.default_rng(0)
    n = 200_000
    x, sigma = 0.7, 0.5
    h = hermite_powers(x + sigma * rng.standard_normal((n, 1)), np.array([sigma]), 4)
    for k in range(5):
        est = h[k, :, 0]
        se = est.std() / math.sqrt(n)
        assert abs(est.mean() - x**k) < 5 * se + 1e-12, k


def _weak_problem(rng: np.random.Generator, n_traj: int = 4, n: int = 60, k: int = 12):
    """Random smooth trajectories and banded weak-form operators (test functions over windows)."""
    t = np.linspace(0, 1, n)
    z, ops = [], []
    for _ in range(n_traj):
        phase = rng.uniform(0, 2 * np.pi, 9)
        zi = np.cos(2 * np.pi * (1 + np.arange(9))[None, :] * t[:, None] / 3 + phase)
        zi[:, :5] *= rng.uniform(0.5, 2.0, 5)
        z.append(zi)
        w = np.zeros((k, n))
        d = np.zeros((k, n))
        for row in range(k):
            lo = rng.integers(0, n - 15)
            s = np.linspace(-1, 1, 15)
            w[row, lo : lo + 15] = (1 - s**2) ** 4 / 15
            d[row, lo : lo + 15] = 8 * s * (1 - s**2) ** 3 / 15
        ops.append((w, d))
    return z, ops


def test_corrected_statistics_are_unbiased_for_the_clean_ones_and_the_raw_ones_are_not():
    rng = np.random.default_rng(1)
    z, ops = _weak_problem(rng)
    exps = tensor_exponents(2, 1)
    keep = np.arange(len(exps))

    def stats_of(zs):
        from mqr_discover.sindy._library import evaluate_monomials

        th = [w @ evaluate_monomials(exps, zi) for zi, (w, _) in zip(zs, ops, strict=True)]
        y = [d @ zi[:, :5] for zi, (_, d) in zip(zs, ops, strict=True)]
        return th, y

    clean = Statistics.of(*stats_of(z), keep)
    sigma = np.full(5, 0.3)
    raws, fixed = [], []
    draws = 400
    for _ in range(draws):
        zn = [zi.copy() for zi in z]
        for zi in zn:
            zi[:, :5] += sigma * rng.standard_normal((len(zi), 5))
        raw = Statistics.of(*stats_of(zn), keep, scale=clean.full_scale)
        raws.append(raw.gram.sum(0))
        fixed.append(corrected_statistics(raw, ops, zn, exps, keep, sigma).gram.sum(0))
    target = clean.gram.sum(0)
    for label, arr, should_match in (("corrected", fixed, True), ("raw", raws, False)):
        a = np.array(arr)
        dev = np.abs(a.mean(0) - target) / (a.std(0, ddof=1) / math.sqrt(draws) + 1e-12)
        # 5.5 standard errors over ~2e3 entries: a false failure once in ~10^4 runs
        assert (dev.max() < 5.5) == should_match, (label, dev.max())


# -- the warning on an unstable support ----------------------------------------------------


def _fake(inclusion: np.ndarray, coef: np.ndarray) -> SimpleNamespace:
    return SimpleNamespace(
        inclusion_probability_=inclusion,
        coef_=coef,
        feature_names_=[f"t{j}" for j in range(coef.shape[1])],
    )


def test_an_unstable_support_is_warned_about_and_a_stable_one_is_not():
    st = SindySettings()
    coef = np.zeros((5, 4))
    coef[:, 0] = 1.0
    stable = np.zeros((5, 4))
    stable[:, 0] = 0.97
    stable[:, 1] = 0.3
    assert support_warning(_fake(stable, coef), st) is None  # type: ignore[arg-type]
    weak = stable.copy()
    weak[2, 0] = 0.2  # kept, but by few resamples
    text = support_warning(_fake(weak, coef), st)  # type: ignore[arg-type]
    assert text is not None and "'t0' in dmx/dt, 0.20" in text and "not stable" in text
    strong = stable.copy()
    strong[4, 3] = 0.8  # left out, kept by most resamples: they refit from every candidate
    assert support_warning(_fake(strong, coef), st) is None  # type: ignore[arg-type]
    strong[4, 3] = 0.95  # left out, kept by nearly all
    text = support_warning(_fake(strong, coef), st)  # type: ignore[arg-type]
    assert text is not None and "'t3' in dmz/dt, 0.95" in text


# -- diverging parts ---------------------------------------------------------------------


@pytest.fixture(scope="module")
def independent(tmp_path_factory) -> Path:
    """Small noise-free independent data (solve_ivp), unequal mobilities, none stated."""
    out = tmp_path_factory.mktemp("robust") / "data"
    return write_independent_dataset(
        out,
        seed=11,
        n_per_block=2,
        duration_s=1.0,
        frequencies_hz=(0.86, 1.5, 2.75),
        fields_mT=(6.0, 11.2, 16.0),
        **UNEQUAL,
    )


@pytest.fixture(scope="module")
def fitted(independent):
    return fit_sindy(independent, truth="none", settings=FEW)


def predicted_cross(coef, gram, scale):
    """The products with the rates (F, 5) that coefficients ``coef`` (5, F) predict over the
    pre-scaled columns: ``fit_mobilities`` of them fits the structure to ``coef`` in the
    metric ``gram`` (the estimate before it was fitted to the rates)."""
    return gram @ (coef * scale).T


def _mobility_args(fitted, model) -> tuple:
    """The arguments of ``fit_mobilities`` after the products with the rates."""
    stats = model.statistics_
    return (
        stats.gram.sum(0),
        stats.squares.sum(0),
        structure(model),
        stats.col_scale,
        fitted.estimated.radius_m,
    )


@pytest.mark.filterwarnings("error::RuntimeWarning")  # no "overflow in exp" on the way
def test_coefficients_that_hold_no_finite_mobility_give_nan_not_an_exit(fitted):
    model = fitted.model
    stats = model.statistics_
    gram = stats.gram.sum(0)
    args = _mobility_args(fitted, model)
    # coefficients 1e20 times too large hold mobilities beyond any float's exp: "inf" exited
    from mqr_discover.sindy._estimate import MOBILITY_BOUNDS

    for coef in (model.coef_ * 1e20, np.zeros_like(model.coef_)):  # too large; none at all
        mu = fit_mobilities(predicted_cross(coef, gram, stats.col_scale), *args)
        assert np.isnan(mu).any()
        finite = mu[np.isfinite(mu)]
        assert np.all((finite > MOBILITY_BOUNDS[0]) & (finite < MOBILITY_BOUNDS[1]))
    recovered = fit_mobilities(predicted_cross(model.coef_, gram, stats.col_scale), *args)
    assert np.allclose(recovered, list(UNEQUAL.values()), rtol=1e-4)
    assert np.allclose(fit_mobilities(stats.cross.sum(0), *args), recovered, rtol=1e-4)


def test_a_resample_of_the_mobilities_is_the_fit_to_its_summed_statistics(fitted):
    """The intervals' resamples sum each trajectory's projected normal equations; a second
    route sums the full statistics with the same weights and fits them (``fit_mobilities``).
    More resamples than the support's begin with the support's, and are drawn the same way
    again."""
    from mqr_discover.sindy._estimate import _projected, _resampled, _solve

    model = fitted.model
    stats = model.statistics_
    basis, radius = structure(model), fitted.estimated.radius_m
    proj = _projected(stats, basis)
    weights = np.random.default_rng(7).integers(0, 3, size=(3, model.n_trajectories_))
    for w in weights.astype(np.float64):
        summed = weighted_mobilities(model, w, radius)
        assert np.allclose(_solve(*_resampled(w, proj, stats.squares), radius), summed, rtol=1e-8)
    many = copy_with_settings(fitted.model, n_bootstrap_estimate=40)
    est = estimate_mobilities(many, radius)
    assert est.n_bootstrap == 40 and len(est.resamples) == 40
    assert np.array_equal(estimate_mobilities(many, radius).resamples, est.resamples)
    assert np.array_equal(est.resamples[:FEW_RESAMPLES], fitted.estimated.resamples)


def test_the_effective_trajectories_count_those_that_carry_the_estimate(fitted):
    """Satterthwaite's (Σu²)²/Σu⁴ of the jackknife influences: against the jackknife made
    by ``fit_mobilities`` on the weighted full statistics, and a planted trajectory whose
    statistics are 1e4 times the others', which then carries each mobility alone."""
    from mqr_discover.sindy._estimate import _projected, _stretched, effective_trajectories

    model = fitted.model
    stats = model.statistics_
    basis, radius, k = structure(model), fitted.estimated.radius_m, model.n_trajectories_
    proj = _projected(stats, basis)
    nu = effective_trajectories(proj, stats.squares, radius)
    jack = []
    for i in range(k):
        w = np.ones(k)
        w[i] = 0.0
        jack.append(weighted_mobilities(model, w, radius))
    u = np.log(jack).mean(0) - np.log(jack)
    assert np.allclose(nu, (u**2).sum(0) ** 2 / (u**4).sum(0), rtol=1e-5)
    assert np.all((nu >= 1) & (nu <= k))
    scale = np.ones(k)
    scale[0] = 1e4
    planted = (proj[0] * scale[:, None, None, None], proj[1] * scale[:, None, None])
    assert np.all(effective_trajectories(planted, stats.squares * scale[:, None], radius) < 1.5)
    value, lo, hi = np.ones(3), np.full(3, 0.9), np.full(3, 1.2)
    same = _stretched(value, lo, hi, np.full(3, np.inf))
    assert np.allclose(same, (lo, hi))
    five = _stretched(value, lo, hi, np.full(3, 5.0))  # t_5 / z = 2.5706 / 1.9600
    assert np.allclose(np.log(five[0]), np.log(0.9) * 2.5706 / 1.9600, rtol=1e-4)
    assert np.allclose(np.log(five[1]), np.log(1.2) * 2.5706 / 1.9600, rtol=1e-4)


def weighted_mobilities(model, weights, radius):
    """``fit_mobilities`` of the full statistics summed with ``weights`` (K,) per trajectory."""
    stats = model.statistics_
    return fit_mobilities(
        np.einsum("k,kfe->fe", weights, stats.cross),
        np.einsum("k,kfg->fg", weights, stats.gram),
        weights @ stats.squares,
        structure(model),
        stats.col_scale,
        radius,
    )


def copy_with_settings(model, **changes):
    """A copy of a fitted model whose settings differ by ``changes``."""
    import copy
    import dataclasses

    out = copy.copy(model)
    out.settings = dataclasses.replace(model.settings, **changes)
    return out


def test_the_mobilities_do_not_read_a_small_term_left_out_as_a_zero(fitted):
    """The estimate fits the roller model to the data, not to the support: with the pair of
    mu_perp - mu_r terms dropped from the recovered equations, the mobilities stay (fitted to
    the coefficients instead, mu_perp moves toward mu_r)."""
    import copy

    model = copy.deepcopy(fitted.model)
    stats = model.statistics_
    names = model.feature_names_
    pair = [names.index(n) for n in ("vy my Bx", "vx mx By") if n in names]
    assert pair
    model.coef_[:, pair] = 0.0
    gram = stats.gram.sum(0)
    args = _mobility_args(fitted, model)
    from_coef = fit_mobilities(predicted_cross(model.coef_, gram, stats.col_scale), *args)
    truth = np.array(list(UNEQUAL.values()))
    est = estimate_mobilities(model, fitted.estimated.radius_m)
    assert abs(from_coef[1] / truth[1] - 1) > 1e-3  # the zeros pull it
    assert np.allclose([est.value[k] for k in ("mu_r", "mu_perp", "mu_t")], truth, rtol=1e-4)


def test_a_diverging_rollout_is_nan_and_counted_not_an_error(fitted):
    model = fitted.model
    coef = np.zeros_like(model.coef_)
    coef[0, model.feature_names_.index("vx^2")] = 1e3  # dvx/dt = 1000 vx^2: blows up at once
    bad = MQRSindy.from_coefficients(
        model.feature_names_, model.exponents_, coef, model.state_scale_
    )
    x0 = np.array([50.0, 0.0, 1.0, 0.0, 1.0])
    out = safe_simulate(bad, x0, np.linspace(0, 1, 201), frequency_hz=1.0, field_mT=6.0)
    assert out.shape == (201, 5) and np.isnan(out[-1]).all()
    note = diverged_note(np.array([0.01, np.inf, np.inf]), "on held-out rollers")
    assert note is not None and note.startswith("2 of 3 rollouts")
    assert diverged_note(np.array([0.01, 0.02]), "x") is None


def test_a_support_that_is_not_the_roller_models_is_warned_about_and_the_right_one_is_not(fitted):
    import copy

    model, st = fitted.model, fitted.settings
    assert structure_warning(model, fitted.estimated, st) is None
    names = model.feature_names_
    spurious = copy.copy(model)
    spurious.coef_ = model.coef_.copy()
    spurious.coef_[4, names.index("mz Bx dBx")] = 1e-3  # no rotation of the model has it
    text = structure_warning(spurious, fitted.estimated, st)
    assert text is not None and "1 recovered term(s) the roller model does not have" in text
    missed = copy.copy(model)
    missed.coef_ = model.coef_.copy()
    missed.coef_[0, names.index("vx mx Bx")] = 0.0  # the rolling term -mu_r (v.m) Bx
    text = structure_warning(missed, fitted.estimated, st)
    assert text is not None and "'vx mx Bx' in dvx/dt" in text


# -- the claim check ---------------------------------------------------------------------


def test_the_noise_free_fit_is_exact_and_its_intervals_cover(fitted):
    _names, truth = truth_matrix(true_equations(RollerParameters(**UNEQUAL)), fitted.feature_names)
    coef = np.zeros_like(truth)
    coef[:, : fitted.coefficients.shape[1]] = fitted.coefficients
    assert support_scores(coef, truth)["support_f1"] == 1.0
    assert not fitted.model.noise_corrected_  # no noise to correct for
    for name, value in UNEQUAL.items():
        assert fitted.estimated.value[name] == pytest.approx(value, rel=1e-4), name


@pytest.mark.parametrize("name", ["mu_r", "mu_perp", "mu_t"])
@pytest.mark.parametrize("factor", [0.9, 1.1])
def test_a_noise_free_claim_ten_percent_off_is_inconsistent_with_both_numbers(fitted, name, factor):
    st = fitted.settings
    right = check_claim(fitted.model, RollerParameters(**UNEQUAL), fitted.estimated, st)
    assert right["consistent"], right["per_mobility"]
    wrong = RollerParameters(**(UNEQUAL | {name: UNEQUAL[name] * factor}))
    check = check_claim(fitted.model, wrong, fitted.estimated, st)
    assert not check["consistent"]
    assert [k for k, v in check["per_mobility"].items() if v["inconsistent"]] == [name]
    from mqr_discover.sindy._report import _check_lines

    (line,) = _check_lines(check)
    assert f"{name} claimed {UNEQUAL[name] * factor:.4g} but estimated" in line


# -- threads ---------------------------------------------------------------------------


def test_threads_caps_the_blas_and_openmp_pools_inside_the_command_and_restores_them():
    seen = {}

    @click.command()
    @threads_option()
    def probe() -> None:
        seen["env"] = {v: os.environ.get(v) for v in THREAD_VARIABLES}
        seen["pools"] = [lib["num_threads"] for lib in threadpool_info()]

    before = {v: os.environ.get(v) for v in THREAD_VARIABLES}
    result = CliRunner().invoke(probe, ["--threads", "1"])
    assert result.exit_code == 0, result.output
    assert all(v == "1" for v in seen["env"].values()), seen
    assert seen["pools"] and all(n == 1 for n in seen["pools"]), seen
    assert {v: os.environ.get(v) for v in THREAD_VARIABLES} == before
    assert CliRunner().invoke(probe, ["--threads", "0"]).exit_code == 2


def test_every_command_takes_threads_defaulting_to_the_usable_cores():
    assert usable_cores() == len(os.sched_getaffinity(0))
    for name, command in cli.commands.items():
        options = {p.name: p for p in command.params}
        assert "threads" in options, name
        assert options["threads"].default is None, name  # resolved when the command runs
    seen = {}

    @click.command()
    @threads_option(pass_value=True)
    def probe(threads: int) -> None:
        seen["threads"] = threads

    assert CliRunner().invoke(probe, []).exit_code == 0
    assert seen["threads"] == usable_cores()


# -- the recovery at an extreme mobility ratio under noise (slow) ---------------------------


@pytest.mark.slow
def test_an_extreme_mobility_ratio_under_ten_percent_noise_is_recovered_and_covered(tmp_path):
    true = {"mu_r": 8e12, "mu_perp": 3.2e14, "mu_t": 1.5e13}  # mu_perp / mu_r = 40
    data = write_independent_dataset(tmp_path / "d", seed=1, n_per_block=3, duration_s=2.0, **true)
    fit = fit_sindy(data, noise=0.1, seed=0, truth="none")
    _names, truth = truth_matrix(true_equations(RollerParameters(**true)), fit.feature_names)
    coef = np.zeros_like(truth)
    coef[:, : fit.coefficients.shape[1]] = fit.coefficients
    assert support_scores(coef, truth)["support_f1"] == 1.0
    assert fit.model.noise_corrected_
    for name, value in true.items():
        lo, hi = fit.estimated.interval[name]
        assert lo <= value <= hi, (name, lo, value, hi)
    assert not any("not stable" in w or "roller model" in w for w in fit.warnings), fit.warnings
    assert len(STATE) == 5


# -- proposing the terms the roller model needs (the Wald test by trajectory) --------------


def _linear_problem(rng: np.random.Generator, beta: np.ndarray, n_traj: int, sigma: float):
    """Per-trajectory statistics of y = X beta + noise (rows independent), as a Problem over
    monomial terms (rows None: the terms are the parameters)."""
    from mqr_discover.sindy._regression import Problem
    from mqr_discover.sindy._symmetry import Group

    grams, cross = [], []
    for _ in range(n_traj):
        x = rng.standard_normal((20, len(beta)))
        y = x @ beta + sigma * rng.standard_normal(20)
        grams.append(x.T @ x)
        cross.append(x.T @ y)
    p = len(beta)
    return Problem(
        group=Group((0,), np.eye(p)[None], [str(i) for i in range(p)]),
        gram=np.stack(grams),
        cross=np.stack(cross),
        squares=np.zeros(n_traj),
        counts=np.full(n_traj, 20),
        col_scale=np.ones(p),
        y_scale=1.0,
        rows=None,
    )


def test_the_wald_standard_errors_match_the_spread_of_the_estimates_over_replicates():
    from mqr_discover.sindy._refine import _Trial

    rng = np.random.default_rng(5)
    beta, n_rep, n_traj = np.array([1.0, -0.5, 0.2]), 300, 40
    estimates, ses = [], []
    for _ in range(n_rep):
        prob = _linear_problem(rng, beta, n_traj, sigma=0.7)
        p, se = _Trial(prob, np.eye(3), np.ones(n_traj), np.eye(3)).fit()
        estimates.append(p)
        ses.append(se)
    spread = np.std(estimates, axis=0, ddof=1)
    # the sample std of n_rep normal estimates is within ~3/sqrt(2 n_rep) = 12 % of the truth;
    # the mean sandwich estimate over 40 trajectories is a few per cent low at most
    assert np.allclose(np.mean(ses, axis=0), spread, rtol=0.15), (np.mean(ses, axis=0), spread)
    assert np.allclose(np.mean(estimates, axis=0), beta, atol=4 * spread.max() / np.sqrt(n_rep))


def test_terms_dropped_one_by_one_give_the_fit_made_afresh_on_what_is_left():
    """The trial drops terms in the coordinates projected once; a second route builds the
    constraint basis of the final support from scratch (an SVD of every row held at zero)."""
    from mqr_discover.sindy._refine import _Trial
    from mqr_discover.sindy._regression import constraint_basis

    rng = np.random.default_rng(11)
    n_par, n_traj = 12, 30
    beta = rng.standard_normal(n_par) * (rng.random(n_par) < 0.5)
    prob = _linear_problem(rng, beta, n_traj, sigma=0.5)
    rows = rng.standard_normal((20, n_par)) * (rng.random((20, n_par)) < 0.3)
    rows[3] = rows[1] + rows[2]  # dependent on two others: dropping it holds nothing more
    weights = rng.multinomial(n_traj, np.full(n_traj, 1 / n_traj)).astype(np.float64)
    fits = _Trial(prob, rows, weights, np.eye(n_par))
    for term in (1, 2, 3, 7, 12):
        fits.drop(term)
    p, se = fits.fit()
    held = rows[[1, 2, 3, 7, 12]]
    fresh = _Trial(prob, rows, weights, constraint_basis(held, n_par))
    assert fits.reduced.shape[1] == fresh.basis.shape[1] == n_par - np.linalg.matrix_rank(held)
    p_fresh, se_fresh = fresh.fit()
    assert np.allclose(p, p_fresh, rtol=1e-9, atol=1e-12)
    assert np.allclose(se, se_fresh, rtol=1e-8, atol=1e-12)
    assert np.allclose(held @ p, 0.0, atol=1e-12)


def test_a_proposed_term_is_kept_when_the_data_determine_it_and_dropped_when_absent():
    from mqr_discover.sindy._refine import trial

    rng = np.random.default_rng(6)
    kept = np.array([True, True, False])
    proposed = np.array([False, False, True])
    none = np.zeros(3, dtype=bool)
    n_traj, sigma = 60, 1.0
    # present: beta_3 = 0.3 with a standard error of about sigma / sqrt(20 * 60) = 0.029: t ~ 10
    found = trial(
        _linear_problem(rng, np.array([1.0, -0.5, 0.3]), n_traj, sigma),
        kept,
        proposed,
        none,
        np.ones(n_traj),
        critical=3.02,
    )
    assert found is not None and found[1].tolist() == [True, True, True]
    # absent: kept in at most a few per cent of draws (level 0.01, two-sided 3.02 ~ 0.0025)
    kept_absent = 0
    for _ in range(100):
        prob = _linear_problem(rng, np.array([1.0, -0.5, 0.0]), n_traj, sigma)
        kept_absent += trial(prob, kept, proposed, none, np.ones(n_traj), 3.02) is not None
    assert kept_absent <= 3  # binomial(100, 0.0025): P(>= 4) < 1e-4


def test_a_doubted_term_is_dropped_unless_the_data_determine_it():
    """A recovered term no roller model has stays only when significant: absent from the data
    it is dropped in nearly every draw (the one kept has |t| >= 3.02, P ~ 0.0025), and a
    present one (t ~ 10) is kept, with the other terms refitted without it otherwise."""
    from mqr_discover.sindy._refine import trial

    rng = np.random.default_rng(7)
    kept = np.ones(3, dtype=bool)
    doubted = np.array([False, False, True])
    none = np.zeros(3, dtype=bool)
    n_traj, sigma = 60, 1.0
    present = _linear_problem(rng, np.array([1.0, -0.5, 0.3]), n_traj, sigma)
    assert trial(present, kept, none, doubted, np.ones(n_traj), 3.02) is None
    dropped = 0
    for _ in range(100):
        prob = _linear_problem(rng, np.array([1.0, -0.5, 0.0]), n_traj, sigma)
        found = trial(prob, kept, none, doubted, np.ones(n_traj), 3.02)
        if found is not None:
            p, support, t = found
            assert support.tolist() == [True, True, False] and p[2] == 0.0
            assert t[2] < 3.02  # its t when it was dropped
            dropped += 1
    assert dropped >= 97  # binomial(100, 0.9975): P(<= 96) < 1e-4


@pytest.mark.slow
def test_the_small_terms_of_the_smaller_mobility_are_proposed_and_kept_at_one_fortieth(tmp_path):
    # mu_perp / mu_r = 1/40, 120 rollers, 10 % noise: the mu_perp g terms of dvx/dt and dvy/dt
    # (0.02-0.03 of the rate) fall under every threshold that does not keep dozens of others
    true = {"mu_r": 3.2e14, "mu_perp": 8e12, "mu_t": 5e13}
    data = write_independent_dataset(tmp_path / "d", seed=1000, n_per_block=8, **true)
    fit = fit_sindy(data, noise=0.1, seed=0, truth="none")
    _names, truth = truth_matrix(true_equations(RollerParameters(**true)), fit.feature_names)
    coef = np.zeros_like(truth)
    coef[:, : fit.coefficients.shape[1]] = fit.coefficients
    assert support_scores(coef, truth)["support_f1"] == 1.0
    added = fit.diagnostics["support_trial"]["added"]
    assert {(a["equation"], a["term"]) for a in added} == {
        ("vx", "mx mz By^2"),
        ("vx", "my mz Bx By"),
        ("vy", "mx mz Bx By"),
        ("vy", "my mz Bx^2"),
    }
    assert not any("not stable" in w or "roller model" in w for w in fit.warnings), fit.warnings
    off = SindySettings(refine_support=False)
    plain = fit_sindy(data, noise=0.1, seed=0, truth="none", settings=off)
    assert any("roller model" in w for w in plain.warnings)  # without proposals: warned


@pytest.mark.slow
def test_the_groups_no_roller_model_has_are_dropped_at_forty_unless_determined(tmp_path):
    # mu_perp / mu_r = 40, 120 rollers, 10 % noise (data seed 1008): the thresholds keep two
    # rotation-covariant groups of four terms no roller model has, which the data do not
    # determine; on trial they go, and the true support is left
    true = {"mu_r": 8e12, "mu_perp": 3.2e14, "mu_t": 1.5e13}
    data = write_independent_dataset(tmp_path / "d", seed=1008, n_per_block=8, **true)

    def f1(fit) -> float:  # type: ignore[no-untyped-def]
        _names, truth = truth_matrix(true_equations(RollerParameters(**true)), fit.feature_names)
        coef = np.zeros_like(truth)
        coef[:, : fit.coefficients.shape[1]] = fit.coefficients
        return float(support_scores(coef, truth)["support_f1"])

    plain = fit_sindy(
        data, noise=0.1, seed=8, truth="none", settings=SindySettings(refine_support=False)
    )
    assert f1(plain) < 0.95 and any("roller model" in w for w in plain.warnings)
    fit = fit_sindy(data, noise=0.1, seed=8, truth="none")
    assert f1(fit) == 1.0
    tried = fit.diagnostics["support_trial"]
    assert tried["dropped"] and all(d["t"] < tried["critical_t"] for d in tried["dropped"])
    assert not any("roller model" in w for w in fit.warnings), fit.warnings


def test_a_term_left_out_whose_sign_the_resamples_do_not_agree_on_is_warned_about(fitted):
    """Near equal μ_⊥ and μ_r the pair ``vy my Bx``, ``vx mx By`` (coefficient μ_⊥ − μ_r) is
    needed or not depending on the resample: left out, it is named as undetermined; with
    resamples that agree on its sign it is a term needed, as before."""
    import copy
    import dataclasses

    model, st = fitted.model, fitted.settings
    names = model.feature_names_
    mu = fitted.estimated.value
    near = {"mu_r": mu["mu_r"], "mu_perp": 1.075 * mu["mu_r"], "mu_t": mu["mu_t"]}
    missed = copy.copy(model)
    missed.coef_ = model.coef_.copy()
    missed.coef_[0, names.index("vy my Bx")] = 0.0
    missed.coef_[1, names.index("vx mx By")] = 0.0
    rng = np.random.default_rng(0)

    def warning(spread: float) -> str | None:
        perp = near["mu_r"] * (1.075 + spread * rng.standard_normal(400))
        resamples = np.column_stack((np.full(400, near["mu_r"]), perp, np.full(400, near["mu_t"])))
        est = dataclasses.replace(fitted.estimated, value=near, resamples=resamples)
        return structure_warning(missed, est, st)

    loose = warning(0.1)  # μ_⊥ < μ_r in about a quarter of the resamples
    assert loose is not None and "2 term(s) it may need left out, of a sign" in loose
    assert "needs at the estimated mobilities left out" not in loose
    tight = warning(0.001)
    assert tight is not None and "2 term(s) it needs at the estimated mobilities left out" in tight
    assert "may need" not in tight


def test_a_candidate_whose_corrected_sum_of_squares_is_negative_scales_to_one_not_nan():
    """The noise correction subtracts the noise's share from each candidate's sum of squares;
    where the signal is below it the sum comes out negative, and its square root was NaN (a
    LinAlgError exit at μ̃_t/μ_r = 1/40 and 10 % noise)."""
    from mqr_discover.sindy._regression import Problem, Statistics
    from mqr_discover.sindy._symmetry import Group

    rng = np.random.default_rng(2)
    n_traj, p = 6, 3
    x = [rng.standard_normal((20, p)) for _ in range(n_traj)]
    gram = np.stack([xi.T @ xi for xi in x])
    gram[:, 2, 2] = -1.0  # over-corrected: no measurable signal left in candidate 2
    stats = Statistics(
        gram=gram,
        cross=np.stack([np.tile(xi.T @ xi[:, 0], (5, 1)).T for xi in x]),
        squares=np.ones((n_traj, 5)),
        counts=np.full(n_traj, 20),
        col_scale=np.ones(p),
        full_gram=gram.sum(0),
        full_scale=np.ones(p),
    )
    prob = Problem.of(Group((0,), np.eye(p)[None], ["a", "b", "c"]), stats, identity=True)
    assert np.all(np.isfinite(prob.col_scale)) and prob.col_scale[2] == 1.0
    assert np.all(np.isfinite(prob.gram))


def test_parameters_the_noise_correction_leaves_unmeasured_are_warned_about(independent, fitted):
    """Counted in the diagnostics (none on this data), and a warning when there are any."""
    import copy

    from mqr_discover.sindy._data import load_data
    from mqr_discover.sindy._run import data_warnings

    data = load_data(independent)
    assert fitted.model.diagnostics_["n_unmeasured_parameters"] == 0
    assert not any(
        "sum of squares that is negative" in w for w in data_warnings(data, fitted.model, FEW)
    )
    model = copy.copy(fitted.model)
    model.diagnostics_ = {**fitted.model.diagnostics_, "n_unmeasured_parameters": 3}
    (line,) = [w for w in data_warnings(data, model, FEW) if "sum of squares that is negative" in w]
    assert line.startswith("3 regression parameter(s)")
