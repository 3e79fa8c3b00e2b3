"""Hostile and careless input values: steps RK4 cannot take, values that overflow, absurd
sizes, roller ids that do not fit, booleans where numbers belong; and blocks drawn in parts."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run
from malformed import assert_one_line_error, snapshot

from mqr_discover import read_initial_conditions
from reference_model import (
    CampaignDesign,
    InitialConditions,
    Label,
    RollerParameters,
    SimulationSettings,
    check_step,
    largest_stable_dt,
    simulate,
)
from reference_model._simulate import RK4_MAX_ROTATION, _check_finite, rotation_per_step

G = ["generate", "--preset", "quick", "--duration", "1", "--quiet"]
STOKES = 2.3e16  # the bulk Stokes mobility [1/(N m s)]


@pytest.fixture
def refused_cli(no_simulation):
    """Run the CLI on input that must be refused before anything is simulated."""
    return _refused_cli


def _refused_cli(tmp_path: Path, capsys, *args: str, expected: tuple[str, ...] = ()) -> str:
    before = snapshot(tmp_path)
    assert run(*args, "--out", str(tmp_path / "never")) == 2
    line = assert_one_line_error(capsys.readouterr().err, *expected)
    assert snapshot(tmp_path) == before
    return line


def test_stokes_mobility_is_refused_with_the_step_to_use(tmp_path, capsys, refused_cli):
    line = refused_cli(tmp_path, capsys, *G, "--mobility", f"{STOKES:g}", expected=("too large",))
    assert "use dt" in line and "or smaller" in line


def test_the_step_it_names_gives_the_converged_answer():
    """At the Stokes mobility every roller locks to the field: 0 anomalous (also at dt / 2)."""
    params = RollerParameters(mu_r=STOKES, mu_perp=STOKES, mu_t=STOKES)
    initial = CampaignDesign(frequencies_hz=(0.46, 1.5, 2.0), n_per_frequency=100).sample(0)
    with pytest.raises(ValueError, match=r"use dt ([0-9.e-]+) s") as info:
        check_step(initial, params, SimulationSettings(duration_s=1.0))
    dt = float(info.value.args[0].split("use dt ")[1].split(" ")[0])
    assert rotation_per_step(initial, params, dt).max() <= RK4_MAX_ROTATION
    labels = [
        simulate(initial, params, SimulationSettings(dt_s=h, duration_s=1.0)).label
        for h in (dt, dt / 2)
    ]
    assert (labels[0] == Label.ANOMALOUS).sum() == 0
    np.testing.assert_array_equal(labels[0], labels[1])


def test_the_guard_lets_the_calibration_range_through_at_the_default_step():
    """0.25-4 x the calibrated mobility, over the whole paper design, at dt = 5 ms."""
    design = CampaignDesign()
    fastest = InitialConditions.from_arrays(
        frequency_hz=0.0,
        m0_Am2=[[0.0, 0.0, design.moment_range_Am2[1]]],
        v0_um_s=design.speed_range_um_s[1],
        psi_deg=0.0,
    )
    for factor in (0.25, 1.0, 4.0):
        mu = 5e13 * factor
        check_step(fastest, RollerParameters(mu_r=mu, mu_perp=mu, mu_t=mu), SimulationSettings())


@pytest.mark.parametrize(
    ("column", "value"),
    [("m0_x_Am2", 1e300), ("m0_z_Am2", -1e300), ("v0_um_s", 1e300), ("field_mT", 1e300)],
)
def test_huge_values_are_an_error_not_a_label(column, value, tmp_path, capsys, refused_cli):
    rows = {
        "roller_id": [0, 1],
        "frequency_hz": [1.5, 1.5],
        "m0_x_Am2": [1e-11, 1e-11],
        "m0_y_Am2": [0.0, 0.0],
        "m0_z_Am2": [1e-12, 1e-12],
        "v0_um_s": [50.0, 50.0],
        "psi_deg": [0.0, 0.0],
        "field_mT": [11.2, 11.2],
    }
    rows[column][1] = value
    ic = tmp_path / "ic.csv"
    pd.DataFrame(rows).to_csv(ic, index=False)
    initial = read_initial_conditions(ic)
    with pytest.raises(ValueError, match="roller"):
        simulate(initial)
    line = refused_cli(tmp_path, capsys, "generate", "--initial-conditions", str(ic), "--quiet")
    assert "roller" in line and "1" in line


def test_a_non_finite_result_is_an_error():
    initial = InitialConditions.from_arrays(
        frequency_hz=1.0, m0_Am2=[[1e-11, 0, 0]] * 2, v0_um_s=50.0, psi_deg=0.0
    )
    with pytest.raises(ValueError, match="non-finite"):
        _check_finite(initial, np.array([0.1, math.nan]), np.array([1.0, 1.0]))


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--dt", "1e-300"], "too small"),
        (["--duration", "1e300"], "sample intervals"),
        (["--n-per-frequency", "1000000000000"], "rollers, more than"),
    ],
)
def test_absurd_sizes_are_refused_at_once(args, message, tmp_path, capsys, refused_cli):
    refused_cli(tmp_path, capsys, *G, *args, expected=(message,))


@pytest.mark.parametrize(
    ("ids", "message"),
    [
        (["inf", "1"], "not inf"),
        (["9223372036854775808", "1"], "not 9223372036854775808"),
        (["-9223372036854775809", "1"], "whole numbers"),
        (["1.5", "2"], "not 1.5"),
        (["True", "False"], "true/false"),
    ],
)
def test_roller_ids_that_do_not_fit_are_refused(ids, message, tmp_path, capsys, refused_cli):
    ic = tmp_path / "ic.csv"
    ic.write_text(
        "roller_id,frequency_hz,m0_x_Am2,m0_y_Am2,m0_z_Am2,v0_um_s,psi_deg\n"
        + "".join(f"{i},1.5,1e-11,0,0,50,0\n" for i in ids)
    )
    with pytest.raises(ValueError, match="roller_id"):
        read_initial_conditions(ic)
    refused_cli(tmp_path, capsys, "generate", "--initial-conditions", str(ic), expected=(message,))


_IC = pd.DataFrame(
    {
        "frequency_hz": [1.5, 1.5],
        "m0_x_Am2": [1e-11, 2e-11],
        "m0_y_Am2": 0.0,
        "m0_z_Am2": 0.0,
        "v0_um_s": [50.0, 80.0],
        "psi_deg": [0.0, 10.0],
    }
)


def test_nullable_roller_ids_with_a_gap_are_refused(tmp_path, capsys, refused_cli):
    """A missing id in pandas' nullable Int64 was cast to an arbitrary id, with a warning."""
    ic = tmp_path / "ic.parquet"
    _IC.assign(roller_id=pd.array([1, None], dtype="Int64")).to_parquet(ic, index=False)
    refused_cli(
        tmp_path,
        capsys,
        "generate",
        "--initial-conditions",
        str(ic),
        expected=("roller_id is missing in 1 row",),
    )


