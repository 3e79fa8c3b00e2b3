"""Hostile and careless outputs: --force over foreign files or the input, races, signals,
leftovers, long names, read-only and full file systems, permissions."""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from helpers import run_cli as run
from malformed import (
    assert_one_line_error,
    cli_process,
    pausing_env,
    snapshot,
    wait_until_paused,
)

from mqr_discover._io import MARKER, atomic_directory, atomic_file, remove_stale_staging

TINY = ["--preset", "quick", "--n-per-frequency", "10", "--duration", "0.5", "--quiet"]


@pytest.fixture(scope="module")
def paused(tmp_path_factory) -> dict[str, str]:
    """A ``generate`` that stops for good once its rollers are written, its output still staged
    (so a signal can never arrive after the run has finished)."""
    hook = tmp_path_factory.mktemp("hook")
    return pausing_env(hook, "mqr_discover.campaign._run", "_example_trajectories", calls=1)


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("data") / "d"
    assert run("generate", *TINY, "--out", str(out)) == 0
    return out


def refused(capsys, *expected: str) -> str:
    return assert_one_line_error(capsys.readouterr().err, *expected)


def test_force_keeps_a_directory_this_tool_did_not_write(tmp_path, capsys):
    d = tmp_path / "d"
    d.mkdir()
    (d / "thesis.tex").write_text("x")
    before = snapshot(tmp_path)
    assert run("generate", *TINY, "--out", str(d), "--force") == 2
    refused(capsys, "not written by mqr-discover")
    assert snapshot(tmp_path) == before


def test_force_replaces_what_this_tool_wrote(dataset, tmp_path):
    out = tmp_path / "d"
    shutil.copytree(dataset, out)
    assert run("generate", *TINY, "--seed", "5", "--out", str(out), "--force") == 0
    assert (out / MARKER).is_file() and '"seed": 5' in (out / "manifest.json").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d"]


def test_force_never_replaces_the_commands_own_input(dataset, tmp_path, capsys):
    data = tmp_path / "d"
    shutil.copytree(dataset, data)
    before = snapshot(tmp_path)
    rollers = str(data / "rollers.parquet")
    assert run("generate", "--initial-conditions", rollers, "--out", str(data), "--force") == 2
    refused(capsys, "would replace this command's input")
    assert run("predict-anomaly", "--data", str(data), "--out", str(data), "--force") == 2
    refused(capsys, "would replace this command's input")
    assert run("fit-sindy", "--data", str(data), "--out", str(data), "--force") == 2
    refused(capsys, "would replace this command's input")
    assert snapshot(tmp_path) == before


def test_out_dot_is_refused_and_leaves_nothing(tmp_path, capsys, monkeypatch):
    (tmp_path / "here").mkdir()
    monkeypatch.chdir(tmp_path / "here")
    for out in (".", "..", "../here"):
        for force in ([], ["--force"]):
            assert run("generate", *TINY, "--out", out, *force) == 2
            refused(capsys, "give the name of a new directory")
    assert [p.name for p in tmp_path.iterdir()] == ["here"]
    assert list((tmp_path / "here").iterdir()) == []


def test_long_output_names(tmp_path, capsys):
    out = tmp_path / ("n" * 245)
    assert run("generate", *TINY, "--out", str(out)) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]
    assert run("generate", *TINY, "--out", str(tmp_path / ("n" * 300))) == 2
    refused(capsys, "300 bytes long")


def test_parent_that_is_a_file(tmp_path, capsys):
    (tmp_path / "f").write_text("x")
    before = snapshot(tmp_path)
    assert run("generate", *TINY, "--out", str(tmp_path / "f" / "d")) == 2
    refused(capsys, "is not a directory")
    assert snapshot(tmp_path) == before


@pytest.fixture
def read_only_dir(tmp_path):
    """A directory nobody, not even root, can write in (immutable attribute or mode 555)."""
    ro = tmp_path / "ro"
    ro.mkdir()
    if os.geteuid() != 0:
        ro.chmod(0o555)
        yield ro
        ro.chmod(0o755)
        return
    if shutil.which("chattr") is None:
        pytest.skip("no chattr to make a directory read-only for root")
    if subprocess.run(["chattr", "+i", str(ro)], capture_output=True).returncode != 0:
        pytest.skip("this file system has no immutable attribute")
    try:
        yield ro
    finally:
        subprocess.run(["chattr", "-i", str(ro)], check=True)


def test_read_only_parent_is_found_before_computing(read_only_dir, dataset, capsys, no_simulation):
    assert run("generate", "--preset", "paper", "--quiet", "--out", str(read_only_dir / "d")) == 2
    refused(capsys, "cannot write in")
    assert run("predict-anomaly", "--data", str(dataset), "--out", str(read_only_dir / "m")) == 2
    refused(capsys, "cannot write in")
    assert list(read_only_dir.iterdir()) == []


