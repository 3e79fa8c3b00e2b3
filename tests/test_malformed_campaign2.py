"""The second attacker's pass over the whole command line (the malformed-input corpus): each
break it found, tried as found and in a variant. A refused input is one line, exit code 2,
nothing written and no other file touched; an accepted one gives the right answer."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import forbidden_kernels
from helpers import run_cli as run
from malformed import assert_one_line_error, snapshot

from mqr_discover import read_initial_conditions

QUICK = [
    "generate",
    "--preset",
    "quick",
    "--n-per-frequency",
    "4",
    "--duration",
    "0.1",
    "--quiet",
    "--keep-trajectories",
    "0",
]
IC = ["generate", "--duration", "0.1", "--quiet", "--keep-trajectories", "0"]
COLUMNS = "frequency_hz,m0_x_Am2,m0_y_Am2,m0_z_Am2,v0_um_s,psi_deg"


def refused(tmp_path: Path, capsys, *args: str, expected: tuple[str, ...] = ()) -> str:
    """``mqr-discover ARGS`` exits 2 before any simulation with one error line, writing
    nothing and touching nothing in ``tmp_path``."""
    before = snapshot(tmp_path)
    capsys.readouterr()
    with forbidden_kernels():
        assert run(*args, "--out", str(tmp_path / "never")) == 2
    line = assert_one_line_error(capsys.readouterr().err, *expected)
    assert snapshot(tmp_path) == before
    return line


def _write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


# --- steps so small that the ratio overflows ---------------------------------------------------


@pytest.mark.parametrize("dt", ["5e-324", "1e-310"])
def test_a_subnormal_step_is_refused_as_too_small(dt, tmp_path, capsys):
    refused(tmp_path, capsys, *QUICK, "--dt", dt, expected=("dt", "too small"))


# --- table cells: integers beyond float64, dates, ragged rows, repeated names --------------------


@pytest.mark.parametrize("column", ["roller_id", "v0_um_s"])
def test_an_integer_of_400_digits_in_a_table_is_one_line(column, tmp_path, capsys):
    row = {
        "frequency_hz": "1.5",
        "m0_x_Am2": "1e-12",
        "m0_y_Am2": "0",
        "m0_z_Am2": "0",
        "v0_um_s": "100",
        "psi_deg": "0",
        "roller_id": "1",
    }
    row[column] = "9" * 400
    path = _write(tmp_path, "ic.csv", ",".join(row) + "\n" + ",".join(row.values()) + "\n")
    line = refused(tmp_path, capsys, *IC, "--initial-conditions", path, expected=(column,))
    assert len(line) < 400  # the value is cut, not printed whole


@pytest.mark.parametrize("column", ["v0_um_s", "psi_deg"])
def test_dates_are_not_numbers(column, tmp_path, capsys):
    table = read_initial_conditions_frame().assign(**{column: pd.Timestamp("2020-01-01")})
    table.to_parquet(tmp_path / "ic.parquet")
    refused(
        tmp_path,
        capsys,
        *IC,
        "--initial-conditions",
        str(tmp_path / "ic.parquet"),
        expected=(column, "dates"),
    )


def read_initial_conditions_frame() -> pd.DataFrame:
    root = Path(__file__).resolve().parents[1]
    return pd.read_csv(root / "data" / "example_initial_conditions.csv")


@pytest.mark.parametrize("extra", [",9", ",9,10"])
def test_rows_longer_than_the_header_are_refused_not_shifted(extra, tmp_path, capsys):
    """pandas took the surplus as an index and shifted every value one column to the right."""
    rows = "".join(f"1.5,1e-12,0,0,{100 + k},{k}{extra}\n" for k in range(3))
    path = _write(tmp_path, "ic.csv", COLUMNS + "\n" + rows)
    refused(
        tmp_path,
        capsys,
        *IC,
        "--initial-conditions",
        path,
        expected=("more fields than its header",),
    )


@pytest.mark.parametrize("header", ["frequency_hz,frequency_hz", "psi_deg,psi_deg"])
def test_a_column_named_twice_is_refused(header, tmp_path, capsys):
    rest = [c for c in COLUMNS.split(",") if c not in header.split(",")]
    values = ",".join(["1.5", "2.0"] if "frequency" in header else ["0", "90"])
    row = ",".join({"frequency_hz": "1.5", "psi_deg": "0"}.get(c, "1e-12") for c in rest)
    path = _write(tmp_path, "ic.csv", f"{header},{','.join(rest)}\n{values},{row}\n")
    refused(
        tmp_path,
        capsys,
        *IC,
        "--initial-conditions",
        path,
        expected=("more than once", header.split(",")[0]),
    )


def test_a_table_with_fewer_fields_in_a_row_still_names_the_column(tmp_path, capsys):
    path = _write(tmp_path, "ic.csv", COLUMNS + "\n1.5,1e-12,0,0,100\n")
    refused(tmp_path, capsys, *IC, "--initial-conditions", path, expected=("psi_deg",))


@pytest.mark.parametrize("suffix", ["parquet", "csv"])
def test_a_table_whose_name_is_not_utf8_is_read(suffix, tmp_path):
    """pyarrow cannot open such a path; the file is read through a Python file object."""
    table = read_initial_conditions_frame()
    path = Path(os.fsdecode(os.fsencode(str(tmp_path)) + b"/rollers\xff." + suffix.encode()))
    if suffix == "csv":
        table.to_csv(path, index=False)
    else:
        with open(path, "wb") as handle:  # pyarrow cannot open that path either
            table.to_parquet(handle)
    ic = read_initial_conditions(path)
    np.testing.assert_array_equal(ic.roller_id, table["roller_id"])
    np.testing.assert_array_equal(ic.v0_um_s, table["v0_um_s"])


# --- outputs: paths too long, earlier-version look-alikes ----------------------------------------


def test_an_output_path_too_long_is_refused_before_any_directory_is_made(tmp_path, capsys):
    deep = tmp_path.joinpath(*["p" * 200] * 25)  # 5,000 bytes: beyond PATH_MAX
    refused_out = [*QUICK, "--out", str(deep)]
    with forbidden_kernels():
        assert run(*refused_out) == 2
    assert_one_line_error(capsys.readouterr().err, "too long")
    assert list(tmp_path.iterdir()) == []  # it made 20 directories before failing


def test_parents_made_for_an_output_are_removed_when_one_cannot_be_made(tmp_path, monkeypatch):
    from mqr_discover._io import _atomic

    made = []
    real_mkdir = Path.mkdir

    def mkdir(self, *args, **kwargs):
        if len(made) == 2:
            raise OSError(28, "No space left on device", str(self))
        made.append(self)
        real_mkdir(self, *args, **kwargs)

    monkeypatch.setattr(Path, "mkdir", mkdir)
    with pytest.raises(OSError, match="No space"):
        _atomic._make_parents(tmp_path / "a" / "b" / "c" / "d")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("tiny") / "d"
    assert run(*QUICK, "--seed", str(2**63 - 1), "--out", str(out)) == 0
    return out


def test_a_copied_manifest_does_not_make_a_directory_of_ones_own_replaceable(
    tiny, tmp_path, capsys
):
    """A directory with a ``manifest.json`` naming this package counted as an output of an
    earlier version, and ``--force`` deleted the user's files beside it."""
    mine = tmp_path / "notes"
    mine.mkdir()
    (mine / "manifest.json").write_bytes((tiny / "manifest.json").read_bytes())
    (mine / "thesis.tex").write_text("my own work")
    before = snapshot(tmp_path)
    with forbidden_kernels():
        assert run(*QUICK, "--force", "--out", str(mine)) == 2
    assert_one_line_error(capsys.readouterr().err, "not written by mqr-discover")
    assert snapshot(tmp_path) == before
    # A dataset of an earlier version (no marker, only its own files) is still replaced.
    old = tmp_path / "old"
    old.mkdir()
    for name in ("manifest.json", "rollers.parquet"):
        (old / name).write_bytes((tiny / name).read_bytes())
    assert run(*QUICK, "--force", "--out", str(old)) == 0
    assert (old / ".mqr-discover").is_file()


