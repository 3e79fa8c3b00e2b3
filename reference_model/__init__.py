"""Reference simulator of individual magnetic Quincke rollers in a clockwise rotating field.

The model is the seed paper's Eqs. 1–2 (Cenev, Havu & Timonen), integrated either with the
paper's rotate–project update (``scheme="paper"``) or with a converged fourth-order scheme on its
continuous-time limit (``scheme="rk4"``, the default). Everything is in SI units.

>>> from reference_model import CampaignDesign, simulate
>>> initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=100).sample(seed=0)
>>> result = simulate(initial)
>>> result.label_names[:3]  # doctest: +SKIP
"""

from typing import Any as _Any

import lazy_loader as _lazy

# Public names are those of __init__.pyi, each imported on first use: the simulation kernels
# (Numba) and the tables (pandas) load only when a caller needs them.
_getattr, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
__all__ += ["__version__"]


def __getattr__(name: str) -> _Any:
    if name == "__version__":  # on first use: importlib.metadata is a tenth of a second
        return _version()
    return _getattr(name)


def _version() -> str:
    """Version of the ``mqr-discover`` distribution this package ships in (pyproject.toml)."""
    import importlib.metadata

    try:
        return importlib.metadata.version("mqr-discover")
    except importlib.metadata.PackageNotFoundError:  # pragma: no cover - a source tree
        return "0+unknown"
