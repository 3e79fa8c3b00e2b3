"""The inputs of the operation under way, so that no output ever replaces one of them."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path

#: Files read as inputs during the current operation (see :func:`reading_inputs`).
_INPUTS: ContextVar[set[Path] | None] = ContextVar("mqr_discover_inputs", default=None)


@contextmanager
def reading_inputs() -> Iterator[set[Path]]:
    """Record every input file checked by :func:`~mqr_discover._io.input_file` until the block
    ends; outputs written meanwhile refuse to replace a directory that holds one of them.

    Yields the set of resolved paths read so far (it grows as the block runs).
    """
    inputs: set[Path] = set()
    token = _INPUTS.set(inputs)
    try:
        yield inputs
    finally:
        _INPUTS.reset(token)


def register_input(path: str | os.PathLike[str]) -> None:
    """Note ``path`` as an input of the current operation (no-op outside
    :func:`reading_inputs`)."""
    inputs = _INPUTS.get()
    if inputs is not None:
        inputs.add(Path(os.path.realpath(path)))


def inputs_read() -> frozenset[Path]:
    """The resolved paths noted by :func:`register_input` in the current operation."""
    return frozenset(_INPUTS.get() or ())


@contextmanager
def own_files() -> Iterator[None]:
    """Reads in this block are not inputs: an output that is continued in place (a resumed
    sweep reads its own manifest, ledger and partitions) may be written again."""
    token = _INPUTS.set(None)
    try:
        yield
    finally:
        _INPUTS.reset(token)
