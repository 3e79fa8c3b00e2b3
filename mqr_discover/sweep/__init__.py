"""Parameter sweeps: a grid of campaigns on Dask, resumable, the same whatever the scheduling.

>>> from mqr_discover.sweep import SweepSettings, run_sweep
>>> result = run_sweep("grid.toml", "sweep-out", SweepSettings(workers=2))  # doctest: +SKIP
>>> result.table[["frequency_hz", "field_mT", "anomalous_fraction"]]  # doctest: +SKIP

The names are imported on first use, so that the command line can read
:class:`SweepSettings` without loading pandas, pyarrow and matplotlib.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ._figure import phase_diagram
    from ._grid import AXES, Axis, Point, SweepGrid, grid_from_mapping, read_grid
    from ._points import point_initial_conditions, simulate_point
    from ._result import SweepResult
    from ._run import run_sweep
    from ._settings import MAX_POINTS, MAX_ROLLERS_PER_POINT, MAX_SWEEP_ROLLERS, SweepSettings
    from ._store import PartitionWarning, read_sweep_rollers
    from ._summary import summary_frame

_LAZY = {
    "AXES": "._grid",
    "MAX_POINTS": "._settings",
    "MAX_ROLLERS_PER_POINT": "._settings",
    "MAX_SWEEP_ROLLERS": "._settings",
    "Axis": "._grid",
    "PartitionWarning": "._store",
    "Point": "._grid",
    "SweepGrid": "._grid",
    "SweepResult": "._result",
    "SweepSettings": "._settings",
    "grid_from_mapping": "._grid",
    "phase_diagram": "._figure",
    "point_initial_conditions": "._points",
    "read_grid": "._grid",
    "read_sweep_rollers": "._store",
    "run_sweep": "._run",
    "simulate_point": "._points",
    "summary_frame": "._summary",
}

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


def __dir__() -> list[str]:
    return sorted(__all__)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
