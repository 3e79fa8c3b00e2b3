"""Checks of a model file that its types alone cannot guarantee.

skops refuses types it does not trust, but a file holding only trusted types can still be
hostile: a zip archive that inflates to gigabytes, or a tree whose arrays send scikit-learn's
unchecked prediction loop outside its memory (a feature or child index out of range) or into an
endless loop (a node that is its own child). :func:`check_archive` runs before anything is
loaded; :func:`check_bundle` after loading and before any prediction.
"""

from __future__ import annotations

import math
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.ensemble import RandomForestClassifier
from sklearn.frozen import FrozenEstimator
from sklearn.model_selection import FixedThresholdClassifier
from sklearn.tree import DecisionTreeClassifier
from sklearn.tree._tree import Tree

from reference_model import InputError

from ..features import FEATURES, FIELD_FEATURE, GROUP_FEATURES
from ._model import AnomalyForest

#: At most this many archive entries (a trained forest of 160 trees has about 800).
MAX_ENTRIES = 100_000
#: A model may declare at most ``MIN_BUDGET_BYTES + MAX_EXPANSION × file size`` of unpacked
#: data: real models unpack to about 7 times their file size, a zip bomb to about 1000 times.
MAX_EXPANSION = 40
MIN_BUDGET_BYTES = 32 * 2**20
#: And never more than this, whatever the file size.
MAX_UNPACKED_BYTES = 4 * 2**30

TREE_LEAF = -1
TREE_UNDEFINED = -2
KNOWN_FEATURES = frozenset(f.name for f in (*FEATURES, FIELD_FEATURE, *GROUP_FEATURES))


