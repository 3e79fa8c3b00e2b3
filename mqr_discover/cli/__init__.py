"""The ``mqr-discover`` command line: each subcommand parses and validates its options, then
calls one library function and prints what it returns.

Errors are handled here, once: an :class:`~reference_model.InputError` (bad input) or a refused
output is one line on stderr with exit code 2; a failing file system one line with exit code 2;
any other exception is a bug, reported as such on one line with exit code 1 (set
``MQR_DISCOVER_TRACEBACK=1`` to see the traceback). Every file a command reads is recorded
(:func:`mqr_discover._io.reading_inputs`), so that no output replaces one of them.

Heavy libraries (pysindy, scikit-learn, dask) are imported inside the subcommand that needs
them, so that ``generate`` starts fast.

A Ctrl-C at any moment, also while the modules are imported at start-up, is one line on stderr
and exit code 130, never a traceback: :func:`entry_point` imports nothing before it can catch
it, and the command group and :func:`main` (in ``_main``) are loaded on first use.
"""

from __future__ import annotations

import sys
from typing import Any

#: Names loaded from ``_main`` on first use.
_LAZY = ("EXIT_INTERNAL_ERROR", "EXIT_INTERRUPTED", "INTERRUPTED", "cli", "main")


def entry_point() -> None:
    """The ``mqr-discover`` executable: ``_main.entry_point``, imported inside the handler of
    Ctrl-C."""
    try:
        from ._main import entry_point as run
    except KeyboardInterrupt:
        sys.stderr.write("mqr-discover: interrupted (Ctrl-C) while starting\n")
        sys.exit(130)
    run()


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from . import _main

        return getattr(_main, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["entry_point", *_LAZY]
