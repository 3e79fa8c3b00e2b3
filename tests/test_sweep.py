"""``mqr-discover sweep``: grid files, seeding, serial = Dask, resume after a crash, figure."""

from __future__ import annotations

import json
import logging
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import run_cli as run

from mqr_discover._io._atomic import _HOST
from mqr_discover.campaign import PRESETS, generate
from mqr_discover.sweep import (
    PartitionWarning,
    SweepGrid,
    SweepSettings,
    grid_from_mapping,
    point_initial_conditions,
    read_grid,
    read_sweep_rollers,
    run_sweep,
)
from mqr_discover.sweep._figure import pooled_fraction
from reference_model import InitialConditions

SERIAL = SweepSettings(serial=True)
QUIET = SweepSettings(serial=True, figure=False)

#: A tiny sweep: 3 frequencies x 2 fields x 2 mobilities, 40 rollers, 0.5 s each.
TINY = {
    "rollers_per_point": 40,
    "seed": 3,
    "duration_s": 0.5,
    "axes": {"frequency_hz": [0.5, 1.5, 2.5], "field_mT": [5.6, 11.2], "mobility": [4e13, 5e13]},
}


@pytest.fixture(scope="module")
def client():
    """One in-process Dask cluster (threads) for the whole module: it costs a second to start."""
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=2,
            threads_per_worker=1,
            processes=False,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        distributed.Client(cluster) as c,
    ):
        yield c


