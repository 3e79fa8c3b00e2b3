"""One grid point: its rollers (seeded by its (field, frequency) block) and their simulation."""

from __future__ import annotations

import numpy as np
import pandas as pd

from reference_model import InitialConditions, rollers_frame, simulate

from ._grid import RANGE_AXES, AxisValue, Point, SweepGrid

#: Columns that identify the point in every per-roller row, before the rows of the dataset.
POINT_COLUMN = "point_id"


def point_initial_conditions(grid: SweepGrid, point: Point) -> InitialConditions:
    """The rollers of ``point``.

    They are block ``point.block`` of :meth:`SweepGrid.design`, drawn from
    ``SeedSequence(grid.seed, spawn_key=(point.block,))``: they depend on the seed and on the
    point's (field, frequency) only, never on the scheduling. Points that differ only in
    mobility, dt, speed or moment range share the same uniform draws (common random numbers),
    so differences between them are not blurred by sampling noise; a speed or moment range maps
    the same uniforms onto its own interval.
    """
    return grid.design(point).sample_block(grid.seed, point.block)


def simulate_point(grid: SweepGrid, point: Point, *, n_threads: int = 1) -> pd.DataFrame:
    """Simulate the rollers of ``point`` and return their rows.

    Parameters
    ----------
    grid : SweepGrid
    point : Point
    n_threads : int
        Threads of the simulation (1 on a Dask worker, whose threads are the parallelism);
        the result does not depend on it.

    Returns
    -------
    DataFrame, rollers_per_point rows
        ``point_id``, then the per-roller columns of a dataset's ``rollers.parquet``, then one
        column per swept parameter other than frequency and field (ranges as ``_low`` and
        ``_high`` columns).
    """
    result = simulate(
        point_initial_conditions(grid, point),
        grid.parameters(point),
        grid.settings(point),
        n_threads=n_threads,
    )
    frame = rollers_frame(result)
    frame.insert(0, POINT_COLUMN, np.full(len(frame), point.point_id, dtype=np.int64))
    for name, value in point_columns(grid, point).items():
        frame[name] = value
    return frame


def point_columns(grid: SweepGrid, point: Point) -> dict[str, float]:
    """The swept values of ``point`` as flat columns (frequency and field are in every row)."""
    out: dict[str, float] = {}
    for axis in grid.axes:
        if axis.name in ("frequency_hz", "field_mT"):
            continue
        out.update(flat_value(axis.name, point.get(axis.name)))  # type: ignore[arg-type]
    return out


def flat_value(name: str, value: AxisValue) -> dict[str, float]:
    """``{name: value}``, or ``{name_low: .., name_high: ..}`` for a range axis."""
    if name in RANGE_AXES:
        low, high = value  # type: ignore[misc]
        stem, unit = name.split("_range_")
        return {f"{stem}_low_{unit}": low, f"{stem}_high_{unit}": high}
    return {name: float(value)}  # type: ignore[arg-type]
