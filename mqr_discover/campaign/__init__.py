"""Campaigns: named presets, ``generate`` (simulate and write a dataset) and the Fig. 3 figure."""

from .._dataset import format_counts
from ._presets import PRESETS, Preset
from ._result import GenerateSummary
from ._run import generate, select_examples, simulate_campaign

__all__ = [
    "PRESETS",
    "GenerateSummary",
    "Preset",
    "format_counts",
    "generate",
    "select_examples",
    "simulate_campaign",
]
