"""mqr-discover: data-driven model discovery and validation for magnetic Quincke rollers.

- :func:`generate` runs a campaign with the reference simulator (:mod:`reference_model`) and
  writes a dataset directory (docs/file-format.md); :func:`load_dataset` reads one.
- :func:`fit_sindy` recovers the governing equations with SINDy and scores them
  (docs/sindy.md).
- :func:`train_anomaly_model` / :func:`predict_anomaly` learn which rollers go against the
  field and reproduce the paper's Fig. 4 (docs/anomaly.md); :func:`explain` says why, with
  dimensionless groups that transfer to other fields (docs/explain.md); both use the features
  of :mod:`mqr_discover.features`.
- :func:`analyze_tracks` labels tracked experimental rollers and infers their hidden moments
  (docs/tracks.md); :func:`run_sweep` runs parameter grids on Dask (docs/sweep.md).

The heavy halves (pysindy, scikit-learn, dask) are imported only when first used.
"""

from __future__ import annotations

import importlib
from typing import Any

from ._dataset import Dataset, DatasetWriter, load_dataset, write_dataset
from ._inputs import read_initial_conditions, read_parameters
from ._io import InputError, package_version
from .campaign import (
    PRESETS,
    GenerateSummary,
    Preset,
    format_counts,
    generate,
    select_examples,
    simulate_campaign,
)

__version__ = package_version()

# Public names of the heavy halves, imported on first access.
_LAZY = {
    "fit_sindy": ".sindy",
    "load_sindy": ".sindy",
    "SindyFit": ".sindy",
    "SindySettings": ".sindy",
    "MQRSindy": ".sindy",
    "train_anomaly_model": ".anomaly",
    "load_anomaly_model": ".anomaly",
    "predict_anomaly": ".anomaly",
    "AnomalyFit": ".anomaly",
    "AnomalyModel": ".anomaly",
    "AnomalySettings": ".anomaly",
    "AnomalyForest": ".anomaly",
    "compare": ".anomaly",
    "load_paper_reported": ".anomaly",
    "analyze_tracks": ".tracks",
    "TracksSettings": ".tracks",
    "InferSettings": ".tracks",
    "TracksResult": ".tracks",
    "simulate_tracks": ".tracks",
    "read_grid": ".sweep",
    "run_sweep": ".sweep",
    "SweepGrid": ".sweep",
    "SweepResult": ".sweep",
    "read_sweep_rollers": ".sweep",
    "explain": ".explain",
    "ExplainSettings": ".explain",
    "ExplainResult": ".explain",
    "GroupRule": ".explain",
    "dimensionless_groups": ".features",
    "feature_names": ".features",
    "features_from_rollers": ".features",
    "features_from_initial": ".features",
}

__all__ = [
    "PRESETS",
    "Dataset",
    "DatasetWriter",
    "InputError",
    "GenerateSummary",
    "Preset",
    "__version__",
    "format_counts",
    "generate",
    "load_dataset",
    "read_initial_conditions",
    "read_parameters",
    "select_examples",
    "simulate_campaign",
    "write_dataset",
    *_LAZY,
]


def __dir__() -> list[str]:
    return sorted(__all__)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