def test_a_table_whose_columns_are_not_plain_names_is_refused(tmp_path, capsys, refused_cli):
    """MultiIndex columns in a Parquet file were an internal error (TypeError)."""
    ic = tmp_path / "ic.parquet"
    table = _IC.copy()
    table.columns = pd.MultiIndex.from_product([list(_IC.columns), ["a"]])
    table.to_parquet(ic)
    refused_cli(
        tmp_path,
        capsys,
        "generate",
        "--initial-conditions",
        str(ic),
        expected=("its columns must be plain names",),
    )


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_boolean_columns_are_not_numbers(suffix, tmp_path):
    frame = pd.DataFrame(
        {
            "frequency_hz": [1.5],
            "m0_x_Am2": [1e-11],
            "m0_y_Am2": [0.0],
            "m0_z_Am2": [0.0],
            "v0_um_s": [True],
            "psi_deg": [0.0],
        }
    )
    path = tmp_path / f"ic{suffix}"
    frame.to_csv(path, index=False) if suffix == ".csv" else frame.to_parquet(path)
    with pytest.raises(ValueError, match="v0_um_s holds true/false"):
        read_initial_conditions(path)


def test_a_block_drawn_in_parts_is_the_block_drawn_whole():
    design = CampaignDesign(frequencies_hz=(0.5, 2.0), n_per_frequency=1001)
    whole = design.sample_block(4, 1)
    cuts = [0, 1, 97, 500, 501, 1001]
    parts = InitialConditions.concatenate(
        [design.sample_block(4, 1, a, b) for a, b in itertools.pairwise(cuts)]
    )
    for name in ("roller_id", "frequency_hz", "field_mT", "m0_Am2", "v0_um_s", "psi_deg"):
        np.testing.assert_array_equal(getattr(parts, name), getattr(whole, name))
    with pytest.raises(ValueError, match="within the block"):
        design.sample_block(4, 1, 10, 2000)


def test_split_blocks_give_the_same_dataset(tmp_path, monkeypatch):
    import mqr_discover.campaign._run as gen

    tiny = ["--preset", "quick", "--n-per-frequency", "40", "--duration", "1", "--quiet"]
    tiny += ["--keep-trajectories", "3"]
    whole, split = tmp_path / "whole", tmp_path / "split"
    assert run("generate", *tiny, "--out", str(whole)) == 0
    monkeypatch.setattr(gen, "BATCH_ROLLERS", 15)  # each block in three parts
    assert run("generate", *tiny, "--out", str(split)) == 0
    for name in ("rollers.parquet", "trajectories.parquet"):
        assert pd.read_parquet(whole / name).equals(pd.read_parquet(split / name))


@pytest.mark.parametrize("mobility", [5e13, 5e14, STOKES])
def test_largest_stable_dt_is_the_largest_step_the_guard_accepts(mobility):
    params = RollerParameters(mu_r=mobility, mu_perp=mobility, mu_t=mobility)
    initial = CampaignDesign(n_per_frequency=50).sample(1)
    dt = largest_stable_dt(initial, params, SimulationSettings())
    k = round(0.01 / dt)
    check_step(initial, params, SimulationSettings(dt_s=dt))
    if k > 2:  # the default step 5 ms is 0.01 s / 2
        with pytest.raises(ValueError, match="too large"):
            check_step(initial, params, SimulationSettings(dt_s=0.01 / (k - 1)))
    else:
        assert dt == SimulationSettings().dt
