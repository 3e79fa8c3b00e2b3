"""Saving and loading the anomaly model with skops (never pickle), with the training manifest."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import skops.io as sio

from ._model import AnomalyClassifier
from ._safety import check_archive, check_bundle

#: What ``model.skops`` is, checked on load.
MODEL_FORMAT = "mqr-discover anomaly model"
MODEL_FORMAT_VERSION = 1

#: The only types outside skops' default trusted set that a model file may contain: exactly
#: the ones :func:`save_model` writes. Anything else is refused before it is loaded.
TRUSTED_TYPES = (
    f"{AnomalyClassifier.__module__}.{AnomalyClassifier.__qualname__}",
    "sklearn.tree._tree.Tree",
)


def save_model(
    path: str | os.PathLike[str],
    estimator: AnomalyClassifier,
    *,
    training_manifest: dict[str, Any],
    features: list[str],
    training_domain: dict[str, list[float]],
) -> None:
    """Write a fitted :class:`AnomalyClassifier` and what it was trained on to ``path``.

    Parameters
    ----------
    path : path
        ``.skops`` file to write.
    estimator : AnomalyClassifier
        Fitted.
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
    """Read a model file written by :func:`save_model`, trusting only :data:`TRUSTED_TYPES`.

    Returns
    -------
    dict
        ``estimator``, ``features``, ``training_domain``, ``training_manifest``, ...

    Raises
    ------
    ValueError
        If the file is missing, is not a skops file, would unpack to far more than its size
        (a zip bomb), holds types outside :data:`TRUSTED_TYPES`, is not an mqr-discover
        anomaly model, or holds a tree or decision parameter that is out of range
        (:func:`~mqr_discover.anomaly._safety.check_bundle`).
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file {path} does not exist")
    check_archive(path)  # before skops inflates anything
    try:
        untrusted = sio.get_untrusted_types(file=path)
    except Exception as exc:  # BadZipFile, KeyError, JSON errors, ...: not a model file
        raise ValueError(f"{path} is not a skops model file ({exc})") from exc
    foreign = sorted(set(untrusted) - set(TRUSTED_TYPES))
    if foreign:
        raise ValueError(
            f"{path} contains types this program does not trust, refusing to load it: "
            + ", ".join(foreign)
        )
    try:
        bundle = sio.load(path, trusted=list(TRUSTED_TYPES))
    except Exception as exc:
        raise ValueError(f"cannot load {path}: {exc}") from exc
    if (
        not isinstance(bundle, dict)
        or bundle.get("format") != MODEL_FORMAT
        or not isinstance(bundle.get("estimator"), AnomalyClassifier)
    ):
        raise ValueError(f"{path} is not an mqr-discover anomaly model")
    if bundle.get("format_version") != MODEL_FORMAT_VERSION:
        raise ValueError(
            f"{path} has model format version {bundle.get('format_version')}, "
            f"this program reads version {MODEL_FORMAT_VERSION}"
        )
    check_bundle(path, bundle)  # before any tree is used
    return bundle
