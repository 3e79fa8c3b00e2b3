"""Hostile and careless use of ``mqr-discover sweep``: --force over a finished sweep when the new
run fails, the grid inside --out, axes reordered on resume, tampered partitions, absurd sizes,
malformed TOML, leftovers of failed runs, SIGTERM, FIFOs (docs/sweep.md, "Crashes and
resuming" and "Bad input")."""

from __future__ import annotations

import json
import os
import shutil
import signal
from pathlib import Path

import pandas as pd
import pytest
from helpers import run_cli as run
from malformed import (
    assert_one_line_error,
    cli_process,
    not_a_regular_file,
    pausing_env,
    snapshot,
    wait_until_paused,
)

from mqr_discover.sweep import (
    MAX_POINTS,
    MAX_ROLLERS_PER_POINT,
    PartitionWarning,
    SweepSettings,
    _execute,
    _grid,
    _run,
    grid_from_mapping,
    read_grid,
    read_sweep_rollers,
    run_sweep,
)
from reference_model import InputError

#: A small grid: 2 frequencies x 2 fields, 300 rollers, 1 s.
Q = {
    "rollers_per_point": 300,
    "seed": 5,
    "duration_s": 1.0,
    "axes": {"frequency_hz": [0.5, 1.5], "field_mT": [6.0, 11.2]},
}
SERIAL = SweepSettings(serial=True, figure=False)
N_Q = 4  # the points of Q
#: An address where no scheduler listens (the discard port).
SILENT = SweepSettings(scheduler="tcp://127.0.0.1:9", connect_timeout_s=1.0)


def toml(grid: dict, path: Path) -> Path:
    """Write a grid dict as a TOML file (the subset the grids here use)."""

    def value(v: object) -> str:
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + "}"
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return json.dumps(v)

    lines = [f"{k} = {value(v)}" for k, v in grid.items() if not isinstance(v, dict)]
    for table in ("axes", "fixed"):
        if table in grid:
            lines.append(f"[{table}]")
            lines += [f"{k} = {value(v)}" for k, v in grid[table].items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def refused(capsys, *args: str, expected: tuple[str, ...] = (), root: Path) -> str:
    """``mqr-discover ARGS`` exits 2 with one error line and touches nothing under ``root``."""
    before = snapshot(root)
    assert run(*args) == 2
    line = assert_one_line_error(capsys.readouterr().err, *expected)
    assert snapshot(root) == before
    return line


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    """Q run once, uninterrupted: the reference every repaired sweep must equal."""
    out = tmp_path_factory.mktemp("clean") / "S"
    run_sweep(grid_from_mapping(Q), out, SERIAL)
    return out


@pytest.fixture
def silent_scheduler(monkeypatch) -> SweepSettings:
    """Settings whose scheduler never answers, as Dask's Client reports it, without the network.

    A real Client starts an event-loop thread that a loaded machine may not schedule within
    distributed's own 10 s; the tests of what the store keeps should not depend on that.
    ``test_a_new_sweep_whose_scheduler_does_not_answer_leaves_nothing`` uses the real one.
    """
    import distributed

    def no_answer(address, timeout=None, **_):
        raise OSError(f"Timed out trying to connect to {address} after {timeout}")

    monkeypatch.setattr(distributed, "Client", no_answer)
    return SILENT


@pytest.fixture
def finished(tmp_path, clean) -> Path:
    """A finished sweep of Q that a test may damage (a copy of ``clean``)."""
    out = tmp_path / "S"
    shutil.copytree(clean, out)
    return out


def same_as_clean(out: Path, clean: Path) -> None:
    pd.testing.assert_frame_equal(
        pd.read_parquet(out / "summary.parquet"), pd.read_parquet(clean / "summary.parquet")
    )
    pd.testing.assert_frame_equal(read_sweep_rollers(out), read_sweep_rollers(clean))


def interrupt_after(monkeypatch, n: int) -> None:
    """Make the serial executor raise KeyboardInterrupt after ``n`` points (a Ctrl-C)."""
    real = _execute.run_serial

    def stopping(grid, todo):
        for i, finished in enumerate(real(grid, todo)):
            if i == n:
                raise KeyboardInterrupt
            yield finished

    monkeypatch.setattr(_run, "run_serial", stopping)


# 1. --force replaces only on success, and only what this tool wrote ----------------------


def test_force_with_a_scheduler_that_does_not_answer_keeps_the_finished_sweep(
    finished, silent_scheduler
):
    before = snapshot(finished.parent)
    with pytest.raises(InputError, match="cannot connect to the Dask scheduler"):
        run_sweep(grid_from_mapping({**Q, "seed": 6}), finished, silent_scheduler, force=True)
    assert snapshot(finished.parent) == before  # no staging left beside it either


def test_force_with_a_grid_that_fails_in_the_simulation_keeps_the_finished_sweep(
    finished, tmp_path, capsys, clean
):
    # a radius of 1e300 um passes every check before the simulation, whose values overflow
    grid = toml({**Q, "radius_um": 1e300}, tmp_path / "bad.toml")
    before = snapshot(finished)
    assert (
        run("sweep", "--grid", str(grid), "--out", str(finished), "--force", "--serial", "--quiet")
        == 2
    )
    assert_one_line_error(capsys.readouterr().err, "grid point 0", "non-finite")
    assert snapshot(finished) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]
    same_as_clean(finished, clean)


