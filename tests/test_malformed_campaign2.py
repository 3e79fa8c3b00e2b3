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

QUICK = ["generate", "--preset", "quick", "--n-per-frequency", "4", "--duration", "0.1",
         "--quiet", "--keep-trajectories", "0"]  # fmt: skip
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
    row = {"frequency_hz": "1.5", "m0_x_Am2": "1e-12", "m0_y_Am2": "0", "m0_z_Am2": "0",
           "v0_um_s": "100", "psi_deg": "0", "roller_id": "1"}  # fmt: skip
    row[column] = "9" * 400
    path = _write(tmp_path, "ic.csv", ",".join(row) + "\n" + ",".join(row.values()) + "\n")
    line = refused(tmp_path, capsys, *IC, "--initial-conditions", path, expected=(column,))
    assert len(line) < 400  # the value is cut, not printed whole


@pytest.mark.parametrize("column", ["v0_um_s", "psi_deg"])
def test_dates_are_not_numbers(column, tmp_path, capsys):
    table = read_initial_conditions_frame().assign(**{column: pd.Timestamp("2020-01-01")})
    table.to_parquet(tmp_path / "ic.parquet")
    refused(tmp_path, capsys, *IC, "--initial-conditions", str(tmp_path / "ic.parquet"),
            expected=(column, "dates"))  # fmt: skip


def read_initial_conditions_frame() -> pd.DataFrame:
    root = Path(__file__).resolve().parents[1]
    return pd.read_csv(root / "data" / "example_initial_conditions.csv")


@pytest.mark.parametrize("extra", [",9", ",9,10"])
def test_rows_longer_than_the_header_are_refused_not_shifted(extra, tmp_path, capsys):
    """pandas took the surplus as an index and shifted every value one column to the right."""
    rows = "".join(f"1.5,1e-12,0,0,{100 + k},{k}{extra}\n" for k in range(3))
    path = _write(tmp_path, "ic.csv", COLUMNS + "\n" + rows)
    refused(tmp_path, capsys, *IC, "--initial-conditions", path,
            expected=("more fields than its header",))  # fmt: skip


@pytest.mark.parametrize("header", ["frequency_hz,frequency_hz", "psi_deg,psi_deg"])
def test_a_column_named_twice_is_refused(header, tmp_path, capsys):
    rest = [c for c in COLUMNS.split(",") if c not in header.split(",")]
    values = ",".join(["1.5", "2.0"] if "frequency" in header else ["0", "90"])
    row = ",".join({"frequency_hz": "1.5", "psi_deg": "0"}.get(c, "1e-12") for c in rest)
    path = _write(tmp_path, "ic.csv", f"{header},{','.join(rest)}\n{values},{row}\n")
    refused(tmp_path, capsys, *IC, "--initial-conditions", path,
            expected=("more than once", header.split(",")[0]))  # fmt: skip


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
