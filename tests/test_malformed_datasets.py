"""Tampered datasets and inputs inside ``--out``: a dataset is used only when it agrees with its
own manifest, and no command replaces a file it reads.

Each case is refused with one line (exit 2), nothing is written, and nothing the user made is
touched (``malformed.snapshot``).
"""

from __future__ import annotations

import json
import os
import re
import shutil
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import forbidden_kernels
from helpers import run_cli as run
from malformed import assert_one_line_error, not_a_regular_file, snapshot, without_digests

from mqr_discover import load_dataset, read_parameters

GENERATE = [
    "generate",
    "--preset",
    "quick",
    "--n-per-frequency",
    "40",
    "--duration",
    "1",
    "--keep-trajectories",
    "1",
    "--quiet",
]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("ds") / "d"
    assert run(*GENERATE, "--seed", "3", "--out", str(out)) == 0
    return out


def _tampered(
    dataset: Path, tmp_path: Path, change: Callable[[pd.DataFrame], pd.DataFrame]
) -> Path:
    copy = tmp_path / "tampered"
    shutil.copytree(dataset, copy)
    rollers = pd.read_parquet(copy / "rollers.parquet")
    change(rollers).to_parquet(copy / "rollers.parquet", index=False)
    return without_digests(copy)  # else the digest refuses any change first


def _first_anomalous_or_regular(r: pd.DataFrame, label: str) -> int:
    return int(np.flatnonzero(r["label"].astype(str).to_numpy() == label)[0])


TAMPERS: dict[str, tuple[Callable[[pd.DataFrame], pd.DataFrame], str]] = {
    "10 extra rows": (
        lambda r: pd.concat(
            [r, r.iloc[:10].assign(roller_id=r["roller_id"].max() + 1 + np.arange(10))]
        ),
        "rows but the manifest says",
    ),
    "10 fewer rows": (lambda r: r.iloc[10:], "rows but the manifest says"),
    "no rows": (lambda r: r.iloc[:0], "rows but the manifest says"),
    "a duplicated roller_id": (
        lambda r: r.assign(roller_id=np.r_[r["roller_id"].iloc[1], r["roller_id"].iloc[1:]]),
        "appears more than once",
    ),
    "a frequency outside the design": (
        lambda r: r.assign(frequency_hz=np.r_[0.7, r["frequency_hz"].iloc[1:]]),
        "a frequency outside the manifest's design",
    ),
    "v0 stored as text": (lambda r: r.assign(v0_um_s=r["v0_um_s"].astype(str)), "must be numbers"),
    "a NaN turning angle": (
        lambda r: r.assign(mean_turning_deg=np.r_[np.nan, r["mean_turning_deg"].iloc[1:]]),
        "non-finite",
    ),
    "an infinite turning angle": (
        lambda r: r.assign(mean_turning_deg=np.r_[np.inf, r["mean_turning_deg"].iloc[1:]]),
        "non-finite",
    ),
    "a label that does not follow from the angle": (
        lambda r: (
            r.assign(label=np.where(np.arange(len(r)) == 0, "anomalous", r["label"].astype(str)))
            if r["label"].astype(str).iloc[0] != "anomalous"
            else r.assign(label=np.where(np.arange(len(r)) == 0, "regular", r["label"].astype(str)))
        ),
        "does not follow from mean_turning_deg",
    ),
    "a moment norm that is not |m0|": (
        lambda r: r.assign(m0_norm_Am2=r["m0_norm_Am2"] * np.r_[2.0, np.ones(len(r) - 1)]),
        "m0_norm_Am2 is not |m0|",
    ),
    "a speed outside the design": (
        lambda r: r.assign(v0_um_s=np.r_[-50.0, r["v0_um_s"].iloc[1:]]),
        "outside the manifest's design",
    ),
    "a missing roller_id (nullable integers)": (
        lambda r: r.assign(roller_id=pd.array([None, *r["roller_id"].iloc[1:]], dtype="Int64")),
        "roller_id is missing",
    ),
    "a missing label": (
        lambda r: r.assign(label=pd.Series([None] * len(r), dtype=object)),
        "label is missing",
    ),
    "a direction outside the design": (
        lambda r: r.assign(psi_deg=np.r_[1e300, r["psi_deg"].iloc[1:]]),
        "psi_deg",
    ),
    "a moment component beyond float64's square": (  # overflowed with a warning line
        lambda r: r.assign(m0_x_Am2=np.r_[1e300, r["m0_x_Am2"].iloc[1:]]),
        "m0_norm_Am2 is not |m0|",
    ),
    "a negative mean speed": (
        lambda r: r.assign(mean_speed_um_s=-r["mean_speed_um_s"]),
        "mean_speed_um_s is negative",
    ),
    "labels and counts moved together": (
        lambda r: r.assign(
            mean_turning_deg=np.r_[-r["mean_turning_deg"].iloc[0], r["mean_turning_deg"].iloc[1:]],
            label=np.concatenate(
                [
                    [{"regular": "anomalous", "anomalous": "regular"}.get(str(r["label"].iloc[0]))],
                    r["label"].astype(str).iloc[1:],
                ]
            ),
        ),
        "the manifest says",
    ),
}


