"""Anomaly classifier: planted dependence found, noise ranked last, save/load round trip, CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import skops.io as sio
from helpers import run_cli as run
from sklearn.inspection import partial_dependence
from sklearn.metrics import roc_auc_score

from mqr_discover import (
    AnomalyFit,
    Dataset,
    load_anomaly_model,
    load_dataset,
    predict_anomaly,
    train_anomaly_model,
)
from mqr_discover._dataset import new_manifest
from mqr_discover.anomaly import AnomalyForest, AnomalySettings, youden_threshold
from mqr_discover.anomaly._eval import held_out_importance
from mqr_discover.anomaly._model_file import TRUSTED_TYPES, load_model
from mqr_discover.features import features_from_rollers
from reference_model import (
    ROLLER_COLUMNS,
    Provenance,
    RollerParameters,
    SimulationSettings,
    count_labels,
)

FAST = AnomalySettings(n_estimators=40, pd_rows=300, pd_grid=9, pd_grid_2d=5, permutation_repeats=3)


def planted_rollers(n: int, seed: int) -> pd.DataFrame:
    """A synthetic campaign (``rollers.parquet`` columns) whose labels depend on v0 and |m0| only.

    P(anomalous) = 0.6 where v0 > 150 µm/s and |m0| < 10 pA m², else 0.005; 2 % straight.
    Elevation, azimuth and ψ are pure noise; frequency has no effect either.
    """
    rng = np.random.default_rng(seed)
    norm = rng.uniform(3e-13, 3e-11, n)
    cos_t = rng.uniform(-1, 1, n)
    az = rng.uniform(-np.pi, np.pi, n)
    sin_t = np.sqrt(1 - cos_t**2)
    m = norm[:, None] * np.column_stack((sin_t * np.cos(az), sin_t * np.sin(az), cos_t))
    v0 = rng.uniform(20, 200, n)
    hot = (v0 > 150) & (norm < 1e-11)
    anomalous = rng.uniform(size=n) < np.where(hot, 0.6, 0.005)
    straight = ~anomalous & (rng.uniform(size=n) < 0.02)
    label = np.where(anomalous, "anomalous", np.where(straight, "straight", "regular"))
    theta = np.where(anomalous, 0.3, np.where(straight, 0.0, -1.0))
    return pd.DataFrame(
        {
            "roller_id": np.arange(n, dtype=np.int64),
            "frequency_hz": rng.choice([0.46, 1.5, 2.0], n),
            "field_mT": np.full(n, 11.2),
            "m0_x_Am2": m[:, 0],
            "m0_y_Am2": m[:, 1],
            "m0_z_Am2": m[:, 2],
            "m0_norm_Am2": norm,
            "m0_elevation_deg": np.degrees(np.arcsin(cos_t)),
            "m0_azimuth_deg": np.degrees(az),
            "v0_um_s": v0,
            "psi_deg": rng.uniform(0, 360, n),
            "mean_turning_deg": theta,
            "label": label,
            "mean_speed_um_s": v0,
        }
    )[list(ROLLER_COLUMNS)]


def write_dataset(path: Path, rollers: pd.DataFrame) -> Path:
    """Save a synthetic roller table as a dataset directory with a complete manifest."""
    counts = count_labels(rollers["field_mT"], rollers["frequency_hz"], rollers["label"])
    manifest = new_manifest(
        RollerParameters(),
        SimulationSettings(),
        counts.to_dict(orient="records"),
        n_rollers=len(rollers),
        seed=0,
        provenance=Provenance(command="synthetic test campaign with a planted dependence"),
    )
    return Dataset(manifest=manifest, rollers=rollers).save(path)


@pytest.fixture(scope="module")
def planted_dir(tmp_path_factory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("planted") / "data", planted_rollers(6000, 1))


@pytest.fixture(scope="module")
def trained(planted_dir) -> AnomalyFit:
    return train_anomaly_model(planted_dir, seed=3, settings=FAST)


@pytest.fixture(scope="module")
def trained_dir(trained, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("trained") / "model"
    trained.save(out)
    return out


def initial_conditions_csv(path: Path, rollers: pd.DataFrame) -> Path:
    cols = ["roller_id", "frequency_hz", "m0_x_Am2", "m0_y_Am2", "m0_z_Am2", "v0_um_s", "psi_deg"]
    rollers[cols].to_csv(path, index=False)
    return path


# --- the estimator -------------------------------------------------------------------------


def test_classifier_finds_planted_dependence_and_ranks_noise_last():
    rng = np.random.default_rng(0)
    n = 8000
    X = pd.DataFrame(
        {
            "signal": rng.uniform(0, 10, n),
            "weak": rng.uniform(0, 10, n),
            "noise": rng.uniform(0, 10, n),
        }
    )
    p_true = 0.003 + 0.25 * (X["signal"] > 7) * (0.4 + 0.06 * X["weak"])
    y = (rng.uniform(size=n) < p_true).astype(int)
    train, test = np.arange(n) < 6000, np.arange(n) >= 6000
    clf = AnomalyForest(n_estimators=60, n_jobs=1, random_state=0).fit(X[train], y[train])
    p = clf.predict_proba(X[test])[:, 1]
    assert roc_auc_score(y[test], p) > 0.85
    # Prior-corrected probabilities are rates: the mean matches the prevalence.
    assert abs(p.mean() - y[test].mean()) < 0.3 * y[test].mean()
    # Partial dependence shows the planted step at signal = 7 (true rates 0.3 % vs ~14 %).
    pdp = partial_dependence(
        clf,
        X[test],
        ["signal"],
        custom_values={"signal": np.array([2.0, 5.0, 8.5, 9.5])},
        response_method="predict_proba",
        method="brute",
    )
    low, high = pdp["average"][0][:2], pdp["average"][0][2:]
    assert high.min() > 5 * low.max()
    assert 0.07 < high.mean() < 0.25
    imp = held_out_importance(clf, X[test], y[test], AnomalySettings(permutation_repeats=5), seed=0)
    assert list(imp) == ["signal", "weak", "noise"]
    assert imp["noise"]["relative_to_largest"] < 0.05


def test_threshold_is_chosen_without_the_test_set():
    rng = np.random.default_rng(1)
    X = rng.uniform(size=(3000, 2))
    y = (rng.uniform(size=3000) < 0.02 + 0.3 * (X[:, 0] > 0.8)).astype(int)
    a = AnomalyForest(n_estimators=30, random_state=0).fit(X, y)
    b = AnomalyForest(n_estimators=30, random_state=0).fit(X, y)
    # Out-of-bag probabilities only: a row's own trees never score it.
    assert np.isfinite(a.oob_proba_).mean() > 0.99
    ta, ba = youden_threshold(y, a.oob_proba_)
    assert (ta, ba) == youden_threshold(y, b.oob_proba_) and 0 < ta < 1
    assert ba > 0.7
    assert set(a.predict(X)) <= {0, 1}
    with pytest.raises(ValueError, match="binary"):
        AnomalyForest().fit(X, np.zeros(3000))


# --- training on a planted campaign ------------------------------------------------------------


def test_training_finds_the_planted_dependence(trained, trained_dir, planted_dir):
    m = trained.metrics
    assert m["roc_auc"] > 0.9 and m["average_precision"] > 0.5
    imp = m["permutation_importance"]
    planted = min(imp["v0_um_s"]["mean"], imp["m0_norm_pAm2"]["mean"])
    for noise in ("m0_elevation_deg", "m0_azimuth_deg", "psi_deg", "frequency_hz"):
        assert imp[noise]["mean"] < 0.1 * planted, noise
    assert set(list(imp)[:2]) == {"v0_um_s", "m0_norm_pAm2"}
    pd_v = m["partial_dependence"]["v0_um_s"]
    grid, p = np.array(pd_v["grid"]), np.array(pd_v["p_anomalous_pct"])
    assert p[grid > 165].min() > 4 * p[grid < 135].max()
    # Straight rollers: set aside, counted, not merged.
    rollers = pd.read_parquet(planted_dir / "rollers.parquet")
    n_straight = int((rollers["label"] == "straight").sum())
    assert m["straight"]["n_total"] == n_straight > 0
    assert m["n_train"] + m["n_test"] == len(rollers) - n_straight
    assert m["straight"]["n_train_excluded"] + m["straight"]["n_test_excluded"] == n_straight
    written = json.loads((trained_dir / "metrics.json").read_text())
    for key in (
        "roc_auc",
        "average_precision",
        "balanced_accuracy",
        "n_train",
        "n_test",
        "threshold",
        "permutation_importance",
    ):
        assert key in written
    assert "Youden" in written["threshold"]["rule"]


def test_same_seed_same_result(planted_dir, trained):
    again = train_anomaly_model(load_dataset(planted_dir), seed=3, settings=FAST)
    assert again.metrics["roc_auc"] == trained.metrics["roc_auc"]
    assert again.metrics["threshold"] == trained.metrics["threshold"]


def test_figures_and_comparison_are_written(trained, trained_dir):
    out = trained_dir
    assert (out / "fig4.png").stat().st_size > 10_000
    for key in "abcdef":
        assert (out / f"fig4{key}.png").is_file()
    text = (out / "paper_comparison.md").read_text()
    entries = json.loads((out / "paper_comparison.json").read_text())
    assert [e["statement"] for e in entries] == [s.key for s in trained.comparison.statements]
    for entry in entries:
        assert entry["status"] in ("agrees", "close", "partly", "differs", "no-statement")
        assert entry["reason"] and entry["label"].replace("|", r"\|") in text
        assert entry["classifier"]["status"] in ("agrees", "differs", "no-statement")
    assert "ROC AUC" in trained.summary() and "paper comparison" in trained.summary()


# --- the model file -------------------------------------------------------------------------


def test_save_load_predict_gives_identical_probabilities(trained_dir, planted_dir, tmp_path):
    rollers = pd.read_parquet(planted_dir / "rollers.parquet").iloc[:500]
    bundle = load_model(trained_dir / "model.skops")
    assert bundle["training_manifest"]["command"].startswith("synthetic")
    assert sorted(sio.get_untrusted_types(file=trained_dir / "model.skops")) == sorted(
        TRUSTED_TYPES
    )
    csv = initial_conditions_csv(tmp_path / "ic.csv", rollers)
    table = predict_anomaly(trained_dir / "model.skops", csv)
    # The Python API gives the same numbers from a DataFrame, as the CLI does from a file.
    model = load_anomaly_model(trained_dir / "model.skops")
    np.testing.assert_array_equal(model.predict_proba(rollers)[:, 1], table["p_anomalous"])
    np.testing.assert_array_equal(
        predict_anomaly(model, rollers)["p_anomalous"], table["p_anomalous"]
    )
    assert (
        run(
            "predict-anomaly",
            "--model",
            str(trained_dir / "model.skops"),
            "--initial-conditions",
            str(csv),
            "--out",
            str(tmp_path / "p.csv"),
        )
        == 0
    )
    expected = bundle["estimator"].predict_proba(
        features_from_rollers(rollers, bundle["features"])
    )[:, 1]
    np.testing.assert_array_equal(table["p_anomalous"].to_numpy(), expected)
    assert list(table.columns) == ["roller_id", "p_anomalous", "predicted_label"]
    assert table["roller_id"].tolist() == rollers["roller_id"].tolist()
    written = pd.read_csv(tmp_path / "p.csv")
    np.testing.assert_allclose(written["p_anomalous"], expected, rtol=1e-15)
    assert set(written["predicted_label"]) <= {"regular", "anomalous"}
    # The planted region is predicted anomalous.
    hot = (rollers["v0_um_s"] > 160) & (rollers["m0_norm_Am2"] < 9e-12)
    assert (
        table.loc[hot.to_numpy(), "p_anomalous"].mean()
        > 10 * table.loc[~hot.to_numpy(), "p_anomalous"].mean()
    )


class Foreign:
    """A type the model loader must not trust."""

    def __init__(self) -> None:
        self.x = 1


def test_untrusted_or_damaged_model_files_are_refused(trained_dir, tmp_path):
    bundle = load_model(trained_dir / "model.skops")
    bundle["extra"] = Foreign()
    sio.dump(bundle, tmp_path / "evil.skops")
    with pytest.raises(ValueError, match="does not trust"):
        load_model(tmp_path / "evil.skops")
    (tmp_path / "junk.skops").write_bytes(b"not a zip file at all")
    with pytest.raises(ValueError, match="not a skops"):
        load_model(tmp_path / "junk.skops")
    sio.dump({"format": "something else"}, tmp_path / "other.skops")
    with pytest.raises(ValueError, match="not an mqr-discover"):
        load_model(tmp_path / "other.skops")
    with pytest.raises(ValueError, match="does not exist"):
        load_model(tmp_path / "missing.skops")


def test_prediction_warns_outside_the_training_domain(trained_dir, planted_dir, tmp_path):
    rollers = pd.read_parquet(planted_dir / "rollers.parquet").iloc[:5].copy()
    rollers["v0_um_s"] = 500.0
    rollers["field_mT"] = 6.0
    csv = tmp_path / "far.csv"
    rollers[
        ["frequency_hz", "m0_x_Am2", "m0_y_Am2", "m0_z_Am2", "v0_um_s", "psi_deg", "field_mT"]
    ].to_csv(csv, index=False)
    with pytest.warns(UserWarning) as record:
        predict_anomaly(trained_dir / "model.skops", csv)
    messages = [str(w.message) for w in record]
    assert any("v0_um_s outside the training range" in m for m in messages)
    assert any("ignores B0" in m for m in messages)


# --- the command line ---------------------------------------------------------------------------


def test_cli_trains_and_predicts(planted_dir, tmp_path, capsys):
    out = tmp_path / "cli"
    assert run("predict-anomaly", "--data", str(planted_dir), "--out", str(out)) == 0
    text = capsys.readouterr().out
    assert "ROC AUC" in text and "fig4.png" in text
    for name in ("model.skops", "metrics.json", "fig4.png", "paper_comparison.md"):
        assert (out / name).is_file(), name
    assert run("predict-anomaly", "--data", str(planted_dir), "--out", str(out)) == 2  # exists
    rollers = pd.read_parquet(planted_dir / "rollers.parquet").iloc[:20]
    csv = initial_conditions_csv(tmp_path / "ic.csv", rollers)
    capsys.readouterr()
    assert (
        run(
            "predict-anomaly", "--model", str(out / "model.skops"), "--initial-conditions", str(csv)
        )
        == 0
    )
    stdout = capsys.readouterr().out
    assert (
        stdout.splitlines()[0] == "roller_id,p_anomalous,predicted_label"
        and len(stdout.splitlines()) == 21
    )
    pred = tmp_path / "pred.csv"
    assert (
        run(
            "predict-anomaly",
            "--model",
            str(out / "model.skops"),
            "--initial-conditions",
            str(csv),
            "--out",
            str(pred),
        )
        == 0
    )
    assert len(pd.read_csv(pred)) == 20
    assert (
        run(
            "predict-anomaly",
            "--model",
            str(out / "model.skops"),
            "--initial-conditions",
            str(csv),
            "--out",
            str(pred),
        )
        == 2
    )


def test_cli_rejects_bad_input_without_partial_output(planted_dir, trained_dir, tmp_path, capsys):
    model = str(trained_dir / "model.skops")
    rollers = pd.read_parquet(planted_dir / "rollers.parquet").iloc[:10]
    good = initial_conditions_csv(tmp_path / "good.csv", rollers)
    missing = tmp_path / "missing.csv"
    pd.read_csv(good).drop(columns=["v0_um_s"]).to_csv(missing, index=False)
    nan = tmp_path / "nan.csv"
    frame = pd.read_csv(good)
    frame.loc[3, "m0_z_Am2"] = np.nan
    frame.to_csv(nan, index=False)
    junk = tmp_path / "junk.skops"
    junk.write_bytes(b"PK\x03\x04 garbage")
    cases = [
        (["--model", model, "--initial-conditions", str(missing)], "v0_um_s"),
        (["--model", model, "--initial-conditions", str(nan)], "m0_z_Am2"),
        (["--model", str(junk), "--initial-conditions", str(good)], "skops"),
        (
            ["--model", str(tmp_path / "nope.skops"), "--initial-conditions", str(good)],
            "does not exist",
        ),
        (["--model", model], "initial-conditions"),
        (["--data", str(planted_dir), "--model", model], "either"),
    ]
    for k, (args, needle) in enumerate(cases):
        out = tmp_path / f"out{k}.csv"
        capsys.readouterr()
        assert run("predict-anomaly", *args, "--out", str(out)) == 2, args
        err = capsys.readouterr().err
        assert needle in err and len(err.strip().splitlines()) == 1, err
        assert not out.exists()
    # Training on a broken dataset leaves no output directory.
    broken = write_dataset(tmp_path / "broken", planted_rollers(300, 2).drop(columns=["psi_deg"]))
    assert run("predict-anomaly", "--data", str(broken), "--out", str(tmp_path / "t1")) == 2
    few = planted_rollers(300, 2).assign(label="regular", mean_turning_deg=-1.0)
    few = write_dataset(tmp_path / "few", few)
    assert run("predict-anomaly", "--data", str(few), "--out", str(tmp_path / "t2")) == 2
    assert "at least" in capsys.readouterr().err
    assert not (tmp_path / "t1").exists() and not (tmp_path / "t2").exists()
    assert not list(tmp_path.glob(".t*partial"))


def test_comparison_sets_other_models_beside_this_one(planted_dir, tmp_path):
    other = planted_rollers(3000, 5)
    other["label"] = np.where(np.arange(3000) < 300, "anomalous", "regular")  # 10 % anomalous
    other["mean_turning_deg"] = np.where(other["label"] == "anomalous", 0.3, -1.0)
    data = write_dataset(tmp_path / "other", other)
    fit = train_anomaly_model(planted_dir, seed=3, settings=FAST, compare_with=[data])
    assert str(data) in fit.inputs
    assert fit.to_dict()["paper_comparison"] == [e for c in fit.comparisons for e in c.to_list()]
    fit.save(tmp_path / "out")
    text = (tmp_path / "out" / "paper_comparison.md").read_text()
    section = text[text.index("## The simulation of each model beside the paper") :]
    assert "(data)" in section and "(other)" in section
    # The other campaign's own numbers, computed: 300 of 3,000 anomalous.
    assert "300 of 3,000" in section
    entries = json.loads((tmp_path / "out" / "paper_comparison.json").read_text())
    models = list(dict.fromkeys(e["model"] for e in entries))
    assert len(models) == 2 and models[1].endswith("(other)")
    (overall,) = [e for e in entries if e["model"] == models[1] and e["statement"] == "overall"]
    assert overall["numbers"]["n_anomalous"] == 300 and overall["classifier"] is None
    # 10 % against the paper's 3.2 %: beyond sampling noise and beyond a quarter
    assert overall["status"] == "differs"


def test_cli_defaults_are_the_settings_defaults():
    from mqr_discover.cli._anomaly import predict_anomaly as command

    defaults = {p.name: p.default for p in command.params}
    assert defaults["features"] == AnomalySettings().features
    # the estimator's defaults are the settings' too (one source)
    params = AnomalyForest().get_params()
    assert {k: params[k] for k in AnomalySettings().forest_parameters()} == (
        AnomalySettings().forest_parameters()
    )


def test_a_frequency_with_a_single_anomalous_roller_trains(tmp_path):
    """The one anomalous roller of a frequency is a stratum of one: it joins another stratum of
    its label instead of failing the stratified split."""
    rollers = planted_rollers(3000, 6)
    f, label = rollers["frequency_hz"].to_numpy(), rollers["label"].to_numpy().copy()
    lone = np.flatnonzero((f == 0.46) & (label == "anomalous"))
    label[lone[1:]] = "regular"
    rollers = rollers.assign(
        label=label,
        mean_turning_deg=np.where(
            label == "anomalous", 0.3, np.where(label == "straight", 0.0, -1.0)
        ),
    )
    fit = train_anomaly_model(write_dataset(tmp_path / "d", rollers), seed=0, settings=FAST)
    assert fit.metrics["n_train_anomalous"] + fit.metrics["n_test_anomalous"] == int(
        (label == "anomalous").sum()
    )
