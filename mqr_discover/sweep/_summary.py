"""The table of ``summary.parquet``: label counts per point and the anomalous fraction with
its interval (``mqr_discover._stats.fraction_interval``, the package's one method)."""

from __future__ import annotations

from collections.abc import Mapping

import pandas as pd

from reference_model import LABEL_NAMES

from .._stats import CONFIDENCE, fraction_interval
from ._grid import SweepGrid
from ._points import flat_value
from ._store import POINTS, Partition, partition_name


def summary_frame(grid: SweepGrid, partitions: Mapping[int, Partition]) -> pd.DataFrame:
    """The table of ``summary.parquet``: one row per point, in ``point_id`` order.

    Parameters
    ----------
    grid : SweepGrid
    partitions : mapping of point id to Partition
        Every point's finished partition (its label counts).

    Returns
    -------
    DataFrame
        Columns ``point_id``, ``block``, one column per parameter the points set (ranges as
        ``_low``/``_high``), ``n_rollers``, ``n_regular``, ``n_anomalous``, ``n_straight``,
        ``anomalous_fraction`` and its Wilson score interval ``anomalous_low`` /
        ``anomalous_high`` (coverage ``CONFIDENCE``), and ``file`` (the point's partition,
        relative to the sweep directory).
    """
    records = []
    for point in grid.points():
        record: dict[str, object] = {"point_id": point.point_id, "block": point.block}
        for name, value in point.values:
            record.update(flat_value(name, value))
        counts = partitions[point.point_id].counts
        record["n_rollers"] = partitions[point.point_id].rows
        record.update({f"n_{name}": counts[name] for name in LABEL_NAMES})
        record["file"] = f"{POINTS}/{partition_name(point.point_id)}"
        records.append(record)
    frame = pd.DataFrame.from_records(records)
    k, n = frame["n_anomalous"].to_numpy(), frame["n_rollers"].to_numpy()
    frame.insert(frame.columns.get_loc("file"), "anomalous_fraction", k / n)
    low, high = fraction_interval(k, n, CONFIDENCE)
    frame.insert(frame.columns.get_loc("file"), "anomalous_low", low)
    frame.insert(frame.columns.get_loc("file"), "anomalous_high", high)
    return frame
