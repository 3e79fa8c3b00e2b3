"""explain: the groups against their definition, a planted onset recovered, the collapse spread
on curves known to collapse and known not to, the mobility in Π_ω, the short rule, the anomaly
model on group features, and the command line."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from mqr_discover._dataset import Dataset, load_dataset, new_manifest
from mqr_discover._io import to_jsonable
from mqr_discover.anomaly import AnomalySettings, predict_anomaly, train_anomaly_model
from mqr_discover.anomaly._model_file import load_model
from mqr_discover.explanation import (
    ExplainSettings,
    GroupRule,
    collapse_curves,
    collapse_spread,
    explain,
    onset_threshold,
)
from mqr_discover.explanation._groups import choose_mobility
from mqr_discover.features import dimensionless_groups
from reference_model import (
    ROLLER_COLUMNS,
    Manifest,
    RollerParameters,
    SimulationSettings,
    count_labels,
)

PARAMS = RollerParameters()


def synthetic_rollers(n, seed, fields=(11.2,), freqs=(0.46, 1.0, 2.0), params=PARAMS, rate=None):
    """A campaign (the rollers.parquet columns) whose labels depend on the groups only.

    ``rate(groups) -> p``; default: 0.3 where Π_ω > 1.5 and Π_v > 1, else 0 (the planted
    onset is Π_ω* = 1.5). 2 % of the rest are straight.
    """
    rng = np.random.default_rng(seed)
    norm = rng.uniform(3e-13, 3e-11, n)
    sin_el = rng.uniform(-1, 1, n)
    az = rng.uniform(-np.pi, np.pi, n)
    cos_el = np.sqrt(1 - sin_el**2)
    m = norm[:, None] * np.column_stack((cos_el * np.cos(az), cos_el * np.sin(az), sin_el))
    rollers = pd.DataFrame(
        {
            "roller_id": np.arange(n, dtype=np.int64),
            "frequency_hz": rng.choice(freqs, n),
            "field_mT": rng.choice(fields, n),
            "m0_x_Am2": m[:, 0],
            "m0_y_Am2": m[:, 1],
            "m0_z_Am2": m[:, 2],
            "m0_norm_Am2": norm,
            "m0_elevation_deg": np.degrees(np.arcsin(sin_el)),
            "m0_azimuth_deg": np.degrees(az),
            "v0_um_s": rng.uniform(20, 200, n),
            "psi_deg": rng.uniform(0, 360, n),
        }
    )
    g = dimensionless_groups(rollers, params)
    planted = (g["pi_omega"] > 1.5) & (g["pi_v"] > 1.0)
    p = np.where(planted, 0.3, 0.0) if rate is None else rate(g)
    anomalous = rng.uniform(size=n) < p
    straight = ~anomalous & (rng.uniform(size=n) < 0.02)
    rollers["label"] = np.where(anomalous, "anomalous", np.where(straight, "straight", "regular"))
    rollers["mean_turning_deg"] = np.where(anomalous, 0.3, np.where(straight, 0.0, -1.0))
    rollers["mean_speed_um_s"] = rollers["v0_um_s"]
    return rollers[list(ROLLER_COLUMNS)]


def manifest(params=PARAMS, rollers: pd.DataFrame | None = None) -> Manifest:
    """A complete manifest for a synthetic roller table."""
    records = []
    if rollers is not None:
        counts = count_labels(rollers["field_mT"], rollers["frequency_hz"], rollers["label"])
        records = counts.to_dict(orient="records")
    else:
        records = [
            {
                "field_mT": 11.2,
                "frequency_hz": 1.0,
                "regular": 0,
                "anomalous": 0,
                "straight": 0,
                "total": 0,
                "anomalous_pct": 0.0,
            }
        ]
    return new_manifest(
        params,
        SimulationSettings(),
        records,
        n_rollers=0 if rollers is None else len(rollers),
        seed=0,
    )


def write(path: Path, rollers: pd.DataFrame, params=PARAMS) -> Path:
    return Dataset(manifest=manifest(params, rollers), rollers=rollers).save(path)


# --- the groups ------------------------------------------------------------------------------


def test_groups_follow_their_definition_with_unequal_mobilities():
    params = RollerParameters(radius_m=10e-6, mu_r=4e13, mu_perp=1e14, mu_t=2e13)
    rollers = pd.DataFrame(
        {
            "frequency_hz": [1.0],
            "field_mT": [10.0],
            "m0_norm_Am2": [1e-11],
            "m0_elevation_deg": [30.0],
            "v0_um_s": [100.0],
        }
    )
    g = dimensionless_groups(rollers, params).iloc[0]
    # sqrt(4e13 * 1e14) = 6.3246e13; times 1e-11 A m² times 1e-2 T = 6.3246 1/s.
    assert g["pi_omega"] == pytest.approx(2 * np.pi / 6.324555320336759, rel=1e-12)
    # c = mu_r / (a mu_t) = 2e5 1/m; c v0 = 20 1/s; over 2 pi.
    assert g["pi_v"] == pytest.approx(20 / (2 * np.pi), rel=1e-12)
    assert g["sin2_elevation"] == pytest.approx(0.25, rel=1e-12)
    # With equal mobilities Π_v reduces to v0 / (a ω).
    eq = dimensionless_groups(rollers, RollerParameters(radius_m=10e-6)).iloc[0]
    assert eq["pi_v"] == pytest.approx(100e-6 / (10e-6 * 2 * np.pi), rel=1e-12)
    with pytest.raises(ValueError, match="mobility"):
        dimensionless_groups(rollers, params, mobility="mu_x")


# --- the onset threshold -------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_planted_onset_is_recovered(seed):
    rng = np.random.default_rng(seed)
    n, t0, p_above, lo, hi = 20_000, 1.3, 0.1, 0.1, 10.0
    pi = np.exp(rng.uniform(np.log(lo), np.log(hi), n))
    anomalous = (pi > t0) & (rng.uniform(size=n) < p_above)
    t = onset_threshold(pi, anomalous, np.random.default_rng(seed + 10), n_boot=500)
    # The onset estimate is never below the true one; it exceeds t0 + delta with probability
    # exp(-n p f(t0) delta), f the density of Π at t0: delta for a 1e-6 chance.
    density = 1.0 / (t0 * np.log(hi / lo))
    delta = np.log(1e6) / (n * p_above * density)
    assert t0 <= t.value <= t0 + delta
    assert t.low == t.value <= t.high <= t0 + 3 * delta
    assert t.n_anomalous == anomalous.sum() and t.n_below == int((pi < t.value).sum())


# --- the collapse spread -------------------------------------------------------------------


def _blocks(n_per_block, shifts, rate, rng, edges):
    """Blocks whose Π ranges differ (Π = shift × u); labels drawn from rate(Π × factor)."""
    xs, ys, keys = [], [], []
    for b, (shift, factor) in enumerate(shifts):
        x = shift * np.exp(rng.uniform(0, np.log(30.0), n_per_block))
        xs.append(x)
        ys.append(rng.uniform(size=n_per_block) < rate(x * factor, edges))
        keys.append(np.full(n_per_block, b))
    return np.concatenate(xs), np.concatenate(ys), pd.DataFrame({"block": np.concatenate(keys)})


def _step_rate(x, edges):
    """A rate constant in each bin (so within-bin shape cannot mimic a spread): rising 0–30 %."""
    b = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, len(edges) - 2)
    return 0.3 * b / (len(edges) - 2)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_collapse_spread_is_noise_for_curves_that_collapse(seed):
    rng = np.random.default_rng(seed)
    edges = np.geomspace(0.1, 30.0, 13)
    shifts = [(0.1, 1.0), (0.2, 1.0), (0.4, 1.0), (0.8, 1.0)]
    x, y, blocks = _blocks(4000, shifts, _step_rate, rng, edges)
    spread = collapse_spread(collapse_curves(x, y, blocks, edges), min_n=30)
    assert spread.dof > 10
    # Pearson's statistic over dof has mean 1 and sd sqrt(2 / dof) under collapse.
    assert spread.consistent(z=4.0)
    assert spread.excess_relative_sd < 0.15


def test_collapse_spread_detects_curves_that_do_not_collapse():
    rng = np.random.default_rng(5)
    edges = np.geomspace(0.1, 30.0, 13)
    shifts = [(0.1, 1.0), (0.2, 2.0), (0.4, 4.0), (0.8, 0.5)]  # each block's rate is shifted
    x, y, blocks = _blocks(4000, shifts, _step_rate, rng, edges)
    spread = collapse_spread(collapse_curves(x, y, blocks, edges), min_n=30)
    assert not spread.consistent(z=4.0)
    assert spread.dispersion > 5 and spread.p_value < 1e-9


def test_mobility_choice_finds_the_planted_mobility():
    # Labels depend on Π_ω built with mu_perp alone; three campaigns with different mobilities.
    def rate(g):
        return np.where(g["pi_omega"] > 2.0, 0.25, 0.0)

    triples = [(5e13, 5e13, 5e13), (1e14, 5e13, 5e13), (5e13, 1e14, 5e13), (5e13, 5e13, 1e14)]
    datasets = []
    for i, (r, p, t) in enumerate(triples):
        params = RollerParameters(mu_r=r, mu_perp=p, mu_t=t)

        def planted(g, params=params):
            scale = np.sqrt(params.mu_r * params.mu_perp) / params.mu_perp
            return rate(g.assign(pi_omega=g["pi_omega"] * scale))

        rollers = synthetic_rollers(8000, 20 + i, params=params, rate=planted)
        datasets.append(
            Dataset(manifest=manifest(params, rollers), rollers=rollers, path=Path(f"d{i}"))
        )
    choice = choose_mobility(datasets)
    assert choice.distinguishable and choice.best == "mu_perp"
    best = choice.spreads[choice.candidates.index("mu_perp")]
    assert best.consistent(z=4.0)
    assert all(
        s.dispersion > 2 * best.dispersion
        for c, s in zip(choice.candidates, choice.spreads, strict=True)
        if c != "mu_perp"
    )
    same = choose_mobility([datasets[0], datasets[0]])
    assert not same.distinguishable


# --- the short rule -------------------------------------------------------------------------


def test_short_rule_recovers_planted_conditions():
    rng = np.random.default_rng(3)
    n = 20_000
    X = pd.DataFrame(
        {
            "pi_omega": np.exp(rng.uniform(np.log(0.1), np.log(20), n)),
            "pi_v": np.exp(rng.uniform(np.log(0.2), np.log(10), n)),
            "sin2_elevation": rng.uniform(0, 1, n),
        }
    )
    hot = (X["pi_omega"] > 2.0) & (X["pi_v"] > 1.0)
    y = (rng.uniform(size=n) < np.where(hot, 0.5, 0.002)).astype(int)
    rule = GroupRule(max_conditions=3, random_state=0).fit(X, y)
    assert rule.n_conditions_ <= 3 and rule.tree_.get_depth() <= 3
    text, rate, count = rule.leaves()[0]
    assert "Π_ω >" in text and "Π_v >" in text
    # The split points sit between neighbouring samples around the steps: far below 3 %.
    omega_thr = float(text.split("Π_ω > ")[1].split()[0])
    v_thr = float(text.split("Π_v > ")[1].split()[0])
    assert omega_thr == pytest.approx(2.0, rel=0.03) and v_thr == pytest.approx(1.0, rel=0.03)
    # The leaf's rate is the planted 0.5 within 4 binomial standard errors.
    assert abs(rate - 0.5) < 4 * np.sqrt(0.25 / count)
    assert rule.predict_proba(X)[:, 1].max() == rate
    assert "anomalous rate" in rule.formula()


# --- the anomaly model on group features ----------------------------------------------------

FAST = AnomalySettings(n_estimators=30, pd_rows=300, pd_grid=7, permutation_repeats=2)


def test_groups_model_trains_and_predicts_from_training_parameters(tmp_path):
    params = RollerParameters(mu_r=4e13, mu_perp=6e13, mu_t=5e13)
    data = write(tmp_path / "d", synthetic_rollers(5000, 4, params=params), params)
    settings = AnomalySettings(**{**FAST.to_dict(), "features": "groups"})
    report = train_anomaly_model(data, seed=0, settings=settings)
    report.save(tmp_path / "m")
    assert report.metrics["features"] == ["pi_omega", "pi_v", "sin2_elevation"]
    assert report.metrics["roc_auc"] > 0.9
    assert not (tmp_path / "m" / "fig4.png").exists()
    # Prediction at another field: groups from the model's training parameters and the given B0.
    rollers = load_dataset(data).rollers.iloc[:200].assign(field_mT=6.0)
    csv = tmp_path / "ic.csv"
    cols = [
        "roller_id",
        "frequency_hz",
        "m0_x_Am2",
        "m0_y_Am2",
        "m0_z_Am2",
        "v0_um_s",
        "psi_deg",
        "field_mT",
    ]
    rollers[cols].to_csv(csv, index=False)
    table = predict_anomaly(tmp_path / "m" / "model.skops", csv)
    bundle = load_model(tmp_path / "m" / "model.skops")
    expected = bundle["estimator"].predict_proba(dimensionless_groups(rollers, params))[:, 1]
    np.testing.assert_allclose(table["p_anomalous"].to_numpy(), expected, rtol=1e-12)
    with pytest.raises(ValueError, match="features"):
        AnomalySettings(features="other")


# --- explain end to end ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def campaigns(tmp_path_factory) -> list[Path]:
    root = tmp_path_factory.mktemp("explain")
    return [
        write(root / "train", synthetic_rollers(6000, 7, fields=(11.2,))),
        write(root / "other", synthetic_rollers(4000, 8, fields=(6.0, 16.0))),
    ]


def test_explain_measures_planted_onset_and_transfer(campaigns, tmp_path):
    settings = ExplainSettings(forest=FAST, n_boot=300)
    result = explain(campaigns, settings, seed=1)
    t = result.threshold
    assert 1.5 <= t.value < 1.5 * 1.05 and t.low <= t.value <= t.high
    # Planted: no anomalous roller below 1.5, so below Π_ω* (< 1.05 × 1.5) lie only those
    # between 1.5 and Π_ω*: a few percent of the anomalous ones at most.
    b = result.below
    assert (b["n_anomalous_below"] <= 0.05 * b["n_anomalous"]).all()
    s = result.scores
    groups = s[(s["model"] == "forest (groups)") & (s["field_mT"] != 11.2)]
    assert set(groups["field_mT"]) == {6.0, 16.0} and (groups["roc_auc"] > 0.9).all()
    out = result.save(tmp_path / "out")
    text = (out / "explain.md").read_text()
    assert f"Π_ω* = {t.value:.3g}" in text and "bootstrap interval" in text
    doc = json.loads((out / "explain.json").read_text())
    assert doc == to_jsonable(result.to_dict())  # strict JSON: a NaN is written as null
    assert doc["threshold"]["value"] == t.value and (out / "collapse.png").stat().st_size > 1000
    # Statements follow the numbers: the same data with a stricter rule target changes the verdict.
    strict = dataclasses.replace(result, settings=dataclasses.replace(settings, rule_auc_ratio=1.5))
    from mqr_discover.explanation._report import report_markdown

    assert "which reaches the target 0.95" in text  # the planted rule is exact
    strict_text = report_markdown(strict)
    assert "falls short of the target 1.5" in strict_text


def test_cli_explain_writes_report_and_rejects_bad_input(tmp_path, capsys):
    train = write(tmp_path / "train", synthetic_rollers(2500, 9))
    other = write(tmp_path / "other", synthetic_rollers(1500, 10, fields=(6.0,)))
    out = tmp_path / "cli"
    args = ["explain", "--data", str(train), "--data", str(other), "--n-boot", "200"]
    assert run(*args, "--out", str(out)) == 0
    assert "Π_ω*" in capsys.readouterr().out
    written = {p.name for p in out.iterdir() if not p.name.startswith(".")}
    assert written == {"explain.md", "explain.json", "collapse.png"}
    assert run(*args, "--out", str(out)) == 2  # exists
    assert "already exists" in capsys.readouterr().err
    assert run("explain", "--data", str(tmp_path / "missing"), "--out", str(tmp_path / "x")) == 2
    assert not (tmp_path / "x").exists()
    capsys.readouterr()
    assert run(*args, "--train-field-mT", "3", "--out", str(tmp_path / "y")) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "at 3 mT" in err
    assert not (tmp_path / "y").exists()


def test_cli_predict_anomaly_with_group_features(tmp_path, capsys):
    data = write(tmp_path / "d", synthetic_rollers(2500, 11))
    out = tmp_path / "m"
    assert (
        run("predict-anomaly", "--data", str(data), "--features", "groups", "--out", str(out)) == 0
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["features"] == ["pi_omega", "pi_v", "sin2_elevation"]
    assert metrics["settings"]["features"] == "groups"
    csv = tmp_path / "ic.csv"
    cols = ["roller_id", "frequency_hz", "m0_x_Am2", "m0_y_Am2", "m0_z_Am2", "v0_um_s", "psi_deg"]
    load_dataset(data).rollers[cols].iloc[:10].to_csv(csv, index=False)
    model = str(out / "model.skops")
    assert run("predict-anomaly", "--model", model, "--initial-conditions", str(csv)) == 0
    capsys.readouterr()
    args = ["predict-anomaly", "--model", model, "--initial-conditions", str(csv)]
    assert run(*args, "--features", "raw") == 2
    assert "training option" in capsys.readouterr().err


def test_cli_defaults_are_the_settings_defaults():
    from mqr_discover.cli._explain import explain as command

    defaults = {p.name: p.default for p in command.params}
    settings = ExplainSettings()
    assert defaults["n_boot"] == settings.n_boot
    assert defaults["train_field_mT"] == settings.train_field_mT


def test_a_small_dataset_is_split_by_label_alone_and_a_tiny_one_refused():
    """Eight held-out rollers cannot cover nine label x frequency strata (sklearn raised a
    ValueError, an internal error): the split then keeps both labels on either side."""
    from mqr_discover.explanation._run import _split
    from reference_model import InputError

    frequencies = np.repeat([0.5, 1.0, 1.5, 2.0, 2.5], 6)
    anomalous = np.tile([True, False, False, False, True, False], 5)
    rollers = pd.DataFrame({"frequency_hz": frequencies, "anomalous": anomalous})
    train, test = _split(rollers, 0.2, seed=0)  # 6 held out, 10 strata
    assert len(test) == 6 and len(np.intersect1d(train, test)) == 0
    assert len(train) + len(test) == len(rollers)
    for part in (train, test):
        assert set(anomalous[part]) == {True, False}
    with pytest.raises(InputError, match="too few to hold"):
        _split(rollers.iloc[:3], 0.2, seed=0)