def test_full_disk_is_one_line_and_leaves_nothing(tmp_path):
    def small_files() -> None:  # like `ulimit -f 1`: files of at most 1 KiB
        resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))

    proc = cli_process("generate", *TINY, "--out", str(tmp_path / "d"), preexec_fn=small_files)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 2
    assert_one_line_error(err, f"[Errno 27] File too large: {tmp_path / 'd'}")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("code", "reason"), [(28, "No space left on device"), (27, "File too large")]
)
def test_a_write_that_fails_names_the_output(tmp_path, capsys, monkeypatch, code, reason):
    """A full disk said "[Errno 28] Error writing bytes to file. Detail: ...", without a path."""
    import pyarrow.parquet as pq

    def full(self, *args, **kwargs):
        raise OSError(code, f"Error writing bytes to file. Detail: [errno {code}] {reason}")

    monkeypatch.setattr(pq.ParquetWriter, "write_table", full)
    assert run("generate", *TINY, "--out", str(tmp_path / "d")) == 2
    refused(capsys, f"[Errno {code}] {reason}: {tmp_path / 'd'}")
    assert list(tmp_path.iterdir()) == []


def test_prediction_out_that_is_a_directory_or_the_input(tmp_path, capsys):
    (tmp_path / "p").mkdir()
    ic = tmp_path / "ic.csv"
    pd.DataFrame(
        {
            "frequency_hz": [1.0],
            "m0_x_Am2": [1e-11],
            "m0_y_Am2": [0.0],
            "m0_z_Am2": [0.0],
            "v0_um_s": [50.0],
            "psi_deg": [0.0],
        }
    ).to_csv(ic, index=False)
    model = tmp_path / "model.skops"
    model.write_bytes(b"not read: the output is checked first")
    before = snapshot(tmp_path)
    args = ["predict-anomaly", "--model", str(model), "--initial-conditions", str(ic)]
    assert run(*args, "--out", str(tmp_path / "p"), "--force") == 2
    refused(capsys, "is not a regular file")
    assert run(*args, "--out", str(ic), "--force") == 2
    refused(capsys, "would replace this command's input")
    assert snapshot(tmp_path) == before


def test_outputs_follow_the_umask(tmp_path):
    old = os.umask(0o027)
    try:
        with atomic_directory(tmp_path / "d") as staging:
            (staging / "x.txt").write_text("x")
        with atomic_file(tmp_path / "f.csv") as staging_file:
            staging_file.write_text("x")
    finally:
        os.umask(old)
    assert (tmp_path / "d").stat().st_mode & 0o777 == 0o750
    assert (tmp_path / "d" / "x.txt").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "f.csv").stat().st_mode & 0o777 == 0o640


def test_an_error_inside_leaves_nothing_and_keeps_the_old_output(dataset, tmp_path):
    out = tmp_path / "d"
    shutil.copytree(dataset, out)
    before = snapshot(tmp_path)
    with pytest.raises(RuntimeError), atomic_directory(out, force=True) as staging:
        (staging / "half.parquet").write_text("x")
        raise RuntimeError("disk on fire")
    assert snapshot(tmp_path) == before


def _dead_pid() -> int:
    pid = 4_000_000
    while True:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return pid
        except PermissionError:
            pass
        pid += 1


def test_stale_staging_of_dead_runs_is_removed(tmp_path):
    from mqr_discover._io._atomic import _HOST

    stale = tmp_path / f".d.{_HOST}-{_dead_pid()}-0123abcd.partial"
    stale.mkdir()
    (stale / MARKER).write_text("x")
    (stale / "rollers.parquet").write_bytes(b"0" * 1000)
    alive = tmp_path / f".d.{_HOST}-{os.getpid()}-0123abcd.partial"  # a running process: kept
    alive.mkdir()
    (alive / MARKER).write_text("x")
    foreign = tmp_path / f".d.{_HOST}-{_dead_pid()}-4567abcd.partial"  # no marker: kept
    foreign.mkdir()
    other_host = (
        tmp_path / f".d.{'f' if _HOST[0] != 'f' else 'e'}{_HOST[1:]}-{_dead_pid()}-89abcdef.partial"
    )
    other_host.mkdir()
    (other_host / MARKER).write_text("x")  # its pid may be alive on that host: kept
    stale_csv = tmp_path / f".p.csv.{_HOST}-{_dead_pid()}-0123abcd.partial"
    stale_csv.write_text("roller_id\n")
    assert sorted(remove_stale_staging(tmp_path)) == sorted([stale, stale_csv])
    kept = [alive.name, foreign.name, other_host.name]
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(kept)