def test_force_replaces_on_success_and_only_outputs_of_this_tool(finished, tmp_path, capsys):
    other = {**Q, "seed": 7, "axes": {"frequency_hz": [2.0]}}
    grid = toml(other, tmp_path / "other.toml")
    assert (
        run("sweep", "--grid", str(grid), "--out", str(finished), "--force", "--serial", "--quiet")
        == 0
    )
    assert len(pd.read_parquet(finished / "summary.parquet")) == 1
    assert sorted(p.name for p in (finished / "points").iterdir()) == ["point-000000.parquet"]
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("my own work")
    line = refused(
        capsys,
        "sweep",
        "--grid",
        str(grid),
        "--out",
        str(mine),
        "--force",
        "--serial",
        root=tmp_path,
    )
    assert "not written by mqr-discover" in line


def test_force_replaces_a_sweep_of_an_earlier_version(tmp_path):
    """Written before the marker and the ledger: its manifest names this package."""
    old = tmp_path / "S"
    (old / "points").mkdir(parents=True)
    (old / "points" / "point-000000.parquet").write_bytes(b"old")
    manifest = {"kind": "mqr-discover sweep", "package": "mqr-discover", "fingerprint": "0" * 64}
    (old / "manifest.json").write_text(json.dumps(manifest))
    grid = toml(Q, tmp_path / "g.toml")
    with pytest.raises(InputError, match="earlier version"):
        run_sweep(grid, old, SERIAL)
    assert (
        run("sweep", "--grid", str(grid), "--out", str(old), "--force", "--serial", "--quiet") == 0
    )
    assert len(read_sweep_rollers(old)) == 4 * Q["rollers_per_point"]


def test_resume_without_force_after_an_interruption_still_works(tmp_path, monkeypatch, clean):
    out = tmp_path / "S"
    interrupt_after(monkeypatch, 2)
    with pytest.raises(KeyboardInterrupt) as info:
        run_sweep(grid_from_mapping(Q), out, SERIAL)
    assert "2 of 4 points are finished and kept" in info.value.__notes__[-1]
    monkeypatch.undo()
    result = run_sweep(grid_from_mapping(Q), out, SERIAL)
    assert (result.n_computed, result.n_skipped) == (2, 2)
    same_as_clean(out, clean)


def test_an_interrupted_force_run_leaves_the_old_sweep(finished, monkeypatch):
    before = snapshot(finished.parent)
    interrupt_after(monkeypatch, 1)
    with pytest.raises(KeyboardInterrupt) as info:
        run_sweep(grid_from_mapping({**Q, "seed": 8}), finished, SERIAL, force=True)
    assert "is left as it was" in info.value.__notes__[-1]
    assert snapshot(finished.parent) == before


