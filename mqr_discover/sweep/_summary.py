"""Per-point label counts and the anomalous fraction with its binomial (Wilson) interval."""

from __future__ import annotations

from statistics import NormalDist

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from reference_model import LABEL_NAMES

from ._grid import SweepGrid
from ._points import flat_value

#: Coverage of the interval on the anomalous fraction.
CONFIDENCE = 0.95


def wilson_interval(
    k: ArrayLike, n: ArrayLike, confidence: float = CONFIDENCE
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Wilson score interval of a binomial proportion.

    Parameters
    ----------
    k, n : array_like of int
        Successes and trials (n >= 1), same shape.
    confidence : float
        Two-sided coverage, e.g. 0.95.

    Returns
    -------
    low, high : ndarray of float
        Bounds of the proportion, in [0, 1].
    """
    k = np.asarray(k, dtype=np.float64)
    n = np.asarray(n, dtype=np.float64)
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p = k / n
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z * np.sqrt(p * (1 - p) / n + z**2 / (4 * n**2)) / (1 + z**2 / n)
    return np.clip(centre - half, 0.0, 1.0), np.clip(centre + half, 0.0, 1.0)


def point_counts(rows: pd.DataFrame) -> dict[str, int]:
    """Rollers of each label in one point's rows: ``{"n_regular": .., ..., "n_rollers": ..}``."""
    labels = rows["label"].astype(str).to_numpy()
    counts = {f"n_{name}": int(np.count_nonzero(labels == name)) for name in LABEL_NAMES}
    counts["n_rollers"] = len(labels)
    return counts


def summary_frame(grid: SweepGrid, counts: dict[int, dict[str, int]]) -> pd.DataFrame:
    """The table of ``summary.parquet``: one row per point, in ``point_id`` order.

    Columns: ``point_id``, ``block``, one column per parameter the points set (ranges as
    ``_low``/``_high``), ``n_rollers``, ``n_regular``, ``n_anomalous``, ``n_straight``,
    ``anomalous_fraction`` and its Wilson interval ``anomalous_low`` / ``anomalous_high``
    (coverage :data:`CONFIDENCE`), and ``file`` (the point's partition, relative to the sweep
    directory).
    """
    records = []
    for point in grid.points():
        record: dict[str, object] = {"point_id": point.point_id, "block": point.block}
        for name, value in point.values:
            record.update(flat_value(name, value))
        record.update(counts[point.point_id])
        record["file"] = f"points/{partition_name(point.point_id)}"
        records.append(record)
    frame = pd.DataFrame.from_records(records)
    k, n = frame["n_anomalous"].to_numpy(), frame["n_rollers"].to_numpy()
    frame.insert(frame.columns.get_loc("file"), "anomalous_fraction", k / n)
    low, high = wilson_interval(k, n)
    frame.insert(frame.columns.get_loc("file"), "anomalous_low", low)
    frame.insert(frame.columns.get_loc("file"), "anomalous_high", high)
    return frame


def partition_name(point_id: int) -> str:
    """File name of a point's per-roller rows inside ``points/``."""
    return f"point-{point_id:06d}.parquet"
