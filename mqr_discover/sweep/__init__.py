"""Parameter sweeps: a grid of campaigns on Dask, resumable, the same whatever the scheduling.

>>> from mqr_discover.sweep import SweepSettings, run_sweep
>>> result = run_sweep("grid.toml", "sweep-out", SweepSettings(workers=2))  # doctest: +SKIP
>>> result.table[["frequency_hz", "field_mT", "anomalous_fraction"]]  # doctest: +SKIP

The names are loaded on first use (declared in ``__init__.pyi``), so that the command line can
read :class:`SweepSettings` without loading pandas, pyarrow and matplotlib.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