# --- values an output records and could not read back --------------------------------------------


def test_the_largest_seed_round_trips(tiny, tmp_path):
    assert (
        run(
            "relabel",
            "--data",
            str(tiny),
            "--label-threshold-deg",
            "0.1",
            "--out",
            str(tmp_path / "r"),
        )
        == 0
    )


@pytest.mark.parametrize(
    "args",
    [
        [*QUICK, "--seed", str(2**63)],
        [*QUICK, "--seed", "9" * 40],
        [*QUICK, "--keep-trajectories", "1" + "0" * 25],
        ["calibrate", "--target", "paper", "--check-seed", str(2**64)],
        ["explain", "--data", "x", "--seed", str(2**63)],
        ["fit-sindy", "--data", "x", "--seed", str(2**70)],
    ],
)
def test_values_a_manifest_could_not_hold_are_refused(args, tmp_path, capsys):
    """A 40-digit seed was written into a manifest that the 20-digit reader then refused."""
    refused(tmp_path, capsys, *args)


def test_the_library_refuses_such_a_seed_too(tmp_path):
    from mqr_discover import PRESETS, InputError, generate

    with forbidden_kernels(), pytest.raises(InputError, match="seed"):
        generate(tmp_path / "o", PRESETS["quick"], seed=2**64)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("value", ["inf", "1e400"])
