"""Type stub of :mod:`mqr_discover.sweep`: its public names, loaded lazily."""

from ._figure import phase_diagram
from ._grid import AXES, Axis, Point, SweepGrid, grid_from_mapping, read_grid
from ._points import point_initial_conditions, simulate_point
from ._result import SweepResult
from ._run import run_sweep
from ._settings import MAX_POINTS, MAX_ROLLERS_PER_POINT, MAX_SWEEP_ROLLERS, SweepSettings
from ._store import PartitionWarning, read_sweep_rollers
from ._summary import summary_frame

__all__ = [
    "AXES",
    "MAX_POINTS",
    "MAX_ROLLERS_PER_POINT",
    "MAX_SWEEP_ROLLERS",
    "Axis",
    "PartitionWarning",
    "Point",
    "SweepGrid",
    "SweepResult",
    "SweepSettings",
    "grid_from_mapping",
    "phase_diagram",
    "point_initial_conditions",
    "read_grid",
    "read_sweep_rollers",
    "run_sweep",
    "simulate_point",
    "summary_frame",
]