def _staging(parent: Path) -> Path:
    (found,) = [p for p in parent.iterdir() if p.name.endswith(".partial")]
    assert (found / "rollers.parquet").exists()
    return found


def test_sigterm_cleans_up(tmp_path, paused):
    proc = cli_process("generate", *TINY, "--out", str(tmp_path / "d"), env=paused)
    wait_until_paused(proc)
    _staging(tmp_path)
    proc.send_signal(signal.SIGTERM)
    assert proc.stderr is not None
    line = proc.stderr.readline()  # written once the staging directory is gone
    _, rest = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM
    assert line.strip() == "mqr-discover: terminated (SIGTERM); partial output removed"
    assert rest == ""
    assert list(tmp_path.iterdir()) == []  # how fast: bench/robustness.py


def _default_sigint() -> None:  # a child of a shell's background job would ignore SIGINT
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_mid_run_is_one_line_and_exit_130(tmp_path, paused):
    """Ctrl-C went through click: an empty line, "aborted", exit code 1."""
    out = str(tmp_path / "d")
    proc = cli_process("generate", *TINY, "--out", out, env=paused, preexec_fn=_default_sigint)
    wait_until_paused(proc)
    _staging(tmp_path)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert err == "mqr-discover: interrupted (Ctrl-C); partial output removed\n"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("module", ["click", "reference_model", "threading"])
def test_ctrl_c_while_the_modules_are_imported_is_one_line_and_exit_130(module):
    """A Ctrl-C during the imports at start-up was a traceback: the console entry point now
    imports the command line inside its handler. The signal arrives as ``module`` is imported."""
    code = (
        "import builtins, os, signal\n"
        "real = builtins.__import__\n"
        "def imp(name, *args, **kwargs):\n"
        f"    if name == {module!r}:\n"
        "        os.kill(os.getpid(), signal.SIGINT)\n"
        "    return real(name, *args, **kwargs)\n"
        "builtins.__import__ = imp\n"
        "from mqr_discover.cli import entry_point\n"
        "entry_point()\n"
    )
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.run(
        [sys.executable, "-c", code, "--version"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
        preexec_fn=_default_sigint,
    )
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr == "mqr-discover: interrupted (Ctrl-C) while starting\n"
    assert proc.stdout == ""


def test_sigkill_leftovers_are_removed_by_the_next_run(tmp_path, paused):
    proc = cli_process("generate", *TINY, "--out", str(tmp_path / "d"), env=paused)
    wait_until_paused(proc)
    staging = _staging(tmp_path)
    proc.kill()
    proc.communicate(timeout=60)
    assert staging.exists()  # nothing can clean up after SIGKILL...
    assert run("generate", *TINY, "--out", str(tmp_path / "e")) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e"]  # ...but the next run does


def test_two_runs_to_the_same_output_do_not_both_succeed(tmp_path):
    out = str(tmp_path / "r")
    args = ["--preset", "quick", "--n-per-frequency", "2000", "--duration", "2", "--quiet"]
    first = cli_process("generate", *args, "--seed", "1", "--out", out)
    second = cli_process("generate", *args, "--seed", "2", "--out", out)
    results = [(p.wait(timeout=300), p.communicate()[1]) for p in (first, second)]
    codes = sorted(code for code, _ in results)
    assert codes == [0, 2], results
    line = assert_one_line_error(next(err for code, err in results if code == 2))
    assert "another run" in line or "already exists" in line  # at the end, or at the start
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_the_existence_check_holds_at_the_moment_of_the_rename(tmp_path):
    """Both runs start before either has finished: the one that finishes second fails."""
    out = tmp_path / "r"
    with pytest.raises(FileExistsError, match="another run"), atomic_directory(out) as slow:
        (slow / "seed").write_text("1")
        with atomic_directory(out) as fast:
            (fast / "seed").write_text("2")
    assert (out / "seed").read_text() == "2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]


def test_a_full_disk_under_a_growing_output_names_the_file(tmp_path, monkeypatch):
    """A sweep's ledger and partitions (written in place) said ENOSPC without a path."""
    from mqr_discover._io import _durable

    def full(fd, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(_durable.os, "write", full)
    for write, path in (
        (lambda p: _durable.append_line(p, "x"), tmp_path / "ledger.jsonl"),
        (lambda p: _durable.replace_file(p, b"x"), tmp_path / "point.parquet"),
    ):
        with pytest.raises(OSError, match="No space left on device") as info:
            write(path)
        assert info.value.errno == 28 and info.value.filename == str(path)
    assert [p.name for p in tmp_path.iterdir()] == ["ledger.jsonl"]  # the staging file removed
