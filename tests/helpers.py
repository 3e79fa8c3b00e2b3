"""Helpers shared by the test modules."""

from __future__ import annotations

from mqr_discover._cli import main


def run_cli(*args: str) -> int:
    """Run ``mqr-discover ARGS`` in-process; return its exit code."""
    try:
        main(list(args))
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0
