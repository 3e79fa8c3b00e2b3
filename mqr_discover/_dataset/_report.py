"""Text of a dataset's label counts."""

from __future__ import annotations

import pandas as pd


def format_counts(counts: pd.DataFrame) -> str:
    """The per-frequency label table printed at the end of ``generate``."""
    table = counts.copy()
    total = table[["regular", "anomalous", "straight", "total"]].sum()
    show_field = table["field_mT"].nunique() > 1
    lines = []
    head = f"{'B0 [mT]':>8} " if show_field else ""
    head += (
        f"{'f [Hz]':>7} {'regular':>9} {'anomalous':>10} {'straight':>9} {'total':>8} {'anom %':>7}"
    )
    lines.append(head)
    for row in table.itertuples(index=False):
        line = f"{row.field_mT:8.2f} " if show_field else ""
        line += (
            f"{row.frequency_hz:7.2f} {row.regular:9d} {row.anomalous:10d} {row.straight:9d} "
            f"{row.total:8d} {row.anomalous_pct:7.2f}"
        )
        lines.append(line)
    pct = 100.0 * total["anomalous"] / total["total"]
    line = f"{'':8} " if show_field else ""
    line += (
        f"{'all':>7} {total['regular']:9d} {total['anomalous']:10d} {total['straight']:9d} "
        f"{total['total']:8d} {pct:7.2f}"
    )
    lines.append(line)
    return "\n".join(lines)
