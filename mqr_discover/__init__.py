"""mqr-discover: data-driven model discovery and validation for magnetic Quincke rollers.

- :func:`generate` runs a campaign with the reference simulator (:mod:`reference_model`) and
  writes the dataset directory of DESIGN §4; :func:`load_dataset` reads one.
- :func:`fit_sindy` recovers the governing equations with SINDy and scores them (DESIGN §5).
- :func:`train_anomaly_model` / :func:`predict_anomaly` learn which rollers go against the
  field and reproduce the paper's Fig. 4 (DESIGN §6).

The SINDy and random-forest parts import pysindy and scikit-learn only when first used.
"""

from __future__ import annotations

import importlib
from typing import Any

from ._data import Dataset, load_dataset
from ._generate import GenerateSummary, format_counts, generate, select_examples
from ._presets import PRESETS, Preset

__version__ = "0.1.0"

# Public names of the heavy halves, imported on first access.
_LAZY = {
    "fit_sindy": "._sindy",
    "SindyReport": "._sindy",
    "train_anomaly_model": "._anomaly",
    "predict_anomaly": "._anomaly",
    "AnomalyReport": "._anomaly",
}

__all__ = [
    "PRESETS",
    "Dataset",
    "GenerateSummary",
    "Preset",
    "__version__",
    "format_counts",
    "generate",
    "load_dataset",
    "select_examples",
    *_LAZY,
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
