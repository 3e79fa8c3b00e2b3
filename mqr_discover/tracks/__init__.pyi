"""Type stub of :mod:`mqr_discover.tracks`: its public names, loaded lazily."""

from ._calibrate import TracksCalibrationSettings, calibrate_from_tracks
from ._calibrate_result import ParticleOutcome, RatioEstimate, Round, TracksCalibrationResult
from ._example import Example
from ._orient import Orientation
from ._read import TRACK_COLUMNS, Skipped, Track, read_tracks_table, split_tracks
from ._result import TracksResult
from ._run import analyze_tracks
from ._settings import CalibratedOrientation, InferSettings, TracksSettings
from ._synthetic import simulate_tracks

__all__ = [
    "TRACK_COLUMNS",
    "CalibratedOrientation",
    "Example",
    "InferSettings",
    "Orientation",
    "ParticleOutcome",
    "RatioEstimate",
    "Round",
    "Skipped",
    "Track",
    "TracksCalibrationResult",
    "TracksCalibrationSettings",
    "TracksResult",
    "TracksSettings",
    "analyze_tracks",
    "calibrate_from_tracks",
    "read_tracks_table",
    "simulate_tracks",
    "split_tracks",
]
