"""Provenance: what every output records about the code and machine that wrote it.

One place for the package version (the installed distribution's, from ``pyproject.toml``), the
time stamp, the command line and the environment (Python, platform, the versions of the
packages that can change a number, the git commit).
"""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import platform
import subprocess
from pathlib import Path
from typing import Any

import reference_model

#: Name of the distribution, as written in every output.
PACKAGE = "mqr-discover"


def package_version() -> str:
    """The version of the installed ``mqr-discover`` (:data:`reference_model.__version__`)."""
    return reference_model.__version__


def utc_now() -> str:
    """The current time, ISO 8601 in UTC to the second (``created_utc`` of every output)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


#: Distributions whose versions a manifest records (those that can change a number).
RECORDED_PACKAGES = (
    "numpy",
    "scipy",
    "numba",
    "pandas",
    "pyarrow",
    "pysindy",
    "scikit-learn",
    "skops",
)


def environment() -> dict[str, str | None]:
    """Python, platform, package versions and the git commit of this code, where there is one."""
    env: dict[str, str | None] = {
        "python": platform.python_version(),
        "platform": platform.platform(),
    }
    for name in RECORDED_PACKAGES:
        try:
            env[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            env[name] = None
    env["git_commit"] = _git_commit()
    return env


def run_provenance() -> dict[str, Any]:
    """What an output records of the run that made it, read once when it runs: the package
    version, the time (UTC) and the environment."""
    return {"version": package_version(), "created_utc": utc_now(), "environment": environment()}


def _git_commit() -> str | None:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip()
    return commit if out.returncode == 0 and len(commit) == 40 else None