# 2. an input inside --out ---------------------------------------------------------------


@pytest.mark.parametrize("force", [True, False])
@pytest.mark.parametrize("where", ["grid.toml", "sub/deeper/grid.toml"])
def test_a_grid_inside_out_is_refused(finished, capsys, force, where):
    grid = finished / where
    grid.parent.mkdir(parents=True, exist_ok=True)
    toml(Q, grid)
    args = ["sweep", "--grid", str(grid), "--out", str(finished), "--serial"]
    line = refused(capsys, *args, *(["--force"] if force else []), root=finished.parent)
    assert "would replace this command's input" in line
    assert grid.read_text()


def test_a_grid_linked_from_outside_into_out_is_refused(finished, tmp_path, capsys):
    toml(Q, finished / "grid.toml")
    link = tmp_path / "link.toml"
    link.symlink_to(finished / "grid.toml")
    refused(
        capsys,
        "sweep",
        "--grid",
        str(link),
        "--out",
        str(finished),
        "--force",
        "--serial",
        root=tmp_path,
        expected=("input",),
    )


# 3. the order of the axes --------------------------------------------------------------


def test_axes_in_another_order_are_the_same_points():
    forward = grid_from_mapping(Q)
    backward = grid_from_mapping({**Q, "axes": dict(reversed(list(Q["axes"].items())))})
    assert [a.name for a in backward.axes] == ["field_mT", "frequency_hz"]
    assert backward.fingerprint == forward.fingerprint
    assert backward.points() == forward.points()


def test_a_resume_with_the_axes_reordered_equals_a_clean_run(tmp_path, monkeypatch, clean):
    out = tmp_path / "S"
    interrupt_after(monkeypatch, 1)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(grid_from_mapping(Q), out, SERIAL)
    monkeypatch.undo()
    backward = {**Q, "axes": {"field_mT": [6.0, 11.2], "frequency_hz": [0.5, 1.5]}}
    result = run_sweep(grid_from_mapping(backward), out, SERIAL)
    assert (result.n_computed, result.n_skipped) == (3, 1)
    same_as_clean(out, clean)


def test_values_in_another_order_are_another_grid(finished, tmp_path, capsys):
    swapped = {**Q, "axes": {"frequency_hz": [1.5, 0.5], "field_mT": [6.0, 11.2]}}
    assert grid_from_mapping(swapped).fingerprint != grid_from_mapping(Q).fingerprint
    grid = toml(swapped, tmp_path / "swapped.toml")
    refused(
        capsys,
        "sweep",
        "--grid",
        str(grid),
        "--out",
        str(finished),
        "--serial",
        root=tmp_path,
        expected=("different grid",),
    )


# 4. tampered partitions -----------------------------------------------------------------