def test_an_infinite_threshold_is_refused(value, tiny, tmp_path, capsys):
    """It was written as null, and the dataset could not be read back."""
    refused(tmp_path, capsys, *QUICK, "--label-threshold-deg", value, expected=("finite",))
    refused(
        tmp_path,
        capsys,
        "relabel",
        "--data",
        str(tiny),
        "--label-threshold-deg",
        value,
        expected=("finite",),
    )


# --- trajectories: their memory and their interval, before any work ------------------------------


@pytest.mark.parametrize(
    "args",
    [
        [
            "--keep-trajectories",
            "4",
            "--trajectory-interval",
            "0.0001",
            "--dt",
            "0.0001",
            "--duration",
            "100000",
        ],
        ["--keep-trajectories", "400", "--n-per-frequency", "400", "--duration", "1000000"],
    ],
)
def test_trajectories_too_large_for_memory_are_refused_first(args, tmp_path, capsys):
    line = refused(
        tmp_path,
        capsys,
        "generate",
        "--preset",
        "quick",
        "--quiet",
        *args,
        expected=("--keep-trajectories", "GiB"),
    )
    assert "at most" in line


@pytest.mark.parametrize("interval", ["0.03", "0.07"])
def test_a_trajectory_interval_that_does_not_divide_the_duration_is_refused_first(
    interval, tmp_path, capsys
):
    """It was found only after every roller had been simulated."""
    refused(
        tmp_path,
        capsys,
        "generate",
        "--preset",
        "quick",
        "--quiet",
        "--duration",
        "10",
        "--keep-trajectories",
        "2",
        "--trajectory-interval",
        interval,
        expected=("--trajectory-interval", "whole multiple"),
    )


# --- repeated keys, angles beyond float64, repeated blocks ---------------------------------------


@pytest.mark.parametrize(
    "text", ['{"parameters": {"mu_r": 1e13, "mu_r": 9e13}}', '{"parameters": {}, "parameters": {}}']
)
def test_a_key_given_twice_is_refused(text, tmp_path, capsys):
    """Python's reader kept the last value without a word."""
    path = _write(tmp_path, "p.json", text)
    refused(tmp_path, capsys, *QUICK, "--parameters", path, expected=("more than once", "p.json"))


def test_a_manifest_with_a_key_twice_is_refused(tiny, tmp_path, capsys):
    import shutil

    copy = tmp_path / "d"
    shutil.copytree(tiny, copy)
    text = (copy / "manifest.json").read_text()
    (copy / "manifest.json").write_text(text.replace('"seed":', '"seed": 1, "seed":', 1))
    refused(
        tmp_path,
        capsys,
        "relabel",
        "--data",
        str(copy),
        "--label-threshold-deg",
        "0.1",
        expected=("'seed'", "more than once"),
    )


