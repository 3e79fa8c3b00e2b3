"""One grid point: its rollers (seeded by its (field, frequency) block), their simulation, and
the check, before anything runs, that the simulation will accept every point's step."""

from __future__ import annotations

import numpy as np
import pandas as pd

from reference_model import (
    CampaignDesign,
    InitialConditions,
    InputError,
    check_step,
    rollers_frame,
    simulate,
)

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

    Raises
    ------
    InputError
        The simulation refuses the point's parameters (a step too large, values that overflow);
        the message names the point.
    """
    initial = point_initial_conditions(grid, point)
    params, settings = grid.parameters(point), grid.settings(point)
    try:
        result = simulate(initial, params, settings, n_threads=n_threads)
    except ValueError as exc:  # the simulator's refusals of parameters, as bad input
        raise InputError(f"grid {point.describe()}: {exc}") from None
    frame = rollers_frame(result)
    frame.insert(0, POINT_COLUMN, np.full(len(frame), point.point_id, dtype=np.int64))
    for name, value in point_columns(grid, point).items():
        frame[name] = value
    return frame


def check_steps(grid: SweepGrid, points: list[Point]) -> None:
    """Refuse, before anything is simulated, a point whose step the simulator would refuse.

    The step bound (:func:`~reference_model.check_step`) grows with v0, ‖m0‖ and the field
    and does not depend on the frequency, so each distinct set of the other parameters is
    checked once with its fastest possible roller (the top of the speed and moment ranges);
    only if that one is refused are the point's own rollers checked, which is the test the
    simulation applies.

    Raises
    ------
    InputError
        Naming the point, the reason and the step to use.
    """
    seen: set[tuple[tuple[str, AxisValue], ...]] = set()
    for point in points:
        key = tuple(item for item in point.values if item[0] != "frequency_hz")
        if key in seen:
            continue
        seen.add(key)
        try:
            params, settings = grid.parameters(point), grid.settings(point)
        except InputError as exc:  # values valid one by one, not together (a, mu_r, mu_t)
            raise InputError(f"grid {point.describe()}: {exc}") from None
        speed = point.get("speed_range_um_s") or CampaignDesign.speed_range_um_s
        moment = point.get("moment_range_Am2") or CampaignDesign.moment_range_Am2
        fastest = InitialConditions.from_arrays(
            frequency_hz=0.0,
            field_mT=point.get("field_mT"),
            m0_Am2=[[0.0, 0.0, moment[1]]],  # type: ignore[index]
            v0_um_s=speed[1],  # type: ignore[index]
            psi_deg=0.0,
        )
        try:
            check_step(fastest, params, settings)
        except ValueError:
            try:
                check_step(point_initial_conditions(grid, point), params, settings)
            except ValueError as exc:
                raise InputError(f"grid {point.describe()}: {exc}") from None


def point_columns(grid: SweepGrid, point: Point) -> dict[str, float]:
    """The swept values of ``point`` as flat columns (frequency and field are in every row)."""
    out: dict[str, float] = {}
    for axis in grid.axes:
        if axis.name in ("frequency_hz", "field_mT"):
            continue
        out.update(flat_value(axis.name, point.get(axis.name)))  # type: ignore[arg-type]
    return out


def point_coordinates(grid: SweepGrid, point: Point) -> dict[str, float]:
    """Every column value that all of the point's rows must hold: ``point_id``, frequency,
    field and the other swept parameters (what a partition is checked against)."""
    return {
        POINT_COLUMN: point.point_id,
        "frequency_hz": float(point.get("frequency_hz")),  # type: ignore[arg-type]
        "field_mT": float(point.get("field_mT")),  # type: ignore[arg-type]
        **point_columns(grid, point),
    }


def flat_value(name: str, value: AxisValue) -> dict[str, float]:
    """``{name: value}``, or ``{name_low: .., name_high: ..}`` for a range axis."""
    if name in RANGE_AXES:
        low, high = value  # type: ignore[misc]
        stem, unit = name.split("_range_")
        return {f"{stem}_low_{unit}": low, f"{stem}_high_{unit}": high}
    return {name: float(value)}  # type: ignore[arg-type]