def flip_byte(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0x55
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("where", [0.3, 0.6])
def test_a_partition_with_flipped_bytes_is_recomputed_and_refused_by_readers(
    finished, clean, where
):
    path = finished / "points" / "point-000002.parquet"
    flip_byte(path, int(where * path.stat().st_size))
    with pytest.raises(InputError, match=r"point-000002\.parquet.*checksum"):
        read_sweep_rollers(finished)
    with pytest.warns(PartitionWarning, match="point 2: its bytes do not match"):
        result = run_sweep(grid_from_mapping(Q), finished, SERIAL)
    assert (result.n_computed, result.n_skipped) == (1, 3)
    assert [pid for pid, _ in result.rejected] == [2]
    assert "failed their check and were recomputed" in result.summary()
    same_as_clean(finished, clean)


def _swap(a: Path, b: Path) -> None:
    """Exchange two files' contents (their names stay)."""
    spare = a.with_name("spare")
    a.rename(spare)
    b.rename(a)
    spare.rename(b)


def test_swapped_partitions_are_recomputed(finished, clean):
    _swap(
        finished / "points" / "point-000001.parquet", finished / "points" / "point-000003.parquet"
    )
    with pytest.warns(PartitionWarning, match="2 finished partition"):
        result = run_sweep(grid_from_mapping(Q), finished, SERIAL)
    assert sorted(pid for pid, _ in result.rejected) == [1, 3]
    same_as_clean(finished, clean)


def test_swapped_partitions_with_their_ledger_lines_swapped_too_are_caught(finished, clean):
    """The checksums then match: the rows inside the files name the other point."""
    _swap(
        finished / "points" / "point-000001.parquet", finished / "points" / "point-000003.parquet"
    )
    ledger = finished / "ledger.jsonl"
    records = [json.loads(line) for line in ledger.read_text().splitlines()]
    by_id = {r["point_id"]: r for r in records}
    by_id[1]["sha256"], by_id[3]["sha256"] = by_id[3]["sha256"], by_id[1]["sha256"]
    ledger.write_text("".join(json.dumps(r) + "\n" for r in records))
    with pytest.raises(InputError, match="its rows are not those of point"):
        read_sweep_rollers(finished)
    with pytest.warns(PartitionWarning, match="its rows are not those of point 1"):
        result = run_sweep(grid_from_mapping(Q), finished, SERIAL)
    assert sorted(pid for pid, _ in result.rejected) == [1, 3]
    same_as_clean(finished, clean)


def test_a_partition_of_another_sweep_is_recomputed(finished, tmp_path, clean):
    """Another seed's partition for the same point, its checksum written into the ledger."""
    other = tmp_path / "other"
    run_sweep(grid_from_mapping({**Q, "seed": 99}), other, SERIAL)
    (other / "points" / "point-000000.parquet").replace(
        finished / "points" / "point-000000.parquet"
    )
    ledger = finished / "ledger.jsonl"
    ours = (other / "ledger.jsonl").read_text().splitlines()[0]
    lines = ledger.read_text().splitlines()
    ledger.write_text("\n".join([ours, *lines[1:]]) + "\n")
    with pytest.warns(PartitionWarning, match="another grid"):
        run_sweep(grid_from_mapping(Q), finished, SERIAL)
    same_as_clean(finished, clean)


def test_a_partition_linked_to_a_device_is_recomputed(finished, clean):
    path = finished / "points" / "point-000003.parquet"
    path.unlink()
    path.symlink_to("/dev/zero")
    with pytest.warns(PartitionWarning, match="point 3: its file cannot be used"):
        run_sweep(grid_from_mapping(Q), finished, SERIAL)
    assert not path.is_symlink()
    same_as_clean(finished, clean)


@pytest.mark.parametrize("damage", ["garbage lines", "huge", "emptied", "line removed"])
def test_a_damaged_ledger_is_said_and_its_points_recomputed(finished, clean, damage):
    ledger = finished / "ledger.jsonl"
    if damage == "huge":
        os.truncate(ledger, 1 << 31)  # sparse: no disk used
        expected, computed = "ledger.jsonl ignored", 4
    elif damage == "emptied":
        ledger.write_text("")
        expected, computed = "4 point.s. missing from ledger.jsonl", 4
    elif damage == "line removed":
        ledger.write_text("".join(ledger.read_text().splitlines(keepends=True)[1:]))
        expected, computed = "1 point.s. missing from ledger.jsonl", 1
    else:
        lines = ledger.read_text().splitlines()
        ledger.write_text("\n".join([lines[0], "{", '{"point_id": true}', *lines[2:]]) + "\n")
        expected, computed = "2 unreadable line", 1
    with pytest.warns(PartitionWarning, match=expected):
        result = run_sweep(grid_from_mapping(Q), finished, SERIAL)
    assert result.n_computed == computed
    same_as_clean(finished, clean)


# 9. sizes ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("axes", "message"),
    [
        ({"frequency_hz": {"start": 0.1, "stop": 3.0, "num": 1_000_000_000}}, "num must be"),
        ({"frequency_hz": {"start": 0.1, "stop": 3.0, "num": MAX_POINTS + 1}}, "num must be"),
        (
            {
                a: {"start": 1.0, "stop": 2.0, "num": 1000}
                for a in ("frequency_hz", "field_mT", "mu_r")
            },
            "1e+09 points",
        ),
        (
            {
                "frequency_hz": {"start": 0.1, "stop": 3.0, "num": 400},
                "field_mT": [float(i) for i in range(1, 300)],
            },
            "points; at most",
        ),
    ],
)
def test_too_many_points_are_refused_before_any_value_is_built(
    axes, message, tmp_path, capsys, monkeypatch
):
    def never(*args):
        raise AssertionError("values were built before the size was checked")

    monkeypatch.setattr(_grid, "_linspace", never)
    grid = toml({"rollers_per_point": 10, "axes": axes}, tmp_path / "big.toml")
    line = refused(
        capsys,
        "sweep",
        "--grid",
        str(grid),
        "--out",
        str(tmp_path / "o"),
        root=tmp_path,
        expected=(message, str(grid)),
    )
    assert f"{MAX_POINTS:,}" in line