@pytest.mark.parametrize("case", sorted(TAMPERS))
def test_tampered_rollers_are_refused_by_every_reader(dataset, tmp_path, capsys, case):
    change, expected = TAMPERS[case]
    bad = _tampered(dataset, tmp_path, change)
    before = snapshot(tmp_path)
    commands = [
        ["relabel", "--data", str(bad), "--label-threshold-deg", "0.05"],
        ["predict-anomaly", "--data", str(bad)],
        ["explain", "--data", str(bad)],
        ["fit-sindy", "--data", str(bad)],  # one reader for every stage
    ]
    for command in commands:
        capsys.readouterr()
        assert run(*command, "--out", str(tmp_path / "out")) == 2, command
        assert_one_line_error(capsys.readouterr().err, expected, "rollers.parquet")
        assert snapshot(tmp_path) == before
    with pytest.raises(ValueError, match=expected):
        load_dataset(bad)


def test_the_untampered_dataset_loads_and_relabels_consistently(dataset, tmp_path):
    assert (
        run(
            "relabel",
            "--data",
            str(dataset),
            "--label-threshold-deg",
            "0.05",
            "--out",
            str(tmp_path / "r"),
        )
        == 0
    )
    again = load_dataset(tmp_path / "r")  # relabel's output passes the same checks
    assert again.manifest.n_rollers == len(again.rollers) == len(load_dataset(dataset).rollers)


def test_tampered_trajectories_and_manifest_are_refused(dataset, tmp_path, capsys):
    copy = tmp_path / "t"
    shutil.copytree(dataset, copy)
    traj = pd.read_parquet(copy / "trajectories.parquet")
    traj.assign(roller_id=traj["roller_id"] + 10**6).to_parquet(copy / "trajectories.parquet")
    without_digests(copy)
    with pytest.raises(ValueError, match="has a trajectory but no row"):
        load_dataset(copy)
    manifest = json.loads((dataset / "manifest.json").read_text())
    for key, value, expected in (
        ("n_rollers", "120", "'n_rollers' must be an integer"),
        ("schema_version", 99, "schema_version 99 is not supported"),
        ("counts", {}, "'counts' must give an integer"),
        ("frequencies_hz", manifest["frequencies_hz"][:-1], "'frequencies_hz' lists"),
        ("fields_mT", [*manifest["fields_mT"], 6.0], "'fields_mT' lists"),
        ("counts_per_frequency", [1, 2], "'counts_per_frequency' must be a list of blocks"),
    ):
        shutil.copytree(dataset, copy, dirs_exist_ok=True)
        (copy / "manifest.json").write_text(json.dumps({**manifest, key: value}))
        assert (
            run(
                "relabel",
                "--data",
                str(copy),
                "--label-threshold-deg",
                "0.1",
                "--out",
                str(tmp_path / "o"),
            )
            == 2
        )
        assert_one_line_error(capsys.readouterr().err, expected)
    (copy / "manifest.json").write_text("[" * 5000 + "]" * 5000)
    assert (
        run(
            "relabel",
            "--data",
            str(copy),
            "--label-threshold-deg",
            "0.1",
            "--out",
            str(tmp_path / "o"),
        )
        == 2
    )
    assert_one_line_error(capsys.readouterr().err, "nested more than")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('{"parameters": ' + "[" * 3000 + "]" * 3000 + "}", "nested more than"),
        ('{"parameters": {"mu_r": ' + "9" * 401 + "}}", "an integer of 401 digits"),
        ('{"parameters": {"mu_r": ' + "7" * 5001 + "}}", "an integer of 5001 digits"),
        ('{"parameters": {"mu_r": NaN}}', "NaN is not a number JSON allows"),
        ('{"parameters": {"mu_r": Infinity}}', "Infinity is not a number JSON allows"),
        ('{"parameters": {"mu_r": 5e-324}}', "smallest normal float"),
        ('{"parameters": {"mu_t": 1e-320}}', "smallest normal float"),
        ('{"parameters": {"mu_r": 1e400}}', "must be a positive finite number"),
        ('{"parameters": {"mu_r": true}}', "must be numbers"),
        ('{"parameters": {"mu": 1e13}}', "unknown parameter(s) mu"),
        ("[]", "has no 'parameters' object"),
        ("\xff\xfe", "is not UTF-8 text"),
        ('{"parameters": {', "is not valid JSON"),
    ],
)
def test_hostile_parameter_files_are_one_line(tmp_path, capsys, no_simulation, text, expected):
    path = tmp_path / "p.json"
    path.write_bytes(text.encode("latin-1") if text.startswith("\xff") else text.encode())
    before = snapshot(tmp_path)
    assert run(*GENERATE, "--parameters", str(path), "--out", str(tmp_path / "o")) == 2
    assert_one_line_error(capsys.readouterr().err, expected)
    assert snapshot(tmp_path) == before
    with pytest.raises(ValueError, match=re.escape(expected)):
        read_parameters(path)


