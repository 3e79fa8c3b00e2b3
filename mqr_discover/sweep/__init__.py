"""Parameter sweeps: a grid of campaigns on Dask, resumable, the same whatever the scheduling.

>>> from mqr_discover.sweep import read_grid, run_sweep
>>> grid = read_grid("grid.toml")  # doctest: +SKIP
>>> result = run_sweep(grid, "sweep-out", workers=2)  # doctest: +SKIP
>>> result.summary[["frequency_hz", "field_mT", "anomalous_fraction"]]  # doctest: +SKIP
"""

from ._figure import phase_diagram
from ._grid import AXES, Axis, Point, SweepGrid, grid_from_mapping, read_grid
from ._points import point_initial_conditions, simulate_point
from ._run import SweepResult, run_sweep
from ._store import read_sweep_rollers
from ._summary import summary_frame, wilson_interval

__all__ = [
    "AXES",
    "Axis",
    "Point",
    "SweepGrid",
    "SweepResult",
    "grid_from_mapping",
    "phase_diagram",
    "point_initial_conditions",
    "read_grid",
    "read_sweep_rollers",
    "run_sweep",
    "simulate_point",
    "summary_frame",
    "wilson_interval",
]