@pytest.mark.parametrize("value", ["1000000000", "1e9", str(MAX_ROLLERS_PER_POINT + 1), "true"])
def test_rollers_per_point_beyond_the_bound_is_refused(value, tmp_path, capsys):
    grid = tmp_path / "g.toml"
    grid.write_text(f"rollers_per_point = {value}\n[axes]\nfrequency_hz = [1.0]\n")
    refused(
        capsys,
        "sweep",
        "--grid",
        str(grid),
        "--out",
        str(tmp_path / "o"),
        root=tmp_path,
        expected=("rollers_per_point", str(grid)),
    )


def test_a_sweep_of_more_rollers_than_a_campaign_is_refused():
    with pytest.raises(InputError, match="more than the 1e"):
        grid_from_mapping(
            {
                "rollers_per_point": MAX_ROLLERS_PER_POINT,
                "axes": {"frequency_hz": [float(f) for f in range(1, 201)]},
            }
        )


def test_building_a_grid_is_linear_in_its_points():
    """Points are built with lookups, never a search along an axis: an axis whose values
    cannot be searched (``index`` raises) still builds."""

    class NoSearch(tuple):
        def index(self, *args):  # type: ignore[override]
            raise AssertionError("a linear search along an axis")

    grid = grid_from_mapping({"rollers_per_point": 1, "axes": {"frequency_hz": [0.5, 1.0, 2.0]}})
    axis = grid.axes[0]
    object.__setattr__(axis, "values", NoSearch(axis.values))
    assert [p.block for p in grid.points()] == [0, 1, 2]


@pytest.mark.parametrize(("asked", "points"), [(16, 4), (16, 1000), (None, 1), (1, 9)])
def test_local_workers_are_capped_at_the_points_and_the_cores(asked, points):
    cores = _execute.default_threads()
    n, text = _execute.local_workers(asked, points)
    assert n == max(1, min(asked or cores, points, cores))
    assert (f"{asked} asked" in text) == (asked is not None and n < asked)


def test_the_local_cluster_gets_the_capped_number(monkeypatch):
    started = {}

    class Fake:
        def __init__(self, **kwargs):
            started.update(kwargs)
            raise RuntimeError("stop here")

    import distributed

    monkeypatch.setattr(distributed, "LocalCluster", Fake)
    with pytest.raises(RuntimeError, match="stop here"), _execute.dask_client(None, None, 16, 2):
        pass
    assert started["n_workers"] == min(2, _execute.default_threads())


