"""Type stub of :mod:`mqr_discover.campaign`: its public names, loaded lazily."""

from ._result import GenerateSummary
from ._run import generate, select_examples, simulate_campaign
from ._settings import PRESETS, Preset

__all__ = [
    "PRESETS",
    "GenerateSummary",
    "Preset",
    "generate",
    "select_examples",
    "simulate_campaign",
]
