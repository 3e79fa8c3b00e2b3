"""Saving and loading the anomaly model with skops (never pickle), with the training manifest.

The file holds the thresholded classifier (:func:`~mqr_discover.anomaly._model.with_threshold`:
scikit-learn's ``FixedThresholdClassifier`` around a ``FrozenEstimator`` around the fitted
:class:`~mqr_discover.anomaly.AnomalyForest`), its features, its training range and the
training dataset's manifest.
"""

from __future__ import annotations

import os
from typing import Any

import skops.io as sio
from sklearn.model_selection import FixedThresholdClassifier

from reference_model import InputError

from .._io import input_file
from ._model import AnomalyForest
from ._safety import check_archive, check_bundle

#: What ``model.skops`` is, checked on load.
MODEL_FORMAT = "mqr-discover anomaly model"
MODEL_FORMAT_VERSION = 2
#: Largest model file accepted [bytes] (a trained forest of 160 trees takes about 10 MB).
MAX_MODEL_BYTES = 1 << 30

#: The only types outside skops' default trusted set that a model file may contain: exactly
#: the ones :func:`save_model` writes (scikit-learn's estimators, the threshold wrapper among
#: them, are in skops' default set). Anything else is refused before it is loaded.
TRUSTED_TYPES = (
    f"{AnomalyForest.__module__}.{AnomalyForest.__qualname__}",
    "sklearn.tree._tree.Tree",
)


def save_model(
    path: str | os.PathLike[str],
    estimator: FixedThresholdClassifier,
    *,
    training_manifest: dict[str, Any],
    features: list[str],
    training_domain: dict[str, list[float]],
) -> None:
    """Write a fitted thresholded classifier and what it was trained on to ``path``.

    Parameters
    ----------
    path : path
        ``.skops`` file to write.
    estimator : FixedThresholdClassifier
        Fitted, from :func:`~mqr_discover.anomaly._model.with_threshold`.
    training_manifest : dict
        ``manifest.json`` of the training dataset (JSON types only).
    features : list of str
        Feature columns, in the estimator's order.
    training_domain : dict
        ``{feature: [min, max]}`` over the training rows, to flag extrapolation.
    """
    bundle = {
        "format": MODEL_FORMAT,
        "format_version": MODEL_FORMAT_VERSION,
        "estimator": estimator,
        "features": list(features),
        "training_domain": training_domain,
        "training_manifest": training_manifest,
    }
    sio.dump(bundle, path, compression=8)  # zipfile.ZIP_DEFLATED


def load_model(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a model file written by :func:`save_model`, trusting only ``TRUSTED_TYPES``.

    Returns
    -------
    dict
        ``estimator``, ``features``, ``training_domain``, ``training_manifest``, ...

    Raises
    ------
    InputError
        If the file is missing, is not a skops file, would unpack to far more than its size
        (a zip bomb), holds types outside ``TRUSTED_TYPES``, is not an mqr-discover
        anomaly model, or holds a tree or decision parameter that is out of range
        (:func:`~mqr_discover.anomaly._safety.check_bundle`).
    """
    path = input_file(path, what="model file", max_bytes=MAX_MODEL_BYTES)
    check_archive(path)  # before skops inflates anything
    try:
        untrusted = sio.get_untrusted_types(file=path)
    except Exception as exc:  # BadZipFile, KeyError, JSON errors, ...: not a model file
        raise InputError(f"{path} is not a skops model file ({exc})") from exc
    foreign = sorted(set(untrusted) - set(TRUSTED_TYPES))
    if foreign:
        raise InputError(
            f"{path} contains types this program does not trust, refusing to load it: "
            + ", ".join(foreign)
        )
    try:
        bundle = sio.load(path, trusted=list(TRUSTED_TYPES))
    except Exception as exc:
        raise InputError(f"cannot load {path}: {exc}") from exc
    if (
        not isinstance(bundle, dict)
        or bundle.get("format") != MODEL_FORMAT
        or not isinstance(bundle.get("estimator"), FixedThresholdClassifier)
    ):
        raise InputError(f"{path} is not an mqr-discover anomaly model")
    if bundle.get("format_version") != MODEL_FORMAT_VERSION:
        raise InputError(
            f"{path} has model format version {bundle.get('format_version')}, "
            f"this program reads version {MODEL_FORMAT_VERSION}"
        )
    check_bundle(path, bundle)  # before any tree is used
    return bundle
