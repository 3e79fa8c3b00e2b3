"""Writing a table as a CSV file atomically (the output rules are
:func:`reference_model.check_output` and :func:`reference_model.atomic_file`)."""

from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from ._io import atomic_file, check_output


def write_csv(
    table: pd.DataFrame,
    out: str | os.PathLike[str],
    *,
    force: bool = False,
    input_paths: list[str | os.PathLike[str] | None] | None = None,
) -> Path:
    """Write ``table`` to the CSV file ``out`` atomically (a temporary sibling, then rename)."""
    inputs = input_paths or []
    check_output(out, force=force, input_paths=inputs, directory=False)
    with atomic_file(out, force=force, input_paths=inputs) as staging:
        table.to_csv(staging, index=False)
    return Path(out)
