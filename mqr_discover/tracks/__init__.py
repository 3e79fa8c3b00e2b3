"""Tracked trajectories: the project's label on experimental tracks (trackpy tables of
positions), and the hidden initial state of each roller inferred by shooting with the model.

>>> from mqr_discover.tracks import TracksSettings, analyze_tracks
>>> settings = TracksSettings(frame_interval_s=0.04, pixel_size_um=1.0, frequency_hz=1.5)
>>> result = analyze_tracks("tracks.csv", settings)  # doctest: +SKIP
>>> result.save("tracks_out")  # doctest: +SKIP
"""

from ._infer import InferSettings
from ._read import TRACK_COLUMNS, Skipped, Track, read_tracks_table, split_tracks
from ._run import Example, TracksResult, TracksSettings, analyze_tracks
from ._synthetic import simulate_tracks

__all__ = [
    "TRACK_COLUMNS",
    "Example",
    "InferSettings",
    "Skipped",
    "Track",
    "TracksResult",
    "TracksSettings",
    "analyze_tracks",
    "read_tracks_table",
    "simulate_tracks",
    "split_tracks",
]