@pytest.fixture(scope="module")
def serial_sweep(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "serial"
    run_sweep(grid_from_mapping(TINY), out, SERIAL)
    return out


def _same_arrays(a: InitialConditions, b: InitialConditions) -> None:
    for name in ("roller_id", "frequency_hz", "field_mT", "m0_Am2", "v0_um_s", "psi_deg"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_the_issue_example_grid_reads(tmp_path):
    path = tmp_path / "grid.toml"
    path.write_text(
        "rollers_per_point = 2000\nseed = 0\n[axes]\n"
        "frequency_hz = [0.5, 1.5, 2.5]\nfield_mT = [5.6, 11.2]\n"
    )
    grid = read_grid(path)
    assert grid.shape == (3, 2) and grid.n_rollers == 12_000
    # field-major blocks, as generate numbers them: (5.6, 0.5) is 0, (11.2, 0.5) is 3
    assert [p.block for p in grid.points()] == [0, 3, 1, 4, 2, 5]


def test_a_grid_over_the_paper_frequencies_draws_the_paper_blocks():
    paper = PRESETS["paper"].design
    grid = grid_from_mapping(
        {
            "rollers_per_point": paper.n_per_frequency,
            "axes": {"frequency_hz": list(paper.frequencies_hz)},
            "fixed": {"field_mT": 11.2},
        }
    )
    for point in grid.points():
        _same_arrays(point_initial_conditions(grid, point), paper.sample_block(0, point.block))
    assert [p.block for p in grid.points()] == list(range(len(paper.frequencies_hz)))


def test_mobility_and_range_axes_reuse_the_blocks_uniforms():
    grid = grid_from_mapping(
        {
            "rollers_per_point": 500,
            "axes": {"mobility": [4e13, 6e13], "speed_range_um_s": [[20, 200], [100, 110]]},
            "fixed": {"frequency_hz": 1.5},
        }
    )
    draws = [point_initial_conditions(grid, p) for p in grid.points()]
    _same_arrays(draws[0], draws[2])  # only the mobility differs
    # the same uniforms mapped onto 20-200 and onto 100-110 um/s
    np.testing.assert_allclose(
        (draws[0].v0_um_s - 20) / 180, (draws[1].v0_um_s - 100) / 10, rtol=1e-9, atol=1e-12
    )
    assert draws[1].v0_um_s.min() >= 100 and draws[1].v0_um_s.max() <= 110


def test_sweep_rows_equal_generate_of_the_same_rollers(serial_sweep, tmp_path):
    """A second, independent path: ``generate`` with the grid's frequencies and fields."""
    preset = PRESETS["paper"].with_overrides(
        frequencies_hz=(0.5, 1.5, 2.5),
        fields_mT=(5.6, 11.2),
        n_per_frequency=40,
        duration_s=0.5,
        keep_per_frequency=0,
    )
    from reference_model import RollerParameters

    generate(
        tmp_path / "g", preset, params=RollerParameters(mu_r=4e13, mu_perp=4e13, mu_t=4e13), seed=3
    )
    expected = pd.read_parquet(tmp_path / "g" / "rollers.parquet")
    rows = read_sweep_rollers(serial_sweep)
    rows = rows[rows["mobility"] == 4e13].drop(columns=["point_id", "mobility"])
    rows = rows.sort_values("roller_id", ignore_index=True)
    pd.testing.assert_frame_equal(rows, expected, check_exact=True)


def test_dask_gives_the_serial_result_bit_for_bit(serial_sweep, client, tmp_path):
    result = run_sweep(grid_from_mapping(TINY), tmp_path / "dask", client=client)
    assert result.n_computed == 12 and result.n_skipped == 0
    assert result.executor.endswith("workers write the partitions")
    pd.testing.assert_frame_equal(
        pd.read_parquet(tmp_path / "dask" / "summary.parquet"),
        pd.read_parquet(serial_sweep / "summary.parquet"),
        check_exact=True,
    )
    pd.testing.assert_frame_equal(
        read_sweep_rollers(tmp_path / "dask"), read_sweep_rollers(serial_sweep), check_exact=True
    )


def test_rows_travel_back_when_workers_do_not_see_the_directory(
    serial_sweep, client, tmp_path, monkeypatch
):
    from mqr_discover.sweep import _run

    monkeypatch.setattr(_run, "workers_share_directory", lambda client, directory: False)
    result = run_sweep(
        grid_from_mapping(TINY), tmp_path / "apart", SweepSettings(figure=False), client=client
    )
    assert result.executor.endswith("partitions written here")
    pd.testing.assert_frame_equal(
        read_sweep_rollers(tmp_path / "apart"), read_sweep_rollers(serial_sweep), check_exact=True
    )


def _dead_pid() -> int:
    """The id of a process that has ended."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_resume_after_a_crash_computes_only_the_missing_points(serial_sweep, client, tmp_path):
    grid = grid_from_mapping(TINY)
    out = tmp_path / "crashed"
    run_sweep(grid, out, QUIET)
    points = out / "points"
    ledger = out / "ledger.jsonl"
    # the crash: point 4 written by a worker but not yet recorded, point 7 caught mid-write
    # (a staging file of the dead process), and the ledger's last line torn
    lines = ledger.read_text().splitlines(keepends=True)
    kept = [line for line in lines if json.loads(line)["point_id"] not in (4, 7)]
    ledger.write_text("".join(kept[:-2]) + kept[-2][: len(kept[-2]) // 2])
    (points / "point-000007.parquet").rename(
        points / f".point-000007.parquet.{_HOST}-{_dead_pid()}-0badc0de.partial"
    )
    (out / "summary.parquet").unlink()
    manifest = json.loads((out / "manifest.json").read_text())
    (out / "manifest.json").write_text(json.dumps({**manifest, "status": "running"}))
    with pytest.raises(ValueError, match="not a finished sweep"):
        read_sweep_rollers(out)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PartitionWarning)  # a crash is not damage
        result = run_sweep(grid, out, client=client)
    # 4 and 7 unrecorded, the torn line's point too: recomputed without a warning
    assert (result.n_computed, result.n_skipped) == (4, 8) and result.rejected == ()
    assert not list(points.glob(".*"))
    pd.testing.assert_frame_equal(result.table, pd.read_parquet(serial_sweep / "summary.parquet"))
    pd.testing.assert_frame_equal(read_sweep_rollers(out), read_sweep_rollers(serial_sweep))
    again = run_sweep(grid, out, QUIET)
    assert (again.n_computed, again.n_skipped) == (0, 12)
    runs = json.loads((out / "manifest.json").read_text())["runs"]
    assert [r["points_computed"] for r in runs] == [12, 4, 0]


def test_a_different_grid_is_refused_unless_forced(serial_sweep, tmp_path):
    out = tmp_path / "s"
    run_sweep(grid_from_mapping(TINY), out, QUIET)
    other = grid_from_mapping({**TINY, "seed": 4})
    with pytest.raises(ValueError, match="different grid"):
        run_sweep(other, out, SERIAL)
    assert run_sweep(other, out, QUIET, force=True).n_computed == 12


def test_summary_counts_and_wilson_interval(serial_sweep):
    summary = pd.read_parquet(serial_sweep / "summary.parquet")
    rows = read_sweep_rollers(serial_sweep)
    counted = rows.groupby("point_id")["label"].apply(lambda s: int((s == "anomalous").sum()))
    np.testing.assert_array_equal(summary["n_anomalous"], counted.to_numpy())
    assert (summary[["n_regular", "n_anomalous", "n_straight"]].sum(axis=1) == 40).all()
    assert (summary["n_rollers"] == 40).all()
    # the Wilson bounds solve |k/n - p| = z sqrt(p (1 - p) / n), z the 97.5 % normal quantile
    k, n = summary["n_anomalous"].to_numpy(), summary["n_rollers"].to_numpy()
    z = 1.959964
    for bound, inside in ((summary["anomalous_low"], k > 0), (summary["anomalous_high"], k < n)):
        p = bound.to_numpy()[inside]
        np.testing.assert_allclose(
            np.abs(k[inside] / n[inside] - p), z * np.sqrt(p * (1 - p) / n[inside]), rtol=1e-5
        )
    assert (summary["anomalous_low"][k == 0] == 0).all()


def test_phase_diagram_pools_the_other_axes_and_is_drawn(serial_sweep):
    summary = pd.read_parquet(serial_sweep / "summary.parquet")
    grid = grid_from_mapping(TINY)
    fraction, ticks = pooled_fraction(grid, summary, ("frequency_hz", "field_mT"))
    assert fraction.shape == (2, 3) and ticks == [["0.5", "1.5", "2.5"], ["5.6", "11.2"]]
    cell = summary[(summary["frequency_hz"] == 1.5) & (summary["field_mT"] == 5.6)]
    assert fraction[0, 1] == cell["n_anomalous"].sum() / cell["n_rollers"].sum()
    import matplotlib.image

    image = matplotlib.image.imread(serial_sweep / "phase_diagram.png")
    red = (image[..., 0] > 0.9) & (image[..., 1] < 0.2) & (image[..., 2] < 0.2)
    assert red.sum() > 100  # the paper's operating line


def test_cli_sweep_runs_and_says_what_it_skipped(tmp_path, capsys):
    grid = tmp_path / "g.toml"
    grid.write_text(
        "rollers_per_point = 20\nduration_s = 0.2\n[axes]\nfrequency_hz = {start = 1, stop = 2, num = 3}\n"
    )
    args = ("sweep", "--grid", str(grid), "--out", str(tmp_path / "o"), "--serial", "--quiet")
    assert run(*args) == 0
    assert run(*args) == 0
    out = capsys.readouterr().out
    assert "3 points simulated, 0 skipped" in out and "0 points simulated, 3 skipped" in out
    assert (tmp_path / "o" / "phase_diagram.png").exists()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("rollers_per_point = 10\n[axes]\nfrequency = [1]\n", "unknown axis 'frequency'"),
        ("rollers_per_point = 10\n[axes]\nfield_mT = [5]\n", "frequency_hz must be an axis"),
        (
            "rollers_per_point = 0\n[axes]\nfrequency_hz = [1]\n",
            "rollers_per_point must be a whole number from 1",
        ),
        ("[axes]\nfrequency_hz = [1, 1]\n", "repeated values"),
        ("[axes]\nfrequency_hz = [1]\ndt_s = [0.003]\n", "whole multiple of dt"),
        ("[axes]\nfrequency_hz = [1]\nspeed_range_um_s = [20]\n", "range [low, high]"),
        ("[axes]\nfrequency_hz = [1]\nmobility = [-1]\n", "must be positive"),
        ("[axes]\nfrequency_hz = [1]\n[fixed]\nfrequency_hz = 2\n", "both swept and fixed"),
        ("[axes]\nfrequency_hz = [1]\n[figure]\nx = 'mu_r'\n", "figure axis 'mu_r'"),
        ("[axes\nfrequency_hz = [1]\n", "is not valid TOML"),
        ("seed = 'a'\n[axes]\nfrequency_hz = [1]\n", "seed must be a whole number"),
    ],
)
def test_bad_grid_files_are_rejected_on_one_line(tmp_path, capsys, text, message):
    grid = tmp_path / "bad.toml"
    grid.write_text(text)
    assert run("sweep", "--grid", str(grid), "--out", str(tmp_path / "o"), "--serial") == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and str(grid) in err
    assert not (tmp_path / "o").exists()


def test_grid_round_trips_through_its_dict():
    grid = grid_from_mapping({**TINY, "figure": {"x": "mobility", "y": "frequency_hz"}})
    assert grid_from_mapping(grid.to_dict()) == grid
    assert isinstance(grid, SweepGrid) and grid.figure_axes == ("mobility", "frequency_hz")


def test_the_manifest_records_the_command_line_given_not_sys_argv(tmp_path):
    grid = tmp_path / "g.toml"
    grid.write_text("rollers_per_point = 5\nduration_s = 0.1\n[axes]\nfrequency_hz = [1.0]\n")
    args = ["sweep", "--grid", str(grid), "--out", str(tmp_path / "o"), "--serial", "--quiet"]
    assert run(*args) == 0
    runs = json.loads((tmp_path / "o" / "manifest.json").read_text())["runs"]
    assert runs[0]["command"] == " ".join(["mqr-discover", *args])


def test_cli_defaults_are_the_settings_defaults():
    from mqr_discover.cli._sweep import sweep

    defaults = SweepSettings()
    options = {p.name: p.default for p in sweep.params}
    for name in ("scheduler", "workers", "serial"):
        assert options[name] == getattr(defaults, name), name


def test_the_result_follows_the_protocol_and_saves_a_copy(serial_sweep, tmp_path):
    from mqr_discover._result import Result

    result = run_sweep(grid_from_mapping(TINY), serial_sweep, QUIET)
    assert isinstance(result, Result)
    assert result.to_dict()["fingerprint"] == grid_from_mapping(TINY).fingerprint
    assert "0 points simulated, 12 skipped" in result.summary()
    assert result.save(serial_sweep) == serial_sweep
    copy = result.save(tmp_path / "copy")
    pd.testing.assert_frame_equal(read_sweep_rollers(copy), read_sweep_rollers(serial_sweep))
    with pytest.raises(FileExistsError):
        result.save(tmp_path / "copy")


def test_one_run_at_a_time_works_in_a_sweep(serial_sweep):
    from mqr_discover.sweep._store import open_sweep

    grid = grid_from_mapping(TINY)
    with (
        open_sweep(serial_sweep, grid),
        pytest.raises(ValueError, match="another sweep is running"),
    ):
        run_sweep(grid, serial_sweep, QUIET)
    assert run_sweep(grid, serial_sweep, QUIET).n_skipped == 12


def test_a_new_sweep_interrupted_before_its_first_point_is_removed(tmp_path, monkeypatch):
    from mqr_discover.sweep import _run

    def interrupted(grid, todo):
        raise KeyboardInterrupt
        yield

    monkeypatch.setattr(_run, "run_serial", interrupted)
    with pytest.raises(KeyboardInterrupt) as info:
        run_sweep(grid_from_mapping(TINY), tmp_path / "a" / "s", QUIET)
    assert "no point was kept" in info.value.__notes__[-1]
    assert list(tmp_path.iterdir()) == []


def test_every_public_name_of_the_sweep_resolves_and_is_documented():
    import inspect

    import mqr_discover.sweep as package

    for attr in package.__all__:
        value = getattr(package, attr)
        if inspect.isfunction(value) or inspect.isclass(value):
            assert value.__doc__, attr