#: A complete parameter file's parameters (SI).
FULL = {"radius_m": 10.8e-6, "field_T": None, "mu_r": 4e13, "mu_perp": 5e13, "mu_t": 5e13}


@pytest.mark.parametrize(
    ("parameters", "expected"),
    [
        ({k: v for k, v in FULL.items() if k != "mu_perp"}, "'parameters' lacks mu_perp"),
        ({}, "'parameters' lacks radius_m, mu_r, mu_perp, mu_t"),
        ({"mu_r": 4e13}, "'parameters' lacks radius_m, mu_perp, mu_t"),
        ({**FULL, "field_T": 11.2}, "field_T 11.2 T is outside 0.0001 to 0.1 T: typed in mT?"),
        ({**FULL, "field_T": 112.0}, "field_T 112 T is outside 0.0001 to 0.1 T: typed in gauss?"),
        ({**FULL, "field_T": 5.0}, "field_T 5 T is outside 0.0001 to 0.1 T"),
        ({**FULL, "radius_m": 10.8}, "radius_m 10.8 m is outside 1e-07 to 0.0001 m: typed in um?"),
        (
            {**FULL, "radius_m": 0.0108},
            "radius_m 0.0108 m is outside 1e-07 to 0.0001 m: typed in mm?",
        ),
    ],
)
def test_incomplete_or_implausible_parameter_files_are_one_line(
    tmp_path, capsys, no_simulation, parameters, expected
):
    """A missing mobility was silently the default; a field in mT or gauss, a radius in um,
    was simulated as given."""
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"parameters": parameters}))
    before = snapshot(tmp_path)
    assert run(*GENERATE, "--parameters", str(path), "--out", str(tmp_path / "o")) == 2
    assert_one_line_error(capsys.readouterr().err, expected, str(path))
    assert snapshot(tmp_path) == before
    with pytest.raises(ValueError, match=re.escape(expected)):
        read_parameters(path)
    assert read_parameters(_written(tmp_path / "full.json", FULL)).mu_r == 4e13  # the control


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("10.8e-6", "typed in m? (1.08e-05 m is 10.8 um)"),
        ("10800", "typed in nm? (10800 nm is 10.8 um)"),
        ("1e6", "1e+06 um is outside the 0.1 to 100 um"),
    ],
)
def test_a_radius_in_another_unit_is_refused_naming_it(
    tmp_path, capsys, no_simulation, value, expected
):
    target = tmp_path / "t.csv"
    target.write_text("statistic,frequencies_hz,count,n_rollers\nanomalous,1.5,10,1000\n")
    for args in ([*GENERATE], ["calibrate", "--target", str(target), "--quiet"]):
        capsys.readouterr()
        assert run(*args, "--radius-um", value, "--out", str(tmp_path / "o")) == 2, args
        assert_one_line_error(capsys.readouterr().err, "--radius-um", expected)
    assert not (tmp_path / "o").exists()


def _written(path: Path, parameters: dict) -> Path:
    path.write_text(json.dumps({"parameters": parameters}))
    return path


