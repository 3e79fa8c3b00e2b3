"""The mode outputs of a campaign directory: ``modes.csv``, ``modes_comparison.json`` /
``.md`` and ``modes.png``, written by ``generate`` beside ``rollers.parquet``."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reference_model import (
    InitialConditions,
    RollerParameters,
    SimulationSettings,
    simulate_trajectories,
)

from .._io import write_json
from ._comparison import compare_modes
from ._table import MODE_INPUT_COLUMNS, format_mode_table, mode_table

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
    rollers = pd.read_parquet(directory / "rollers.parquet", columns=list(MODE_INPUT_COLUMNS))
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
