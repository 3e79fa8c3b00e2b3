"""SINDy recovery on small noise-free data, and ``fit-sindy`` in-process."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest
from helpers import FEW_RESAMPLES, truth_rows
from helpers import run_cli as run

from mqr_discover.sindy._data import add_noise
from mqr_discover.sindy._library import STATE
from mqr_discover.sindy._model import IntegrationError, MQRSindy
from mqr_discover.sindy._regression import SR3_EXPECTED, expected_warnings
from mqr_discover.sindy._settings import SindySettings


@pytest.mark.filterwarnings("error")  # the strong fit on clean data warns about nothing
def test_moment_and_velocity_equations_are_recovered_from_small_noise_free_data(small_trajectories):
    z, t = small_trajectories
    st = SindySettings(
        formulation="strong", n_bootstrap=FEW_RESAMPLES, n_bootstrap_estimate=FEW_RESAMPLES
    )
    model = MQRSindy(st, random_state=0).fit(z, t)
    truth = truth_rows(model)
    assert model.differentiation_ == "finite_difference"
    assert [d["term"] for d in model.dependent_inputs_] == ["By dBy"]
    for i, eq in enumerate(STATE):
        assert np.array_equal(model.coef_[i] != 0, truth[i] != 0), eq
        err = np.linalg.norm(model.coef_[i] - truth[i]) / np.linalg.norm(truth[i])
        assert err < 1e-3, (eq, err)
    # The recovered model integrates like the truth.
    x = model.simulate(
        z[0][0, :5], t[0], frequency_hz=0.86, field_mT=6.0
    )  # roller 0: 0.86 Hz, 6 mT
    rel = np.linalg.norm((x - z[0][:, :5]) / model.state_scale_) / np.linalg.norm(
        z[0][:, :5] / model.state_scale_
    )
    assert rel < 1e-3


def test_noisy_data_switch_to_smoothing_and_still_find_the_moment_equations(small_trajectories):
    z, t = small_trajectories
    noisy = add_noise(z, 0.01, np.random.default_rng(0))
    assert np.array_equal(noisy[0][:, 5:], z[0][:, 5:])  # the field stays exact
    quick = SindySettings(
        thresholds=(0.03, 0.06, 0.1, 0.2, 0.3),
        cv_folds=3,
        formulation="strong",
        n_bootstrap=FEW_RESAMPLES,
        n_bootstrap_estimate=FEW_RESAMPLES,
    )
    model = MQRSindy(quick, random_state=0).fit(noisy, t)
    assert model.differentiation_ == "savgol"
    np.testing.assert_allclose(model.noise_estimate_, 0.01, rtol=0.3)
    truth = truth_rows(model)
    for i in (2, 3, 4):  # mx my mz
        assert np.array_equal(model.coef_[i] != 0, truth[i] != 0), STATE[i]
        assert np.linalg.norm(model.coef_[i] - truth[i]) / np.linalg.norm(truth[i]) < 0.02


def test_bad_trajectories_are_rejected(small_trajectories):
    z, t = small_trajectories
    with pytest.raises(ValueError, match="at least 2 trajectories"):
        MQRSindy().fit(z[:1], t[:1])
    with pytest.raises(ValueError, match="samples"):
        MQRSindy().fit([zi[:10] for zi in z], [ti[:10] for ti in t])
    with pytest.raises(ValueError, match="evenly spaced"):
        MQRSindy().fit(z, [ti**2 for ti in t])


def test_fit_sindy_writes_the_files_of_section_7(
    tiny_sindy_dataset, tmp_path, capsys, few_resamples
):
    out = tmp_path / "fit"
    code = run(
        "fit-sindy", "--data", str(tiny_sindy_dataset), "--noise-sweep", "0", "--out", str(out)
    )
    assert code == 0
    printed = capsys.readouterr().out
    assert "support F1" in printed
    assert "condition number" in printed and "removed, exact on these data" in printed
    for name in (
        "sindy.json",
        "equations.txt",
        "rollout.png",
        "noise_sweep.csv",
        "noise_sweep.png",
    ):
        assert (out / name).is_file(), name
    report = json.loads((out / "sindy.json").read_text())
    names = report["feature_names"]
    assert "mx my By" in names and "my^2 Bx" in names and "mz dBx" in names
    assert set(report["coefficients"]) == set(report["truth"]) == set(STATE)
    assert all(len(report["coefficients"][eq]) == len(names) for eq in STATE)
    assert report["truth"]["mx"][names.index("vx mz")] == pytest.approx(1 / 10.8)
    m = report["metrics"]
    for key in (
        "support_precision",
        "support_recall",
        "support_f1",
        "coef_rel_error",
        "rollout_rel_error",
        "per_equation",
    ):
        assert key in m
    assert m["support_f1"] == 1.0 and m["coef_rel_error"] < 1e-3 and m["rollout_rel_error"] < 1e-2
    assert report["diagnostics"]["condition_number_naive"] is None  # B.dB = 0: singular
    # 12 short rollers at two field magnitudes: nearly singular (strong form, 1.5e8), and
    # numerically singular in the weak form (default) — the fit above is still exact.
    cond = report["diagnostics"]["condition_number"]
    assert cond is None or cond > 1e6
    assert report["settings"]["formulation"] == "weak"
    assert report["settings"]["n_bootstrap"] == FEW_RESAMPLES
    assert isinstance(report["diagnostics"]["collinear_groups"], list)
    assert report["diagnostics"]["dependent_inputs"][0]["term"] == "By dBy"
    assert report["settings"]["noise"] == 0.0
    sweep = pd.read_csv(out / "noise_sweep.csv")
    assert list(sweep["noise"]) == [0.0] and sweep["support_f1"][0] == 1.0
    text = (out / "equations.txt").read_text()
    assert "dmz/dt" in text and "vx mx" in text


def test_fit_sindy_rejects_bad_input_without_leaving_output(tiny_sindy_dataset, tmp_path, capsys):
    out = tmp_path / "fit"
    assert run("fit-sindy", "--data", str(tmp_path / "nope"), "--out", str(out)) == 2
    assert "does not exist" in capsys.readouterr().err
    assert (
        run("fit-sindy", "--data", str(tiny_sindy_dataset), "--noise", "-0.1", "--out", str(out))
        == 2
    )
    no_traj = tmp_path / "no_traj"
    no_traj.mkdir()
    for name in ("manifest.json", "rollers.parquet"):
        (no_traj / name).write_bytes((tiny_sindy_dataset / name).read_bytes())
    assert run("fit-sindy", "--data", str(no_traj), "--out", str(out)) == 2
    assert "trajectories" in capsys.readouterr().err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".fit")] == []
    out.mkdir()
    assert run("fit-sindy", "--data", str(tiny_sindy_dataset), "--out", str(out)) == 2
    assert "already exists" in capsys.readouterr().err
    assert list(out.iterdir()) == []


def _squared_vx_model() -> MQRSindy:
    """dvx/dt = vx², the other rates zero: from vx(0) = 1, vx = 1 / (1 - t) blows up at t = 1."""
    model = MQRSindy()
    model.exponents_ = np.array([[2, 0, 0, 0, 0, 0, 0, 0, 0]])
    model.coef_ = np.zeros((5, 1))
    model.coef_[0, 0] = 1.0
    model.state_scale_ = np.ones(5)
    return model


def test_a_model_that_blows_up_stops_at_the_limit_and_a_failed_integration_raises():
    model, t = _squared_vx_model(), np.linspace(0.0, 2.0, 201)
    x0 = np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    x = model.simulate(x0, t, frequency_hz=1.0, field_mT=1.0, blow_up=100.0)
    good = ~np.isnan(x[:, 0])
    # the event stops the integration where vx = 100, i.e. t = 0.99: later rows are NaN
    assert t[good].max() == pytest.approx(0.99) and np.all(np.isnan(x[~good]))
    np.testing.assert_allclose(x[good, 0], 1 / (1 - t[good]), rtol=1e-6)
    with pytest.raises(IntegrationError, match=r"failed at t = 1 s \(of 2 s\)"):
        model.simulate(x0, t, frequency_hz=1.0, field_mT=1.0, blow_up=np.inf)


def test_only_the_expected_optimizer_warnings_are_filtered():
    from scipy.linalg import LinAlgWarning
    from sklearn.exceptions import ConvergenceWarning

    raised = [
        ("SR3 did not converge after 200 iterations.", ConvergenceWarning),
        ("Ill-conditioned matrix", LinAlgWarning),
        ("lbfgs failed to converge", ConvergenceWarning),
        ("something else", UserWarning),
    ]
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with expected_warnings(SR3_EXPECTED):
            for message, category in raised:
                warnings.warn(message, category, stacklevel=1)
    assert [str(w.message) for w in seen] == [m for m, _ in raised[1:]]
