"""Type stub of :mod:`mqr_discover.campaign`: its public names, loaded lazily."""

from ._presets import PRESETS, Preset
from ._result import GenerateSummary
from ._run import generate, select_examples, simulate_campaign

__all__ = [
    "PRESETS",
    "GenerateSummary",
    "Preset",
    "generate",
    "select_examples",
    "simulate_campaign",
]
