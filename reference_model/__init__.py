"""Reference simulator of individual magnetic Quincke rollers in a clockwise rotating field.

The model is the seed paper's Eqs. 1–2 (Cenev, Havu & Timonen), integrated either with the
paper's rotate–project update (``scheme="paper"``) or with a converged fourth-order scheme on its
continuous-time limit (``scheme="rk4"``, the default). Everything is in SI units.

>>> from reference_model import CampaignDesign, simulate
>>> initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=100).sample(seed=0)
>>> result = simulate(initial)
>>> result.label_names[:3]  # doctest: +SKIP
"""

import importlib.metadata as _metadata

import lazy_loader as _lazy

try:
    #: Version of the ``mqr-discover`` distribution this package ships in (from pyproject.toml).
    __version__ = _metadata.version("mqr-discover")
except _metadata.PackageNotFoundError:  # pragma: no cover - a source tree that is not installed
    __version__ = "0+unknown"

# Public names are those of __init__.pyi, each imported on first use: the simulation kernels
# (Numba) and the tables (pandas) load only when a caller needs them.
__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
__all__ += ["__version__"]
