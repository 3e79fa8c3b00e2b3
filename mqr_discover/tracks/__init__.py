"""Tracked trajectories: the project's label on experimental tracks (trackpy tables of
positions), and the hidden initial state of each roller inferred by shooting with the model.

>>> from mqr_discover.tracks import TracksSettings, analyze_tracks
>>> settings = TracksSettings(frame_interval_s=0.04, pixel_size_um=1.0, frequency_hz=1.5)
>>> result = analyze_tracks("tracks.csv", settings)  # doctest: +SKIP
>>> result.save("tracks_out")  # doctest: +SKIP

The names are loaded when first used, so that the command line can read the settings'
defaults without importing pandas and SciPy.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
