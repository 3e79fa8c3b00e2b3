"""``mqr-discover sweep`` with real worker processes: equal to serial, and SIGKILL + resume.

Slow (each test starts a local cluster of processes): run with ``-m slow``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from malformed import pausing_env, wait_until_paused

from mqr_discover.sweep import SweepSettings, read_grid, read_sweep_rollers, run_sweep

pytestmark = pytest.mark.slow

GRID = """rollers_per_point = 3000
seed = 11
[axes]
frequency_hz = [0.46, 1.0, 1.5, 2.0]
field_mT = [6.0, 11.2, 16.0]
"""

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "from mqr_discover.cli import main; main()", "sweep", *args]


@pytest.fixture(scope="module")
def serial(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("cluster")
    grid = tmp / "grid.toml"
    grid.write_text(GRID)
    out = tmp / "serial"
    run_sweep(read_grid(grid), out, SweepSettings(serial=True, figure=False))
    return grid, out


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}


def test_two_worker_processes_give_the_serial_result(serial, tmp_path):
    grid, reference = serial
    out = tmp_path / "local"
    subprocess.run(
        _cli("--grid", str(grid), "--out", str(out), "--workers", "2", "--quiet"),
        check=True,
        env=_env(),
        capture_output=True,
    )
    pd.testing.assert_frame_equal(
        pd.read_parquet(out / "summary.parquet"), pd.read_parquet(reference / "summary.parquet")
    )
    pd.testing.assert_frame_equal(read_sweep_rollers(out), read_sweep_rollers(reference))


def test_sigkill_part_way_then_rerun_equals_an_uninterrupted_run(serial, tmp_path):
    grid, reference = serial
    out = tmp_path / "killed"
    cmd = _cli("--grid", str(grid), "--out", str(out), "--workers", "2", "--quiet")
    # The run stops for good once 3 points are in the ledger (a point is finished once recorded
    # there), its workers still running: the kill always finds it there.
    env = pausing_env(tmp_path / "hook", "mqr_discover.sweep._store", "append_line", calls=3)
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stderr=subprocess.PIPE, text=True)
    wait_until_paused(proc)
    os.killpg(proc.pid, signal.SIGKILL)  # the CLI process and its cluster, started above
    proc.wait()
    assert not (out / "summary.parquet").exists()
    with pytest.raises(ValueError, match="not a finished sweep"):
        read_sweep_rollers(out)
    rerun = subprocess.run(cmd, env=_env(), capture_output=True, text=True, check=True)
    assert rerun.stdout.startswith("9 points simulated, 3 skipped"), rerun.stdout
    pd.testing.assert_frame_equal(
        pd.read_parquet(out / "summary.parquet"), pd.read_parquet(reference / "summary.parquet")
    )
    pd.testing.assert_frame_equal(read_sweep_rollers(out), read_sweep_rollers(reference))
