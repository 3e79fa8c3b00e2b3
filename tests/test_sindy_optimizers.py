"""The optional optimizers and the weak formulation of SINDy (docs/sindy.md, "Optimizers")."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import FEW_RESAMPLES, truth_rows

from mqr_discover.sindy._data import add_noise
from mqr_discover.sindy._library import STATE
from mqr_discover.sindy._model import MQRSindy
from mqr_discover.sindy._settings import SindySettings

QUICK = {"thresholds": (0.03, 0.06, 0.1, 0.2, 0.3), "cv_folds": 3}


def _rel(model: MQRSindy, rows: tuple[int, ...] = (0, 1, 2, 3, 4)) -> float:
    truth = truth_rows(model)[list(rows)]
    return float(np.linalg.norm(model.coef_[list(rows)] - truth) / np.linalg.norm(truth))


@pytest.mark.filterwarnings("error")  # pysindy's expected AxesWarning is filtered by the fit
def test_weak_form_recovers_every_equation_from_noise_free_data(small_trajectories):
    z, t = small_trajectories
    st = SindySettings(
        formulation="weak", n_bootstrap=FEW_RESAMPLES, n_bootstrap_estimate=FEW_RESAMPLES
    )
    model = MQRSindy(st, random_state=0).fit(z, t)
    assert model.differentiation_ == "weak"
    truth = truth_rows(model)
    assert np.array_equal(model.coef_ != 0, truth != 0)
    assert _rel(model) < 1e-4
    # Same seed, same windows; and the caller's generator state is left alone.
    np.random.seed(5)  # noqa: NPY002
    again = MQRSindy(st, random_state=0).fit(z, t)
    assert np.random.randint(1000) == np.random.RandomState(5).randint(1000)  # noqa: NPY002
    np.testing.assert_array_equal(again.coef_, model.coef_)


@pytest.mark.slow
def test_weak_form_beats_smoothing_on_the_moment_equations_at_1pc_noise(small_trajectories):
    z, t = small_trajectories
    noisy = add_noise(z, 0.01, np.random.default_rng(2))
    weak = MQRSindy(SindySettings(formulation="weak", **QUICK), random_state=0).fit(noisy, t)
    strong = MQRSindy(SindySettings(formulation="strong", **QUICK), random_state=0).fit(noisy, t)
    truth = truth_rows(weak)
    for i in (2, 3, 4):  # mx my mz
        assert np.array_equal(weak.coef_[i] != 0, truth[i] != 0), STATE[i]
    assert _rel(weak, (2, 3, 4)) < 0.01
    assert _rel(weak, (2, 3, 4)) < _rel(strong, (2, 3, 4))


@pytest.mark.parametrize("optimizer", ["sr3", "ensemble"])
def test_sr3_and_the_trajectory_bootstrap_recover_noise_free_data(small_trajectories, optimizer):
    z, t = small_trajectories
    st = SindySettings(optimizer=optimizer, n_bootstrap=5, **QUICK)
    model = MQRSindy(st, random_state=0).fit(z, t)
    truth = truth_rows(model)
    assert np.array_equal(model.coef_ != 0, truth != 0)
    assert _rel(model) < 1e-3
    assert np.all(model.inclusion_probability_[truth != 0] == 1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"optimizer": "lasso"}, "optimizer"),
        ({"formulation": "integral"}, "formulation"),
        ({"sr3_nu": 0.0}, "sr3_nu"),
        ({"n_bootstrap": 1}, "n_bootstrap"),
        ({"ensemble_inclusion": 0.0}, "ensemble_inclusion"),
        ({"weak_subdomains": 0}, "weak_subdomains"),
        ({"weak_half_width_s": -1.0}, "weak_half_width_s"),
        ({"library": "fourier"}, "library"),
    ],
)
def test_bad_optimizer_settings_are_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        SindySettings(**kwargs)


def test_the_weak_window_follows_the_sampling_and_fits_the_trajectories(small_trajectories):
    from mqr_discover.sindy._rows import weak_window

    _z, t = small_trajectories  # 0.5 s every 5 ms
    w = weak_window(t, SindySettings())
    assert w.half_width_s == pytest.approx(0.05) and w.samples_per_window == 21
    coarse = [ti[::4] for ti in t]  # every 20 ms: the window widens with the interval
    w = weak_window(coarse, SindySettings())
    assert w.half_width_s == pytest.approx(0.2) and w.samples_per_window == 21
    w = weak_window(t, SindySettings(weak_half_width_s=0.3))  # longer than half the data
    assert w.shortened and w.half_width_s == pytest.approx(0.45 * 0.5)
