"""``mqr-discover generate`` in-process: the dataset files, bad input, reproducibility."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from reference_model import EXTRA_ROLLER_COLUMNS, ROLLER_COLUMNS
from reference_model import TRAJECTORY_FILE_COLUMNS as TRAJECTORY_COLUMNS

TINY = ["--preset", "quick", "--n-per-frequency", "30", "--duration", "2", "--quiet"]


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("gen") / "tiny"
    assert run("generate", *TINY, "--keep-trajectories", "2", "--out", str(out)) == 0
    return out


def test_generate_writes_the_file_contract(tiny_dataset, capsys):
    rollers = pd.read_parquet(tiny_dataset / "rollers.parquet")
    assert list(rollers.columns) == [*ROLLER_COLUMNS, *EXTRA_ROLLER_COLUMNS]
    assert rollers["roller_id"].dtype == np.int64 and len(rollers) == 90
    assert set(rollers["label"].astype(str)) <= {"regular", "anomalous", "straight"}
    traj = pd.read_parquet(tiny_dataset / "trajectories.parquet")
    assert list(traj.columns) == list(TRAJECTORY_COLUMNS)
    assert traj["roller_id"].nunique() == 6  # 2 per frequency
    manifest = json.loads((tiny_dataset / "manifest.json").read_text())
    for key in (
        "schema_version",
        "version",
        "parameters",
        "scheme",
        "dt_s",
        "sample_interval_s",
        "duration_s",
        "seed",
        "frequencies_hz",
        "n_per_frequency",
        "label_threshold_deg",
        "counts",
        "wall_time_s",
    ):
        assert key in manifest
    assert sum(manifest["counts"].values()) == 90
    assert (tiny_dataset / "trajectories.png").stat().st_size > 10_000


def _printed_table(out: str) -> pd.DataFrame:
    """The label table ``generate`` prints, parsed back (one row per frequency, then ``all``)."""
    lines = out.splitlines()
    head = next(i for i, line in enumerate(lines) if line.split()[:2] == ["f", "[Hz]"])
    rows = []
    for line in lines[head + 1 :]:
        cells = line.split()
        if len(cells) != 6:
            break
        rows.append(cells)
    table = pd.DataFrame(rows, columns=["f", "regular", "anomalous", "straight", "total", "pct"])
    return table.astype({k: int for k in ("regular", "anomalous", "straight", "total")})


def test_generate_prints_a_table_of_label_counts(tmp_path, capsys):
    out_dir = tmp_path / "d"
    assert run("generate", *TINY, "--out", str(out_dir)) == 0
    table = _printed_table(capsys.readouterr().out)
    # an independent recount from the files
    rollers = pd.read_parquet(out_dir / "rollers.parquet")
    rollers["label"] = rollers["label"].astype(str)
    recount = pd.crosstab(rollers["frequency_hz"], rollers["label"]).reindex(
        columns=["regular", "anomalous", "straight"], fill_value=0
    )
    per_f = table[table["f"] != "all"]
    assert [float(f) for f in per_f["f"]] == pytest.approx(recount.index.tolist(), abs=5e-3)
    for name in ("regular", "anomalous", "straight"):
        assert per_f[name].tolist() == recount[name].tolist()
    assert per_f["total"].tolist() == rollers.groupby("frequency_hz").size().tolist()
    expected_pct = 100 * recount["anomalous"] / recount.sum(axis=1)
    assert [float(p) for p in per_f["pct"]] == pytest.approx(expected_pct.tolist(), abs=5e-3)
    manifest = json.loads((out_dir / "manifest.json").read_text())
    total = table[table["f"] == "all"].iloc[0]
    for name in ("regular", "anomalous", "straight"):
        assert total[name] == manifest["counts"][name] == int((rollers["label"] == name).sum())
    assert total["total"] == len(rollers) == 90


def test_the_same_seed_gives_the_same_rollers_whatever_the_threads(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert run("generate", *TINY, "--seed", "4", "--threads", "1", "--out", str(a)) == 0
    assert run("generate", *TINY, "--seed", "4", "--threads", "2", "--out", str(b)) == 0
    assert pd.read_parquet(a / "rollers.parquet").equals(pd.read_parquet(b / "rollers.parquet"))


def test_initial_conditions_reproduce_the_rollers_exactly(tiny_dataset, tmp_path):
    again = tmp_path / "again"
    src = tiny_dataset / "rollers.parquet"
    code = run(
        "generate",
        "--initial-conditions",
        str(src),
        "--duration",
        "2",
        "--quiet",
        "--keep-trajectories",
        "0",
        "--out",
        str(again),
    )
    assert code == 0
    assert pd.read_parquet(again / "rollers.parquet").equals(pd.read_parquet(src))


def test_initial_conditions_from_csv_keep_ids(tmp_path):
    csv = tmp_path / "ic.csv"
    pd.DataFrame(
        {
            "roller_id": [17, 4],
            "frequency_hz": [1.5, 0.2],
            "m0_x_Am2": [1e-11, 0.0],
            "m0_y_Am2": [0.0, 2e-12],
            "m0_z_Am2": [5e-12, 1e-11],
            "v0_um_s": [120.0, 40.0],
            "psi_deg": [10.0, 200.0],
            "field_mT": [11.2, 6.0],
        }
    ).to_csv(csv, index=False)
    assert (
        run("generate", "--initial-conditions", str(csv), "--quiet", "--out", str(tmp_path / "o"))
        == 0
    )
    rollers = pd.read_parquet(tmp_path / "o" / "rollers.parquet")
    assert rollers["roller_id"].tolist() == [17, 4]
    assert rollers["field_mT"].tolist() == [11.2, 6.0]


def _bad_ic(tmp_path: Path, **change) -> Path:
    df = pd.DataFrame(
        {
            "frequency_hz": [1.5],
            "m0_x_Am2": [1e-11],
            "m0_y_Am2": [0.0],
            "m0_z_Am2": [5e-12],
            "v0_um_s": [120.0],
            "psi_deg": [10.0],
        }
    )
    for k, v in change.items():
        if v is None:
            df = df.drop(columns=k)
        else:
            df[k] = v
    path = tmp_path / "bad.csv"
    df.to_csv(path, index=False)
    return path


@pytest.mark.parametrize(
    "args",
    [
        ["--frequencies", "0.2,abc"],
        ["--dt", "0.003"],  # not a divisor of the 10 ms label interval
        ["--n-per-frequency", "0"],
        ["--scheme", "euler"],
        ["--frequencies", "-1"],
        ["--no-such-option"],
    ],
)
def test_bad_options_fail_with_one_line_and_no_output(args, tmp_path, capsys):
    out = tmp_path / "never"
    assert run("generate", *TINY, *args, "--out", str(out)) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("mqr-discover: error:")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []  # no staging directory left behind either


@pytest.mark.parametrize(
    ("change", "message"),
    [({"psi_deg": None}, "psi_deg"), ({"v0_um_s": float("nan")}, "v0_um_s")],
)
def test_bad_initial_conditions_are_rejected(change, message, tmp_path, capsys):
    ic = _bad_ic(tmp_path, **change)
    out = tmp_path / "never"
    assert run("generate", "--initial-conditions", str(ic), "--quiet", "--out", str(out)) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_existing_output_is_kept_without_force(tiny_dataset, capsys):
    before = (tiny_dataset / "manifest.json").read_text()
    assert run("generate", *TINY, "--out", str(tiny_dataset)) == 2
    assert "--force" in capsys.readouterr().err
    assert (tiny_dataset / "manifest.json").read_text() == before


def test_force_replaces_the_output(tmp_path):
    out = tmp_path / "d"
    assert run("generate", *TINY, "--seed", "1", "--out", str(out)) == 0
    assert run("generate", *TINY, "--seed", "2", "--force", "--out", str(out)) == 0
    assert json.loads((out / "manifest.json").read_text())["seed"] == 2
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_help_states_units(capsys):
    assert run("generate", "--help") == 0
    text = capsys.readouterr().out
    assert "[Hz]" in text and "[s]" in text and "[mT]" in text


def test_batches_do_not_change_the_dataset(tmp_path, monkeypatch):
    import mqr_discover.campaign._run as gen

    whole, batched = tmp_path / "whole", tmp_path / "batched"
    assert run("generate", *TINY, "--keep-trajectories", "2", "--out", str(whole)) == 0
    monkeypatch.setattr(gen, "BATCH_ROLLERS", 40)  # one frequency block per batch
    assert run("generate", *TINY, "--keep-trajectories", "2", "--out", str(batched)) == 0
    for name in ("rollers.parquet", "trajectories.parquet"):
        assert pd.read_parquet(whole / name).equals(pd.read_parquet(batched / name))
    counts = [json.loads((d / "manifest.json").read_text())["counts"] for d in (whole, batched)]
    assert counts[0] == counts[1]
