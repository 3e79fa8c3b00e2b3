"""Campaigns: named presets, ``generate`` (simulate and write a dataset) and the Fig. 3 figure."""

from ._generate import (
    GenerateSummary,
    format_counts,
    generate,
    select_examples,
    simulate_campaign,
)
from ._presets import PRESETS, Preset

__all__ = [
    "PRESETS",
    "GenerateSummary",
    "Preset",
    "format_counts",
    "generate",
    "select_examples",
    "simulate_campaign",
]
