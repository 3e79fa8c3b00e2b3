"""A short rule on the groups: a small decision tree printed as a formula."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.tree import DecisionTreeClassifier
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data

from ..features import FEATURE_SYMBOLS


class GroupRule(ClassifierMixin, BaseEstimator):
    """A decision tree with at most ``max_conditions`` splits and depth ``max_depth``.

    Grown best-first with balanced class weights (so the rare class shapes the splits); each
    leaf then scores its rollers with the leaf's actual anomalous rate in the training set, so
    ``predict_proba`` is a rate that can be compared with simulated rates. ``predict`` is the
    argmax of ``predict_proba``. Binary targets only.

    Parameters
    ----------
    max_conditions : int
        Splits (conditions) in the whole tree; its leaves are ``max_conditions + 1``.
    max_depth : int
        Conditions along any path.
    min_samples_leaf : int
        Fewest training rows in a leaf.
    random_state : int or None

    Attributes
    ----------
    tree_ : DecisionTreeClassifier
    leaf_rate_ : ndarray
        Positive rate of each tree node in the training data (used at the leaves).
    leaf_count_ : ndarray
        Training rows of each tree node.
    classes_ : ndarray of shape (2,)
    n_features_in_ : int
    feature_names_in_ : ndarray of str
        Only when fitted on a DataFrame.
    """

    def __init__(
        self,
        max_conditions: int = 3,
        max_depth: int = 3,
        min_samples_leaf: int = 50,
        random_state: int | None = None,
    ) -> None:
        self.max_conditions = max_conditions
        self.max_depth = max_depth
        self.min_samples_leaf = min_samples_leaf
        self.random_state = random_state

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False  # anomalous vs regular
        return tags

    def fit(self, X: ArrayLike, y: ArrayLike) -> GroupRule:
        """Grow the tree and record each leaf's rate.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        y : array-like of shape (n_samples,)
            Two classes; the positive class is the larger label.

        Returns
        -------
        self
        """
        if self.max_conditions < 1 or self.max_depth < 1:
            raise ValueError("max_conditions and max_depth must be >= 1")
        X_arr, y_arr = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y_arr)
        classes, codes = np.unique(y_arr, return_inverse=True)
        if type_of_target(y_arr) != "binary" or len(classes) != 2:
            raise ValueError(
                "Only binary classification is supported: GroupRule needs exactly two classes "
                f"in y, got {len(classes)} class{'es' if len(classes) != 1 else ''}"
            )
        self.classes_ = classes
        self.tree_ = DecisionTreeClassifier(
            max_leaf_nodes=self.max_conditions + 1,
            max_depth=self.max_depth,
            min_samples_leaf=self.min_samples_leaf,
            class_weight="balanced",
            random_state=self.random_state,
        ).fit(X_arr, codes)
        node = self.tree_.apply(X_arr)
        n_nodes = self.tree_.tree_.node_count
        count = np.bincount(node, minlength=n_nodes)
        pos = np.bincount(node, weights=codes, minlength=n_nodes)
        self.leaf_count_ = count
        self.leaf_rate_ = np.divide(pos, count, out=np.zeros(n_nodes), where=count > 0)
        return self

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """The training rate of each row's leaf; columns follow ``classes_``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        ndarray of shape (n_samples, 2)
        """
        check_is_fitted(self)
        X_arr = validate_data(self, X, dtype=np.float64, reset=False)
        p = self.leaf_rate_[self.tree_.apply(X_arr)]
        return np.column_stack((1.0 - p, p))

    def predict(self, X: ArrayLike) -> NDArray[Any]:
        """The class of the larger probability."""
        proba = self.predict_proba(X)  # checks that the rule is fitted
        return self.classes_[np.argmax(proba, axis=1)]

    @property
    def n_conditions_(self) -> int:
        """Splits in the fitted tree."""
        check_is_fitted(self)
        return int(self.tree_.tree_.node_count - self.tree_.get_n_leaves())

    def leaves(self) -> list[tuple[str, float, int]]:
        """Each leaf as (conditions, training rate, training rows), highest rate first."""
        check_is_fitted(self)
        names = list(
            getattr(self, "feature_names_in_", [f"x{i}" for i in range(self.n_features_in_)])
        )
        t = self.tree_.tree_
        out: list[tuple[str, float, int]] = []

        def walk(node: int, bounds: dict[int, tuple[float, float]]) -> None:
            if t.children_left[node] == -1:
                out.append(
                    (
                        _conditions(bounds, names),
                        float(self.leaf_rate_[node]),
                        int(self.leaf_count_[node]),
                    )
                )
                return
            f, thr = int(t.feature[node]), float(t.threshold[node])
            lo, hi = bounds.get(f, (-np.inf, np.inf))
            walk(int(t.children_left[node]), {**bounds, f: (lo, min(hi, thr))})
            walk(int(t.children_right[node]), {**bounds, f: (max(lo, thr), hi)})

        walk(0, {})
        return sorted(out, key=lambda leaf: -leaf[1])

    def formula(self) -> str:
        """The rule as text: one line per leaf, ``rate r % where <conditions>``."""
        lines = []
        for text, rate, n in self.leaves():
            lines.append(f"anomalous rate {100 * rate:.2f} % ({n} rollers) where {text}")
        return "\n".join(lines)


def _conditions(bounds: dict[int, tuple[float, float]], names: list[str]) -> str:
    """``lo < name <= hi`` for every bounded feature, joined by ``and``."""
    parts = []
    for f in sorted(bounds):
        lo, hi = bounds[f]
        sym = FEATURE_SYMBOLS.get(names[f], names[f])
        if np.isfinite(lo) and np.isfinite(hi):
            parts.append(f"{lo:.3g} < {sym} ≤ {hi:.3g}")
        elif np.isfinite(lo):
            parts.append(f"{sym} > {lo:.3g}")
        else:
            parts.append(f"{sym} ≤ {hi:.3g}")
    return " and ".join(parts) if parts else "always"