# 10. malformed TOML --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("a = " + "[" * 3000 + "]" * 3000 + "\n", ("nested more than",)),
        ("[axes]\nfrequency_hz = [" + "{x = " * 40 + "1" + "}" * 40 + "]\n", ("nested more than",)),
        (
            "rollers_per_point = " + "9" * 401 + "\n[axes]\nfrequency_hz = [1]\n",
            ("rollers_per_point", "too large"),
        ),
        (
            "[axes]\nfrequency_hz = {start = 1, stop = 2, num = " + "7" * 401 + "}\n",
            ("axes.frequency_hz.num", "too large"),
        ),
        ("seed = " + "1" * 5001 + "\n[axes]\nfrequency_hz = [1]\n", ("too long",)),
        ("[axes]\nfrequency_hz = [1, inf]\n", ("axes.frequency_hz[1]", "not a finite")),
        ("[axes]\nfrequency_hz = [1]\nspeed_range_um_s = [[20, 1e400]]\n", ("not a finite",)),
        ("[axes]\nfrequency_hz = [1]\nmobility = [true]\n", ("axes.mobility",)),
        ("[axes]\nfrequency_hz = {start = 1, stop = 'x', num = 3}\n", ("axes.frequency_hz.stop",)),
        ("duration_s = 1e300\n[axes]\nfrequency_hz = [1]\n", ("duration_s",)),
        ("[axes]\nfrequency_hz = [1]\n[figure]\nx = 3\n", ("figure.x",)),
        ("[axes]\nfrequency_hz = [1]\ndt_s = [1e-300]\n", ("axes.dt_s",)),
        ("axes = 3\n", ("axes must be a table",)),
    ],
)
def test_malformed_grid_files_give_one_line_naming_the_file(text, expected, tmp_path, capsys):
    grid = tmp_path / "g.toml"
    grid.write_text(text)
    refused(
        capsys,
        "sweep",
        "--grid",
        str(grid),
        "--out",
        str(tmp_path / "o"),
        "--serial",
        root=tmp_path,
        expected=(str(grid), *expected),
    )


# 11. a failed sweep leaves nothing; a failed resume leaves what it had ------------------


@pytest.mark.parametrize(
    ("changes", "expected"),
    [
        ({"rollers_per_point": 1_000_000_000}, "rollers_per_point"),
        ({"axes": {"frequency_hz": [1.0], "speed_range_um_s": [[20, 1e300]]}}, "too fast"),
        ({"axes": {"frequency_hz": [1.0], "mobility": [5e13, 1e300]}}, "grid point 1"),
        ({"radius_um": 1e300}, "non-finite"),
        ({"axes": {"frequency_hz": [1.0], "field_mT": [0.0, 1e300]}}, "grid point 1"),
    ],
)
def test_a_failed_new_sweep_leaves_nothing(changes, expected, tmp_path, capsys):
    grid = toml({**Q, **changes}, tmp_path / "g.toml")
    refused(
        capsys,
        "sweep",
        "--grid",
        str(grid),
        "--out",
        str(tmp_path / "new" / "S"),
        "--serial",
        "--quiet",
        root=tmp_path,
        expected=(expected,),
    )


def test_a_new_sweep_whose_scheduler_does_not_answer_leaves_nothing(tmp_path):
    with pytest.raises(InputError, match="cannot connect"):
        run_sweep(grid_from_mapping(Q), tmp_path / "S", SILENT)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("address", "expected"), [("nonsense://x", "Dask scheduler"), (" ", "address is empty")]
)
def test_a_bad_scheduler_address_is_one_line(address, expected, tmp_path, capsys):
    grid = toml(Q, tmp_path / "g.toml")
    refused(
        capsys,
        "sweep",
        "--grid",
        str(grid),
        "--out",
        str(tmp_path / "S"),
        "--scheduler",
        address,
        "--quiet",
        root=tmp_path,
        expected=(expected,),
    )