@pytest.mark.parametrize("kind", ["fifo", "device", "directory"])
def test_inputs_that_are_not_regular_files_are_refused_at_once(
    tmp_path, capsys, no_simulation, kind
):
    path, expected = not_a_regular_file(kind, tmp_path / "input.json")
    for args in (
        [*GENERATE, "--parameters", str(path)],
        ["generate", "--initial-conditions", str(path), "--quiet"],
        ["calibrate", "--target", str(path), "--quiet"],
    ):
        capsys.readouterr()
        assert run(*args, "--out", str(tmp_path / "o")) == 2, args
        assert_one_line_error(capsys.readouterr().err, expected)
    assert not (tmp_path / "o").exists()


def test_an_input_inside_out_is_never_replaced(dataset, tmp_path, capsys, no_simulation):
    out = tmp_path / "D"
    shutil.copytree(dataset, out)
    (out / "calibration.json").write_text(json.dumps({"parameters": FULL}))
    pd.read_parquet(out / "rollers.parquet").head(3).to_csv(out / "ic.csv", index=False)
    (out / "t.csv").write_text("statistic,frequencies_hz,count,n_rollers\nanomalous,1.5,10,1000\n")
    before = snapshot(out)
    for args in (
        [*GENERATE, "--parameters", str(out / "calibration.json")],
        [*GENERATE, "--parameters", str(out / "manifest.json")],
        ["generate", "--initial-conditions", str(out / "ic.csv"), "--quiet"],
        ["calibrate", "--target", str(out / "t.csv"), "--quiet"],
        ["relabel", "--data", str(out), "--label-threshold-deg", "0.1"],
    ):
        capsys.readouterr()
        assert run(*args, "--out", str(out), "--force") == 2, args
        assert_one_line_error(capsys.readouterr().err, "would replace this command's input")
        assert snapshot(out) == before
    # Through a symbolic link to it, too.
    link = tmp_path / "link"
    link.symlink_to(out)
    assert (
        run(*GENERATE, "--parameters", str(out / "calibration.json"), "--out", str(link), "--force")
        == 2
    )
    assert_one_line_error(capsys.readouterr().err, "would replace")
    assert snapshot(out) == before


def test_non_utf8_output_path_is_refused(tmp_path, capsys, no_simulation):
    name = os.fsdecode(os.fsencode(str(tmp_path)) + b"/out\xff")
    assert run(*GENERATE, "--out", name) == 2
    assert_one_line_error(capsys.readouterr().err, "not valid UTF-8")
    assert list(tmp_path.iterdir()) == []


def test_explain_says_when_nothing_is_left_to_explain(dataset, tmp_path, capsys):
    """All rollers straight (a huge label threshold) was an IndexError."""
    straight = tmp_path / "straight"
    assert (
        run(
            "relabel",
            "--data",
            str(dataset),
            "--label-threshold-deg",
            "1e6",
            "--out",
            str(straight),
        )
        == 0
    )
    capsys.readouterr()
    before = snapshot(tmp_path)
    assert run("explain", "--data", str(straight), "--out", str(tmp_path / "out")) == 2
    assert_one_line_error(capsys.readouterr().err, "no regular or anomalous rollers")
    assert snapshot(tmp_path) == before


