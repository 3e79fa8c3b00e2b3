"""Tracked trajectories: the project's label on experimental tracks (trackpy tables of
positions), and the hidden initial state of each roller inferred by shooting with the model.

>>> from mqr_discover.tracks import TracksSettings, analyze_tracks
>>> settings = TracksSettings(frame_interval_s=0.04, pixel_size_um=1.0, frequency_hz=1.5)
>>> result = analyze_tracks("tracks.csv", settings)  # doctest: +SKIP
>>> result.save("tracks_out")  # doctest: +SKIP

The names are loaded when first used, so that the command line can read the settings'
defaults without importing pandas and SciPy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # pragma: no cover
    from ._example import Example
    from ._orient import Orientation
    from ._read import TRACK_COLUMNS, Skipped, Track, read_tracks_table, split_tracks
    from ._result import TracksResult
    from ._run import analyze_tracks
    from ._settings import InferSettings, TracksSettings
    from ._synthetic import simulate_tracks

_WHERE = {
    "Example": "_example",
    "Orientation": "_orient",
    "TRACK_COLUMNS": "_read",
    "Skipped": "_read",
    "Track": "_read",
    "read_tracks_table": "_read",
    "split_tracks": "_read",
    "TracksResult": "_result",
    "analyze_tracks": "_run",
    "InferSettings": "_settings",
    "TracksSettings": "_settings",
    "simulate_tracks": "_synthetic",
}

__all__ = [
    "TRACK_COLUMNS",
    "Example",
    "InferSettings",
    "Orientation",
    "Skipped",
    "Track",
    "TracksResult",
    "TracksSettings",
    "analyze_tracks",
    "read_tracks_table",
    "simulate_tracks",
    "split_tracks",
]


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        return getattr(importlib.import_module(f".{_WHERE[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