def test_a_failed_resume_keeps_the_earlier_points_as_they_were(tmp_path, monkeypatch, clean):
    out = tmp_path / "S"
    interrupt_after(monkeypatch, 2)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(grid_from_mapping(Q), out, SERIAL)
    monkeypatch.undo()
    before = snapshot(out)
    real = _execute.simulate_point

    def fails_at_point_3(grid, point, **kwargs):
        if point.point_id == 3:
            raise InputError("grid point 3: refused")
        return real(grid, point, **kwargs)

    monkeypatch.setattr(_execute, "simulate_point", fails_at_point_3)
    with pytest.raises(InputError, match="point 3"):
        run_sweep(grid_from_mapping(Q), out, SERIAL)  # simulates point 2, then fails at 3
    after = snapshot(out)
    assert after.keys() == before.keys()
    for name in ("points/point-000000.parquet", "points/point-000001.parquet"):
        assert after[name] == before[name]
    assert (out / "ledger.jsonl").read_bytes().count(b"\n") == 2
    monkeypatch.undo()
    assert run_sweep(grid_from_mapping(Q), out, SERIAL).n_skipped == 2
    same_as_clean(out, clean)


def test_a_resume_whose_scheduler_does_not_answer_keeps_what_it_had(
    tmp_path, monkeypatch, silent_scheduler
):
    out = tmp_path / "S"
    interrupt_after(monkeypatch, 1)
    with pytest.raises(KeyboardInterrupt):
        run_sweep(grid_from_mapping(Q), out, SERIAL)
    before = {k: v[0] for k, v in snapshot(out).items()}
    with pytest.raises(InputError, match="cannot connect"):
        run_sweep(grid_from_mapping(Q), out, silent_scheduler)
    assert {k: v[0] for k, v in snapshot(out).items()} == before


def test_a_failed_repair_leaves_the_sweep_byte_for_byte(finished, silent_scheduler):
    """A finished sweep with a damaged partition, resumed on a scheduler that does not answer."""
    flip_byte(finished / "points" / "point-000001.parquet", 500)
    before = {p: p.read_bytes() for p in finished.rglob("*") if p.is_file()}
    with pytest.warns(PartitionWarning), pytest.raises(InputError, match="cannot connect"):
        run_sweep(grid_from_mapping(Q), finished, silent_scheduler)
    assert {p: p.read_bytes() for p in finished.rglob("*") if p.is_file()} == before


def test_the_manifest_of_the_largest_grid_is_read_back(tmp_path):
    from mqr_discover._io import dumps_json
    from mqr_discover.sweep._store import MANIFEST, new_manifest, read_manifest

    axes = {"frequency_hz": {"start": 0.1, "stop": 3.0, "num": MAX_POINTS}}
    grid = grid_from_mapping({"rollers_per_point": 1, "axes": axes})
    (tmp_path / MANIFEST).write_text(dumps_json(new_manifest(grid)))
    assert (tmp_path / MANIFEST).stat().st_size > (1 << 20)
    assert read_manifest(tmp_path)["fingerprint"] == grid.fingerprint


# messages: SIGTERM, FIFOs, devices -------------------------------------------------------


def test_sigterm_says_what_it_kept_and_how_to_resume(tmp_path, clean):
    grid = toml(Q, tmp_path / "g.toml")
    out = tmp_path / "S"
    # The run stops for good once the ledger holds one point: the signal always finds it there.
    env = pausing_env(tmp_path / "hook", "mqr_discover.sweep._store", "append_line", calls=1)
    proc = cli_process(
        "sweep", "--grid", str(grid), "--out", str(out), "--serial", "--quiet", env=env
    )
    wait_until_paused(proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    line = err.strip().splitlines()[-1]
    assert "partial output removed" not in line
    assert f"terminated (SIGTERM); 1 of {N_Q} points" in line
    assert f"kept in {out}; run the same command again to resume" in line
    result = run_sweep(read_grid(grid), out, SERIAL)
    assert (result.n_skipped, result.n_computed) == (1, N_Q - 1)
    same_as_clean(out, clean)


@pytest.mark.parametrize("kind", ["fifo", "device", "directory"])
def test_a_grid_that_is_not_a_regular_file_is_refused_at_once(kind, tmp_path, capsys):
    grid, _ = not_a_regular_file(kind, tmp_path / "grid.toml")
    err = refused(capsys, "sweep", "--grid", str(grid), "--out", str(tmp_path / "o"), root=tmp_path)
    assert str(grid) in err or "directory" in err
