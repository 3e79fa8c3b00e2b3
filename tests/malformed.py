"""Helpers of the malformed-input corpus (``tests/test_malformed*.py``).

Every refused input must give exit code 2, exactly one line on stderr starting with
``mqr-discover: error:``, no traceback, nothing left behind and no other file touched.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLI = "from mqr_discover.cli import main; main()"

#: The line a process paused by :func:`pausing_env` writes on its stderr.
PAUSED = "test hook: paused"

_PAUSE_HOOK = """\
import importlib, sys, time

_module = importlib.import_module({module!r})
_real = getattr(_module, {function!r})
_calls = 0


def _pausing(*args, **kwargs):
    global _calls
    out = _real(*args, **kwargs)
    _calls += 1
    if _calls == {calls}:
        sys.stderr.write({paused!r} + "\\n")
        sys.stderr.flush()
        while True:  # until a signal ends the process
            time.sleep(3600)
    return out


setattr(_module, {function!r}, _pausing)
"""


def pausing_env(directory: Path, module: str, function: str, calls: int) -> dict[str, str]:
    """The environment of a subprocess (and of every process it starts) in which
    ``module.function`` returns ``calls`` times, then stops for good after its last call,
    writing :data:`PAUSED` on stderr: a signal sent once that line is read always finds the run
    at that point, however loaded the machine (a ``sitecustomize`` module in ``directory``)."""
    directory.mkdir(parents=True, exist_ok=True)
    hook = _PAUSE_HOOK.format(module=module, function=function, calls=calls, paused=PAUSED)
    (directory / "sitecustomize.py").write_text(hook)
    path = os.pathsep.join([str(directory), str(ROOT), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path}


def wait_until_paused(proc: subprocess.Popen[str]) -> None:
    """Read ``proc``'s stderr up to the :data:`PAUSED` line (blocking: no clock to race)."""
    assert proc.stderr is not None
    lines = []
    for line in proc.stderr:
        if line.strip() == PAUSED:
            return
        lines.append(line)
    raise AssertionError(f"the process ended before its pause: {''.join(lines)}")


def snapshot(directory: Path) -> dict[str, tuple[int, int, int]]:
    """Every path under ``directory`` (hidden ones too) with its size, mtime and mode."""
    out = {}
    for path in sorted(directory.rglob("*")):
        st = path.lstat()
        out[str(path.relative_to(directory))] = (st.st_size, st.st_mtime_ns, st.st_mode)
    return out


def assert_one_line_error(err: str, *expected: str) -> str:
    """``err`` is one ``mqr-discover: error:`` line (no traceback) containing ``expected``."""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mqr-discover: error: "), err
    assert "Traceback" not in err
    for text in expected:
        assert text in lines[0], err
    return lines[0]


def cli_process(*args: str, **kwargs: object) -> subprocess.Popen[str]:
    """``mqr-discover ARGS`` in a real subprocess (for signals, limits and races)."""
    env = kwargs.pop("env", None) or {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.Popen(  # type: ignore[call-overload, no-any-return]
        [sys.executable, "-c", CLI, *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kwargs,
    )


def without_digests(directory: Path) -> Path:
    """Drop the files' digests from a dataset's manifest, as in a dataset written by an earlier
    version or by another tool: its tables are then checked on their content alone (with the
    digests, any change to a table is refused before those checks)."""
    path = directory / "manifest.json"
    manifest = json.loads(path.read_text())
    manifest.pop("files", None)
    path.write_text(json.dumps(manifest))
    return directory


def not_a_regular_file(kind: str, path: Path) -> tuple[Path, str]:
    """An input that is no regular file: ``fifo`` or ``directory`` made at ``path``, or
    ``device`` (``/dev/zero``, endless); with the words its refusal must contain."""
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "device":
        return Path("/dev/zero"), "is not a regular file"
    else:
        path.mkdir()
        return path, "is a directory"
    return path, "is not a regular file"