@pytest.mark.parametrize("psi", [1e17, -1e7])
def test_an_angle_beyond_what_float64_resolves_is_refused(psi, tmp_path, capsys):
    table = read_initial_conditions_frame()
    table.loc[3, "psi_deg"] = psi
    table.to_csv(tmp_path / "ic.csv", index=False)
    refused(
        tmp_path,
        capsys,
        *IC,
        "--initial-conditions",
        str(tmp_path / "ic.csv"),
        expected=("psi_deg", "1e+06"),
    )


@pytest.mark.parametrize(
    ("option", "value"),
    [("--frequencies", "1,1,1"), ("--frequencies", "0.46,1.5,1.5"), ("--field-mT", "11.2,6,11.2")],
)
def test_a_block_listed_twice_is_refused(option, value, tmp_path, capsys):
    """Each was drawn as a block of its own: counts listed twice for one frequency."""
    refused(tmp_path, capsys, *QUICK, option, value, expected=("more than once",))


# --- tampered manifests: totals and the design's blocks ------------------------------------------


def _edited(tiny: Path, tmp_path: Path, edit) -> Path:
    import json
    import shutil

    copy = tmp_path / "d"
    shutil.copytree(tiny, copy)
    manifest = json.loads((copy / "manifest.json").read_text())
    edit(manifest)
    (copy / "manifest.json").write_text(json.dumps(manifest))
    return copy


@pytest.mark.parametrize(
    ("edit", "expected"),
    [
        (lambda m: m["counts"].update(regular=-m["counts"]["regular"]), "the manifest's counts"),
        (
            lambda m: m["counts"].update(straight=m["counts"]["straight"] + 1),
            "the manifest's counts",
        ),
        (
            lambda m: m["design"].update(frequencies_hz=[*m["design"]["frequencies_hz"], 3.0]),
            "draws 4 per block",
        ),
        (lambda m: m["design"].update(n_per_frequency=5), "draws 5 per block"),
    ],
)
def test_a_manifest_that_disagrees_with_its_rollers_is_refused(
    edit, expected, tiny, tmp_path, capsys
):
    copy = _edited(tiny, tmp_path, edit)
    refused(
        tmp_path,
        capsys,
        "relabel",
        "--data",
        str(copy),
        "--label-threshold-deg",
        "0.1",
        expected=(expected,),
    )


# --- a table whose bytes changed decodes to other numbers: the manifest's digests ---------------


@pytest.mark.parametrize("table", ["rollers.parquet", "trajectories.parquet"])
@pytest.mark.parametrize("where", [0.35, 0.5, 0.65])
def test_a_table_with_flipped_bytes_is_refused_by_its_digest(table, where, tmp_path, capsys):
    """Bytes flipped in the middle of rollers.parquet decoded to a psi 149 deg off, or another
    mean speed, and every command used it."""
    import shutil

    source = tmp_path / "src"
    assert run(*QUICK[:-1], "2", "--out", str(source)) == 0
    copy = tmp_path / "d"
    shutil.copytree(source, copy)
    data = bytearray((copy / table).read_bytes())
    i = int(len(data) * where)
    data[i : i + 8] = bytes(b ^ 0x5A for b in data[i : i + 8])
    (copy / table).write_bytes(bytes(data))
    for command in (
        ["relabel", "--label-threshold-deg", "0.1"],
        ["explain"],
        ["predict-anomaly"],
        ["fit-sindy"],
    ):
        refused(
            tmp_path,
            capsys,
            command[0],
            "--data",
            str(copy),
            *command[1:],
            expected=(table, "changed or damaged"),
        )


def test_a_table_added_after_the_dataset_was_written_is_refused(tiny, tmp_path, capsys):
    import shutil

    copy = tmp_path / "d"
    shutil.copytree(tiny, copy)
    shutil.copy(copy / "rollers.parquet", copy / "trajectories.parquet")
    refused(
        tmp_path,
        capsys,
        "relabel",
        "--data",
        str(copy),
        "--label-threshold-deg",
        "0.1",
        expected=("trajectories.parquet", "not recorded"),
    )
