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
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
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
