"""mqr-discover: data-driven model discovery and validation for magnetic Quincke rollers.

- :func:`~mqr_discover.campaign.generate` runs a campaign with the reference simulator (:mod:`reference_model`) and
  writes a dataset directory (docs/file-format.md); :func:`~mqr_discover.load_dataset` reads one.
- :func:`~mqr_discover.sindy.fit_sindy` recovers the governing equations with SINDy and scores them
  (docs/sindy.md).
- :func:`~mqr_discover.anomaly.train_anomaly_model` / :func:`~mqr_discover.anomaly.predict_anomaly` learn which rollers go against the
  field and reproduce the paper's Fig. 4 (docs/anomaly.md); :func:`~mqr_discover.explanation.explain` says why, with
  dimensionless groups that transfer to other fields (docs/explain.md); both use the features
  of :mod:`mqr_discover.features`.
- :func:`~mqr_discover.calibration.calibrate` fits the unknown mobilities to observed label statistics
  (docs/calibrate.md).
- :func:`~mqr_discover.tracks.analyze_tracks` labels tracked experimental rollers and infers their hidden moments
  (docs/tracks.md); :func:`~mqr_discover.sweep.run_sweep` runs parameter grids on Dask (docs/sweep.md).

Every public name is imported on first use (SPEC 1 lazy loading, declared in
``__init__.pyi``): ``import mqr_discover`` is instant, and a command loads only what it needs.
"""

from typing import Any as _Any

import lazy_loader as _lazy

_getattr, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
__all__ += ["__version__"]


def __getattr__(name: str) -> _Any:
    if name == "__version__":  # on first use, as reference_model's
        import reference_model

        return reference_model.__version__
    return _getattr(name)
