"""The one rule for output paths, checked before any computation starts."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

import pandas as pd


def check_output(
    out: str | os.PathLike[str],
    *,
    force: bool,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
) -> Path:
    """Refuse an output that exists (without ``force``) or that is one of the inputs.

    Called before computing, so that a bad ``--out`` is reported at once rather than after
    the work; the atomic writers check again when they move the result into place.

    Raises
    ------
    FileExistsError
        ``out`` exists and ``force`` is false.
    ValueError
        ``out`` is, or contains, one of ``inputs`` (replacing it would delete the input).
    """
    out = Path(out)
    target = out.resolve()
    for given in inputs:
        if given is None:
            continue
        source = Path(given).resolve()
        if source == target or target in source.parents:
            raise ValueError(f"the output {out} would replace the input {given}")
    if out.exists() and not force:
        raise FileExistsError(f"{out} already exists (use --force to replace it)")
    return out


def write_csv(table: pd.DataFrame, out: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Write ``table`` to the CSV file ``out`` atomically (a temporary sibling, then rename)."""
    out = check_output(out, force=force)
    if out.is_dir():
        raise ValueError(f"{out} is a directory, not a CSV file")
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent)
    try:
        with os.fdopen(fd, "w", newline="") as handle:
            table.to_csv(handle, index=False)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