def _with_manifest(dataset: Path, tmp_path: Path, change: Callable[[dict], None]) -> Path:
    copy = tmp_path / "m"
    shutil.copytree(dataset, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    change(manifest)
    (copy / "manifest.json").write_text(json.dumps(manifest))
    return copy


MANIFEST_CASES: dict[str, tuple[Callable[[dict], None], str]] = {
    "mu_perp deleted": (lambda m: m["parameters"].pop("mu_perp"), "'parameters' lacks mu_perp"),
    "no parameters at all": (lambda m: m.update(parameters={}), "lacks radius_m, mu_r, mu_perp"),
    "one mobility null": (
        lambda m: m["parameters"].update(mu_t=None),
        "state all three mobilities or none",
    ),
    "a null radius": (lambda m: m["parameters"].update(radius_m=None), "radius_m is null"),
    "a radius typed in um": (
        lambda m: m["parameters"].update(radius_m=10.8),
        "radius_m 10.8 m is outside 1e-07 to 0.0001 m: typed in um?",
    ),
    "a field typed in mT": (
        lambda m: m["parameters"].update(field_T=11.2),
        "field_T 11.2 T is outside 0.0001 to 0.1 T: typed in mT?",
    ),
    "no label threshold": (lambda m: m.pop("label_threshold_deg"), "'label_threshold_deg'"),
    "counts that contradict the table": (
        lambda m: m.update(counts={**m["counts"], "regular": m["counts"]["regular"] + 1}),
        "the manifest's counts say",
    ),
}


@pytest.mark.parametrize("case", sorted(MANIFEST_CASES))
def test_manifests_missing_what_they_must_state_are_refused_by_every_reader(
    dataset, tmp_path, capsys, case
):
    change, expected = MANIFEST_CASES[case]
    bad = _with_manifest(dataset, tmp_path, lambda m: (m.pop("files"), change(m)))
    before = snapshot(tmp_path)
    for command in (
        ["relabel", "--data", str(bad), "--label-threshold-deg", "0.05"],
        ["predict-anomaly", "--data", str(bad)],
        ["explain", "--data", str(bad)],
        ["fit-sindy", "--data", str(bad)],
    ):
        capsys.readouterr()
        assert run(*command, "--out", str(tmp_path / "out")) == 2, command
        assert_one_line_error(capsys.readouterr().err, expected)
        assert snapshot(tmp_path) == before
    with pytest.raises(ValueError, match=re.escape(expected)):
        load_dataset(bad)


def test_the_summaries_a_manifest_leaves_out_are_computed_from_the_tables(dataset, tmp_path):
    from mqr_discover._dataset._read import SUMMARY_KEYS

    full = load_dataset(dataset)
    minimal = _with_manifest(
        dataset,
        tmp_path,
        lambda m: [m.pop(k, None) for k in (*SUMMARY_KEYS, "files", "scheme", "dt_s")],
    )
    ds = load_dataset(minimal)
    assert ds.manifest.counts == full.manifest.counts
    assert ds.manifest.counts_per_frequency == full.manifest.counts_per_frequency
    assert ds.manifest.n_rollers == full.manifest.n_rollers
    assert ds.manifest.n_trajectories == full.manifest.n_trajectories
    assert ds.manifest.trajectory_interval_s == pytest.approx(full.manifest.trajectory_interval_s)
    assert ds.settings.scheme == "rk4" and ds.settings.dt == 5e-3


def test_null_mobilities_are_read_by_fit_sindy_only(dataset, tmp_path, capsys):
    unknown = _with_manifest(
        dataset,
        tmp_path,
        lambda m: m["parameters"].update(dict.fromkeys(["mu_r", "mu_perp", "mu_t"])),
    )
    for command in (
        ["predict-anomaly", "--data", str(unknown)],
        ["explain", "--data", str(unknown)],
    ):
        capsys.readouterr()
        assert run(*command, "--out", str(tmp_path / "out")) == 2, command
        assert_one_line_error(capsys.readouterr().err, "are null (unknown)", "fit-sindy")
    assert not (tmp_path / "out").exists()
    ds = load_dataset(unknown, need_mobilities=False)
    assert not ds.manifest.mobilities_stated
    assert ds.to_dict()["parameters"]["mu_r"] is None  # written back as unknown


def test_generate_refuses_a_field_in_gauss_and_warns_of_one_in_tesla(tmp_path, capsys):
    """--field-mT 112 (gauss typed) failed on the time step, --field-mT 0.0112 (T typed) was
    simulated without a word."""
    common = ["generate", "--preset", "quick", "--n-per-frequency", "5", "--duration", "0.1"]
    with forbidden_kernels():
        assert run(*common, "--field-mT", "112", "--out", str(tmp_path / "g")) == 2
    assert_one_line_error(
        capsys.readouterr().err,
        "--field-mT",
        "112 mT is outside the 0.1 to "
        "100 mT of these experiments: typed in gauss? (112 G is 11.2 mT)",
    )
    assert not (tmp_path / "g").exists()
    for quiet in ([], ["--quiet"]):
        out = tmp_path / f"d{len(quiet)}"
        assert run(*common, "--field-mT", "0.0112", *quiet, "--out", str(out)) == 0
        captured = capsys.readouterr()
        assert any(
            line.startswith("mqr-discover: warning: --field-mT 0.0112 mT is outside")
            and "typed in T? (0.0112 T is 11.2 mT)" in line
            for line in captured.err.splitlines()
        ), captured.err
        assert "warning" not in captured.out
