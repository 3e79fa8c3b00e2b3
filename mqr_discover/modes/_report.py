"""The mode outputs of a campaign directory: ``modes.csv``, ``modes_comparison.json`` /
``.md`` and ``modes.png``, written by ``generate`` beside ``rollers.parquet``."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from reference_model import (
    InitialConditions,
    RollerParameters,
    SimulationSettings,
    simulate_trajectories,
)

from .._io import write_json
from ._comparison import compare_modes
from ._table import MODE_EXAMPLE_COLUMNS, MODE_INPUT_COLUMNS, format_mode_table, mode_table

#: Files of the mode outputs.
MODES_TABLE_FILE = "modes.csv"
MODES_COMPARISON_FILE = "modes_comparison.json"
MODES_COMPARISON_MD = "modes_comparison.md"
MODES_FIGURE_FILE = "modes.png"


def pick_mode_examples(rollers: pd.DataFrame) -> pd.DataFrame:
    """One example per (frequency, mode): the lowest roller id (reproducible)."""
    rows = rollers.sort_values("roller_id", kind="stable")
    return rows.groupby(["frequency_hz", "mode"], observed=True, sort=True).head(1)


def comparison_markdown(entries: list[dict[str, Any]], table: pd.DataFrame) -> str:
    """The text of ``modes_comparison.md``."""
    lines = [
        "# Trajectory modes and speeds: the paper against the simulation",
        "",
        "Modes per docs/modes.md; statuses as in paper_comparison.md.",
        "",
        "| statement | paper | status | reason |",
        "|---|---|---|---|",
    ]
    for e in entries:
        reason = e["reason"].replace("|", "/")
        lines.append(f"| {e['label']} | {e['paper']} | **{e['status']}** | {reason} |")
    lines += ["", "## Modes per frequency", "", format_mode_table(table), ""]
    return "\n".join(lines)


#: Rows per batch of :func:`_read_columns`.
ROW_BATCH = 65_536


def _read_columns(
    path: Path, columns: tuple[str, ...], filters: list[tuple[str, str, Any]] | None = None
) -> pd.DataFrame:
    """Columns of a Parquet file as a DataFrame, numeric ones filled batch by batch into arrays
    of their final size (a campaign's roller table can be most of the memory a run needs; a
    whole-table read holds it about three times at its peak). ``filters``: a few rows only,
    read whole."""
    if filters is not None:
        return pq.read_table(path, columns=list(columns), filters=filters).to_pandas()
    file = pq.ParquetFile(path)
    schema = file.schema_arrow
    numeric = [
        c
        for c in columns
        if pa.types.is_integer(schema.field(c).type) or pa.types.is_floating(schema.field(c).type)
    ]
    n = file.metadata.num_rows
    arrays = {c: np.empty(n, dtype=schema.field(c).type.to_pandas_dtype()) for c in numeric}
    start = 0
    for batch in file.iter_batches(columns=numeric, batch_size=ROW_BATCH):
        stop = start + batch.num_rows
        for c in numeric:
            arrays[c][start:stop] = batch.column(c).to_numpy()
        start = stop
    others = [c for c in columns if c not in arrays]  # labels and modes: categorical, small
    rest = pd.read_parquet(path, columns=others) if others else pd.DataFrame(index=range(n))
    return pd.DataFrame({c: arrays[c] if c in arrays else rest[c] for c in columns}, copy=False)


def write_mode_outputs(
    directory: str | os.PathLike[str],
    params: RollerParameters,
    settings: SimulationSettings,
    *,
    model: str = "this campaign",
    figure: bool = True,
) -> dict[str, Path]:
    """Write the mode table, the paper's mode statements and the modes figure of the
    campaign in ``directory`` (read from its ``rollers.parquet``).

    Parameters
    ----------
    directory : path
        A dataset directory being written (with ``rollers.parquet``).
    params, settings :
        The campaign's, to simulate the figure's example trajectories.
    model : str
        The campaign's name in ``modes_comparison.json``.
    figure : bool
        Draw ``modes.png``.

    Returns
    -------
    dict
        File name -> path of what was written.
    """
    directory = Path(directory)
    rollers = _read_columns(directory / "rollers.parquet", MODE_INPUT_COLUMNS)
    table = mode_table(rollers)
    written = {}
    path = directory / MODES_TABLE_FILE
    table.to_csv(path, index=False)
    written[MODES_TABLE_FILE] = path
    entries = compare_modes(rollers, model=model)
    written[MODES_COMPARISON_FILE] = write_json(directory / MODES_COMPARISON_FILE, entries)
    path = directory / MODES_COMPARISON_MD
    path.write_text(comparison_markdown(entries, table), encoding="utf-8")
    written[MODES_COMPARISON_MD] = path
    if figure and rollers["field_mT"].nunique() == 1:
        from ._figure import plot_modes

        examples = pick_mode_examples(rollers)
        ids = examples["roller_id"].to_numpy(np.int64)
        initial_columns = _read_columns(
            directory / "rollers.parquet",
            ("roller_id", *MODE_EXAMPLE_COLUMNS),
            filters=[("roller_id", "in", ids.tolist())],
        )
        examples = examples.merge(initial_columns, on="roller_id", how="left", validate="1:1")
        trajectories = None
        if len(examples):
            initial = InitialConditions.from_arrays(
                frequency_hz=examples["frequency_hz"].to_numpy(np.float64),
                field_mT=float(rollers["field_mT"].iloc[0]),
                m0_Am2=examples[["m0_x_Am2", "m0_y_Am2", "m0_z_Am2"]].to_numpy(np.float64),
                v0_um_s=examples["v0_um_s"].to_numpy(np.float64),
                psi_deg=examples["psi_deg"].to_numpy(np.float64),
                roller_id=examples["roller_id"].to_numpy(np.int64),
            )
            trajectories = simulate_trajectories(initial, params, settings)
        path = directory / MODES_FIGURE_FILE
        plot_modes(table, examples, trajectories, path)
        written[MODES_FIGURE_FILE] = path
    return written