def check_archive(path: str | os.PathLike[str]) -> None:
    """Refuse a model archive with too many entries or too much declared unpacked data.

    Only the zip directory is read (no entry is inflated), so this takes milliseconds and
    little memory whatever the archive claims.

    Raises
    ------
    InputError
        Not a zip archive, more than ``MAX_ENTRIES`` entries, or declared sizes over the
        budget (see ``MAX_EXPANSION``).
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as archive:
            entries = archive.infolist()
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as exc:
        raise InputError(f"{path} is not a skops model file ({exc})") from exc
    if len(entries) > MAX_ENTRIES:
        raise InputError(
            f"{path} has {len(entries)} archive entries (at most {MAX_ENTRIES}); refusing to load it"
        )
    declared = sum(entry.file_size for entry in entries)
    size = path.stat().st_size
    budget = min(MAX_UNPACKED_BYTES, MIN_BUDGET_BYTES + MAX_EXPANSION * size)
    if declared > budget:
        raise InputError(
            f"{path} would unpack to {declared / 2**20:.0f} MiB from {size / 2**20:.1f} MiB "
            f"(at most {budget / 2**20:.0f} MiB for a model file of this size); refusing to load it"
        )


def check_bundle(path: str | os.PathLike[str], bundle: dict[str, Any]) -> None:
    """Check a loaded model bundle: keys, feature names, domain, estimator and every tree.

    Raises
    ------
    InputError
        Naming the first inconsistency found.
    """
    keys = ("estimator", "features", "training_domain", "training_manifest")
    missing = [k for k in keys if k not in bundle]
    if missing:
        raise InputError(f"{path} is not a complete model: it lacks {', '.join(missing)}")
    features = bundle["features"]
    if (
        not isinstance(features, list)
        or not features
        or not all(isinstance(f, str) for f in features)
        or len(set(features)) != len(features)
    ):
        raise InputError(f"{path}: 'features' must be a list of distinct names")
    unknown = sorted(set(features) - KNOWN_FEATURES)
    if unknown:
        raise InputError(f"{path}: unknown feature(s) {', '.join(unknown)}")
    _check_domain(path, bundle["training_domain"], [*features, FIELD_FEATURE.name])
    if not isinstance(bundle["training_manifest"], dict):
        raise InputError(f"{path}: 'training_manifest' must be an object")
    try:
        check_estimator(bundle["estimator"], features)
    except ValueError as exc:
        raise InputError(f"{path}: {exc}; refusing to use this model") from exc


def _check_domain(path: str | os.PathLike[str], domain: Any, names: list[str]) -> None:
    if not isinstance(domain, dict):
        raise InputError(f"{path}: 'training_domain' must be an object")
    for name in names:
        bounds = domain.get(name)
        if (
            not isinstance(bounds, list | tuple)
            or len(bounds) != 2
            or not all(_real(b) and math.isfinite(b) for b in bounds)
            or bounds[0] > bounds[1]
        ):
            raise InputError(f"{path}: training_domain[{name!r}] must be finite [min, max]")


def _real(value: Any) -> bool:
    return isinstance(value, int | float | np.floating | np.integer) and not isinstance(
        value, bool | np.bool_
    )


def check_estimator(decision: Any, features: list[str]) -> None:
    """Check a loaded thresholded classifier against its feature list.

    It must be a ``FixedThresholdClassifier`` on ``predict_proba`` with a threshold in [0, 1]
    (a NaN threshold would make every roller regular) around a ``FrozenEstimator`` of an
    :class:`~mqr_discover.anomaly.AnomalyForest`, whose forest is a two-class, one-output
    forest over ``len(features)`` features with every tree passing :func:`check_tree`.
    """
    if not isinstance(decision, FixedThresholdClassifier):
        raise ValueError("the model is not a thresholded classifier")
    threshold: Any = decision.threshold
    if not _real(threshold) or not 0.0 <= threshold <= 1.0:
        raise ValueError(f"decision threshold {threshold!r} is not a number in [0, 1]")
    if decision.response_method != "predict_proba" or decision.pos_label is not None:
        raise ValueError("the threshold must apply to predict_proba of the positive class")
    frozen = getattr(decision, "estimator_", None)
    if not isinstance(frozen, FrozenEstimator) or frozen is not decision.estimator:
        raise ValueError("the thresholded classifier does not hold its fitted forest")
    estimator = frozen.estimator
    if not isinstance(estimator, AnomalyForest):
        raise ValueError("the classifier holds no anomaly forest")
    n_features = len(features)
    if getattr(estimator, "n_features_in_", None) != n_features:
        raise ValueError(f"the classifier does not have the {n_features} features of its file")
    names = getattr(estimator, "feature_names_in_", None)
    if names is not None and list(names) != features:
        raise ValueError("the classifier's feature names differ from the file's features")
    n_jobs = getattr(estimator, "n_jobs", None)
    if n_jobs is not None and (not isinstance(n_jobs, int) or not 1 <= abs(n_jobs) <= 4096):
        raise ValueError(f"n_jobs {n_jobs!r} is not a valid job count")
    _check_vector(estimator, "classes_", 2, positive=False)
    if list(np.asarray(estimator.classes_)) != [0, 1]:
        raise ValueError("the classes must be 0 (regular) and 1 (anomalous)")
    _check_vector(estimator, "class_weight_", 2, positive=True)
    forest = getattr(estimator, "forest_", None)
    if not isinstance(forest, RandomForestClassifier):
        raise ValueError("the classifier holds no random forest")
    trees = getattr(forest, "estimators_", None)
    if not isinstance(trees, list) or not trees:
        raise ValueError("the forest has no trees")
    _check_vector(estimator, "tree_weight_ratio_", len(trees), positive=True)
    if getattr(forest, "n_outputs_", None) != 1 or getattr(forest, "n_classes_", None) != 2:
        raise ValueError("the forest is not a one-output, two-class forest")
    for k, tree in enumerate(trees):
        if (
            not isinstance(tree, DecisionTreeClassifier)
            or getattr(tree, "n_features_in_", None) != n_features
            or getattr(tree, "n_outputs_", None) != 1
            or getattr(tree, "n_classes_", None) != 2
        ):
            raise ValueError(f"tree {k} is not a two-class tree over {n_features} features")
        try:
            check_tree(getattr(tree, "tree_", None), n_features)
        except ValueError as exc:
            raise ValueError(f"tree {k}: {exc}") from exc


def _check_vector(obj: Any, name: str, length: int, *, positive: bool) -> None:
    value = np.asarray(getattr(obj, name, None))
    if value.shape != (length,):
        raise ValueError(f"{name} must have {length} entries")
    if positive and (
        value.dtype.kind not in "fi" or not np.all(np.isfinite(value)) or np.any(value <= 0)
    ):
        raise ValueError(f"{name} must be positive finite numbers")


def check_tree(tree: Any, n_features: int) -> None:
    """Check the arrays of one fitted ``sklearn.tree._tree.Tree``.

    Internal nodes split on a feature in ``[0, n_features)`` at a finite threshold and have two
    children with larger indices than their own (so every path ends at a leaf: no cycles) that
    are within the tree; leaves have no children and feature ``-2``; leaf values are finite
    and non-negative, shape ``(node_count, 1, 2)``.

    Raises
    ------
    ValueError
        Naming what is wrong.
    """
    if not isinstance(tree, Tree):
        raise ValueError("not a scikit-learn tree")
    if tree.n_features != n_features or tree.n_outputs != 1 or list(tree.n_classes) != [2]:
        raise ValueError(f"not a one-output, two-class tree over {n_features} features")
    n = tree.node_count
    if n < 1:
        raise ValueError("no nodes")
    left, right = np.asarray(tree.children_left), np.asarray(tree.children_right)
    feature, threshold = np.asarray(tree.feature), np.asarray(tree.threshold)
    value = np.asarray(tree.value)
    if any(a.shape != (n,) for a in (left, right, feature, threshold)) or value.shape != (n, 1, 2):
        raise ValueError("node arrays of inconsistent length")
    leaf = left == TREE_LEAF
    if not np.array_equal(leaf, right == TREE_LEAF):
        raise ValueError("a node with exactly one child")
    index = np.arange(n)
    inner = ~leaf
    for child in (left, right):
        bad = inner & ((child <= index) | (child >= n))
        if bad.any():
            node = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"node {node} has child {int(child[node])} (children come after their node and "
                f"within the {n} nodes)"
            )
    bad = inner & ((feature < 0) | (feature >= n_features))
    if bad.any():
        node = int(np.flatnonzero(bad)[0])
        raise ValueError(f"node {node} splits on feature {int(feature[node])} of {n_features}")
    if np.any(feature[leaf] != TREE_UNDEFINED):
        raise ValueError("a leaf with a split feature")
    if not np.all(np.isfinite(threshold)):
        raise ValueError("a non-finite split threshold")
    if not np.all(np.isfinite(value)) or np.any(value < 0):
        raise ValueError("a leaf value that is negative or not finite")
