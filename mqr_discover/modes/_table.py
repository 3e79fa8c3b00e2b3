"""Mode counts per (field, frequency) block, with Wilson intervals of each mode's fraction."""

from __future__ import annotations

import pandas as pd

from reference_model import MODE_NAMES

from .._stats import fraction_interval

#: Columns of ``rollers.parquet`` that the mode outputs read.
MODE_INPUT_COLUMNS = (
    "roller_id",
    "frequency_hz",
    "field_mT",
    "label",
    "mode",
    "mean_speed_um_s",
    "speed_minima",
    "stops",
    "sharp_turns",
    "total_turning_deg",
    "reversals_per_period",
    "drift_fraction",
)

#: The initial conditions of ``rollers.parquet`` that the modes figure simulates again, read
#: for its few example rollers only.
MODE_EXAMPLE_COLUMNS = ("v0_um_s", "m0_x_Am2", "m0_y_Am2", "m0_z_Am2", "psi_deg")


def mode_table(rollers: pd.DataFrame, confidence: float = 0.95) -> pd.DataFrame:
    """Counts of each mode per (field, frequency), with each mode's percentage of the block
    and its Wilson interval.

    Parameters
    ----------
    rollers : DataFrame
        ``rollers.parquet`` rows: ``field_mT``, ``frequency_hz``, ``mode``.
    confidence : float
        Level of the intervals.

    Returns
    -------
    DataFrame
        ``field_mT, frequency_hz, total``, then per mode ``<mode>`` (count), ``<mode>_pct``,
        ``<mode>_low_pct``, ``<mode>_high_pct``.
    """
    modes = rollers["mode"]
    if not isinstance(modes.dtype, pd.CategoricalDtype) or list(modes.cat.categories) != list(
        MODE_NAMES
    ):  # a categorical column as read is used as it is: a copy as strings costs a row each
        modes = pd.Categorical(modes.astype(str), categories=list(MODE_NAMES))
    frame = pd.DataFrame(
        {"field_mT": rollers["field_mT"], "frequency_hz": rollers["frequency_hz"], "mode": modes}
    )
    counts = (
        frame.groupby(["field_mT", "frequency_hz", "mode"], observed=False)
        .size()
        .unstack("mode")
        .reindex(columns=list(MODE_NAMES), fill_value=0)
    )
    counts = counts[counts.sum(axis=1) > 0]
    table = counts.reset_index()
    table.columns.name = None
    total = counts.sum(axis=1).to_numpy()
    table.insert(2, "total", total)
    for mode in MODE_NAMES:
        k = table[mode].to_numpy()
        low, high = fraction_interval(k, total, confidence)
        table[f"{mode}_pct"] = 100.0 * k / total
        table[f"{mode}_low_pct"] = 100.0 * low
        table[f"{mode}_high_pct"] = 100.0 * high
    return table


def format_mode_table(table: pd.DataFrame) -> str:
    """The counts of :func:`mode_table` as a Markdown table (one row per block)."""
    fields = table["field_mT"].nunique() > 1
    head = (["B0 [mT]"] if fields else []) + ["f [Hz]", *MODE_NAMES, "total"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, row in table.iterrows():
        cells = ([f"{row['field_mT']:g}"] if fields else []) + [f"{row['frequency_hz']:g}"]
        cells += [f"{int(row[m])} ({row[f'{m}_pct']:.1f} %)" for m in MODE_NAMES]
        cells.append(f"{int(row['total'])}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
