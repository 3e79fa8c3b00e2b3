"""A dataset made by another simulator (``examples/foreign_dataset.py``: scipy's
``solve_ivp``, the minimal manifest of docs/file-format.md) runs through ``fit-sindy``,
``predict-anomaly`` and ``explain``, and agrees with this package's simulator."""

from __future__ import annotations

import functools
import json
import runpy
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner
from helpers import run_cli

import mqr_discover.anomaly
from mqr_discover import load_dataset
from mqr_discover.cli import cli

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "foreign_dataset.py"


@pytest.fixture(scope="module")
def foreign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    write = runpy.run_path(str(SCRIPT))["write"]
    return write(tmp_path_factory.mktemp("foreign") / "data", n_per_block=40, seed=0)  # type: ignore[no-any-return]


def _invoke(*args: str) -> str:
    result = CliRunner().invoke(cli, list(args), obj=list(args))
    assert result.exit_code == 0, (result.output, result.exception)
    return result.output


def test_the_minimal_manifest_is_all_the_script_writes(foreign):
    manifest = json.loads((foreign / "manifest.json").read_text())
    assert set(manifest) == {
        "schema_version",
        "parameters",
        "sample_interval_s",
        "duration_s",
        "label_threshold_deg",
    }
    ds = load_dataset(foreign)  # the summaries computed from the tables
    assert ds.manifest.n_rollers == len(ds.rollers) == 240
    assert ds.manifest.n_trajectories == 12
    assert ds.manifest.counts["anomalous"] >= 20


def test_the_foreign_dataset_runs_through_fit_sindy_predict_anomaly_and_explain(
    foreign, tmp_path, monkeypatch
):
    fast = functools.partial(
        mqr_discover.anomaly.AnomalySettings,
        n_estimators=40,
        pd_rows=300,
        pd_grid=9,
        pd_grid_2d=5,
        permutation_repeats=3,
    )
    monkeypatch.setattr(mqr_discover.anomaly, "AnomalySettings", fast)
    out = _invoke("fit-sindy", "--data", str(foreign), "--out", str(tmp_path / "sindy"))
    assert "truth" in out and (tmp_path / "sindy" / "sindy.json").is_file()
    report = json.loads((tmp_path / "sindy" / "sindy.json").read_text())
    assert report["truth_check"]["consistent"]  # the stated mobilities fit the data
    _invoke("predict-anomaly", "--data", str(foreign), "--out", str(tmp_path / "rf"))
    assert (tmp_path / "rf" / "model.skops").is_file()
    _invoke(
        "explain",
        "--data",
        str(foreign),
        "--train-field-mT",
        "6",
        "--n-boot",
        "50",
        "--out",
        str(tmp_path / "explain"),
    )
    assert (tmp_path / "explain" / "explain.json").is_file()


def test_the_foreign_labels_are_those_of_this_simulator(foreign, tmp_path):
    out = tmp_path / "again"
    assert (
        run_cli(
            "generate",
            "--initial-conditions",
            str(foreign / "rollers.parquet"),
            "--mobility",
            "2e13",
            "--duration",
            "2",
            "--quiet",
            "--out",
            str(out),
        )
        == 0
    )
    theirs = pd.read_parquet(foreign / "rollers.parquet")
    ours = pd.read_parquet(out / "rollers.parquet")
    assert (theirs["label"].astype(str).to_numpy() == ours["label"].astype(str).to_numpy()).all()
    assert (theirs["mean_turning_deg"] - ours["mean_turning_deg"]).abs().max() < 1e-3
