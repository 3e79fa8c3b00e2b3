"""The anomaly estimator: a class-weighted random forest whose probabilities are rates, and the
decision threshold set on it with scikit-learn's own wrapper.

- :class:`AnomalyForest` is a plain scikit-learn classifier (``predict`` is the argmax of
  ``predict_proba``); it also keeps the prior-corrected out-of-bag probability of every
  training row (``oob_proba_``).
- :func:`youden_threshold` chooses the decision threshold on those out-of-bag probabilities.
- :func:`~mqr_discover.anomaly.with_threshold` wraps the fitted forest, unchanged, in
  :class:`sklearn.model_selection.FixedThresholdClassifier` (through
  :class:`sklearn.frozen.FrozenEstimator`, so that it is not refitted): its ``predict`` says
  ``anomalous`` where ``p_anomalous`` reaches the threshold.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from joblib import Parallel, delayed, effective_n_jobs
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.ensemble import RandomForestClassifier
from sklearn.frozen import FrozenEstimator
from sklearn.metrics import roc_curve
from sklearn.model_selection import FixedThresholdClassifier
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data

from ._settings import DEFAULT_SETTINGS

#: How the decision threshold is chosen (recorded in ``metrics.json``).
THRESHOLD_RULE = (
    "maximise Youden's J = TPR - FPR (the same as maximising balanced accuracy) over the "
    "out-of-bag probabilities of the training set; the test set is not used"
)

_D = DEFAULT_SETTINGS


class AnomalyForest(ClassifierMixin, BaseEstimator):
    """Random forest for a rare positive class, with prior-corrected probabilities.

    The forest is fitted with class weights so that the rare class shapes the splits; the
    weighting inflates the leaf fractions, so ``predict_proba`` undoes it tree by tree and
    gives rates: the mean of ``predict_proba(X)[:, 1]`` over a sample is close to its
    positive fraction. ``predict`` is the argmax of ``predict_proba``; a tuned decision
    threshold is applied around the fitted forest (:func:`~mqr_discover.anomaly.with_threshold`).

    The defaults are those of :class:`~mqr_discover.anomaly.AnomalySettings`.

    Parameters
    ----------
    n_estimators : int
        Trees.
    max_samples : float
        Fraction of the rows bootstrapped per tree.
    min_samples_leaf : int
        Minimum rows per leaf.
    max_features : float, int, str or None
        Features considered per split, as for ``RandomForestClassifier``.
    n_jobs : int or None
        Parallel jobs for fitting and predicting (-1: all cores).
    random_state : int or None
        Seed of the bootstrap and of the feature draws.

    Attributes
    ----------
    forest_ : RandomForestClassifier
        The fitted forest.
    classes_ : ndarray of shape (2,)
        Class labels; ``classes_[1]`` is the positive (rare) class.
    class_weight_ : ndarray of shape (2,)
        Weights ``n / (2 n_c)`` of ``classes_`` over the whole training set.
    tree_weight_ratio_ : ndarray of shape (n_estimators,)
        ``w_pos / w_neg`` each tree was grown with (its bootstrap's class balance), used to
        turn its weighted leaf fractions back into rates.
    oob_proba_ : ndarray of shape (n_samples,)
        Prior-corrected out-of-bag probability of the positive class of each training row;
        NaN for a row drawn into every tree's bootstrap.
    n_features_in_ : int
    feature_names_in_ : ndarray of str
        Only when fitted on a DataFrame.
    """

    def __init__(
        self,
        n_estimators: int = _D.n_estimators,
        max_samples: float = _D.max_samples,
        min_samples_leaf: int = _D.min_samples_leaf,
        max_features: float | int | str | None = _D.max_features,
        n_jobs: int | None = _D.n_jobs,
        random_state: int | None = None,
    ) -> None:
        self.n_estimators = n_estimators
        self.max_samples = max_samples
        self.min_samples_leaf = min_samples_leaf
        self.max_features = max_features
        self.n_jobs = n_jobs
        self.random_state = random_state

    def __sklearn_tags__(self) -> Any:
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False  # anomalous vs regular, nothing else
        return tags

    def fit(self, X: ArrayLike, y: ArrayLike) -> AnomalyForest:
        """Fit the forest and its out-of-bag probabilities.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Finite features in natural units.
        y : array-like of shape (n_samples,)
            Two classes; the positive class is the larger label (``1``, ``True``, or the second
            in sorted order).

        Returns
        -------
        self
        """
        X_arr: NDArray[np.float64]
        X_arr, y = validate_data(self, X, y, dtype=np.float64)
        check_classification_targets(y)
        classes, codes = np.unique(y, return_inverse=True)
        if type_of_target(y) != "binary" or len(classes) != 2:
            raise ValueError(
                "Only binary classification is supported: AnomalyForest needs exactly two "
                f"classes in y, got {len(classes)} class(es)"
            )
        self.classes_ = classes
        counts = np.bincount(codes, minlength=2)
        self.class_weight_ = len(codes) / (2.0 * counts)
        forest = RandomForestClassifier(
            n_estimators=self.n_estimators,
            max_samples=self.max_samples,
            min_samples_leaf=self.min_samples_leaf,
            max_features=self.max_features,
            # "balanced" would be folded into the bootstrap as sampling probabilities
            # (scikit-learn >= 1.8), so a rare roller is drawn ~10x per tree and almost never
            # out of bag; "balanced_subsample" draws uniformly and then weights the classes.
            class_weight="balanced_subsample",
            n_jobs=self.n_jobs,
            random_state=self.random_state,
        )
        forest.fit(X_arr, codes)
        self.forest_ = forest
        self.oob_proba_ = self._calibrate_oob(X_arr, codes)
        return self

    def _calibrate_oob(
        self, X: NDArray[np.float64], codes: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        """Set each tree's class-weight ratio and return the prior-corrected out-of-bag
        probability of each training row (NaN where a row is in every bootstrap)."""
        X32 = np.asarray(X, dtype=np.float32)
        total = np.zeros(X.shape[0])
        count = np.zeros(X.shape[0])
        ratios = []
        for tree, in_bag in zip(
            self.forest_.estimators_, self.forest_.estimators_samples_, strict=True
        ):
            # "balanced_subsample" weights class c by n_boot / (2 n_c) of this bootstrap.
            n_neg, n_pos = np.bincount(codes[in_bag], minlength=2)
            ratios.append(n_neg / max(n_pos, 1))
            out = np.ones(X.shape[0], dtype=bool)
            out[in_bag] = False
            q = tree.predict_proba(X32[out], check_input=False)[:, 1]
            total[out] += _unweight(q, ratios[-1])
            count[out] += 1
        self.tree_weight_ratio_ = np.asarray(ratios)
        return np.divide(total, count, out=np.full_like(total, np.nan), where=count > 0)

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Class probabilities, prior-corrected; columns follow ``classes_``.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        ndarray of shape (n_samples, 2)
        """
        check_is_fitted(self)
        X32: NDArray[np.float32] = validate_data(self, X, dtype=np.float32, reset=False)
        # Correct each tree's leaf fractions before averaging: the correction is convex, so
        # correcting the forest's average would bias rates low (by 5x at 3 %). Trees release
        # the GIL while predicting, so chunks of them run in threads.
        trees = list(zip(self.forest_.estimators_, self.tree_weight_ratio_, strict=True))
        n_chunks = min(effective_n_jobs(self.n_jobs), len(trees))
        parts = Parallel(n_jobs=n_chunks, prefer="threads")(
            delayed(_sum_unweighted)(trees[k::n_chunks], X32) for k in range(n_chunks)
        )
        p = np.sum(parts, axis=0) / len(trees)
        return np.column_stack((1.0 - p, p))

    def predict(self, X: ArrayLike) -> NDArray[Any]:
        """The class of the larger probability (use :func:`~mqr_discover.anomaly.with_threshold` for a tuned one)."""
        proba = self.predict_proba(X)
        return self.classes_[np.argmax(proba, axis=1)]


def youden_threshold(y: ArrayLike, p_oob: ArrayLike) -> tuple[float, float]:
    """The decision threshold that maximises Youden's J over out-of-bag probabilities.

    Parameters
    ----------
    y : array-like of shape (n_samples,)
        Training labels, 1 (or True) for the positive class.
    p_oob : array-like of shape (n_samples,)
        Their out-of-bag positive probabilities (``AnomalyForest.oob_proba_``); NaN rows are
        left out.

    Returns
    -------
    threshold : float
        In [0, 1]; predict positive where p >= threshold.
    balanced_accuracy : float
        Of the out-of-bag predictions at that threshold.
    """
    y_arr, p = np.asarray(y).astype(int), np.asarray(p_oob, dtype=np.float64)
    seen = np.isfinite(p)
    fpr, tpr, thresholds = roc_curve(y_arr[seen], p[seen])
    best = int(np.argmax(tpr - fpr))
    return float(min(thresholds[best], 1.0)), float((tpr[best] + 1.0 - fpr[best]) / 2.0)


def with_threshold(
    forest: AnomalyForest, X: ArrayLike, y: ArrayLike, threshold: float
) -> FixedThresholdClassifier:
    """The fitted ``forest``, unchanged, predicting positive where p >= ``threshold``.

    Parameters
    ----------
    forest : AnomalyForest
        Fitted.
    X, y : array-like
        Its training rows (scikit-learn's wrapper checks them; the forest is not refitted).
    threshold : float
        Decision threshold on the positive probability.

    Returns
    -------
    FixedThresholdClassifier
        Fitted; ``estimator_.estimator`` is ``forest``.
    """
    wrapper = FixedThresholdClassifier(
        FrozenEstimator(forest), threshold=threshold, response_method="predict_proba"
    )
    return wrapper.fit(X, y)


def forest_of(decision: FixedThresholdClassifier) -> AnomalyForest:
    """The forest inside a :func:`~mqr_discover.anomaly.with_threshold` classifier."""
    forest: AnomalyForest = decision.estimator_.estimator
    return forest


def _unweight(q: NDArray[np.float64], ratio: float) -> NDArray[np.float64]:
    """Class-weighted positive fraction ``q`` -> unweighted positive rate.

    With weights ``w_pos / w_neg = ratio`` the leaf fraction is ``q = r n_pos / (r n_pos +
    n_neg)``, so the rate ``n_pos / (n_pos + n_neg)`` is ``q / (q + (1 - q) ratio)``.
    """
    den = q + (1.0 - q) * ratio
    return np.divide(q, den, out=np.zeros_like(q, dtype=np.float64), where=den > 0)


def _sum_unweighted(
    trees: list[tuple[Any, float]], X32: NDArray[np.float32]
) -> NDArray[np.float64]:
    """Sum over ``(tree, ratio)`` of each tree's prior-corrected positive probability."""
    total = np.zeros(X32.shape[0])
    for tree, ratio in trees:
        total += _unweight(tree.predict_proba(X32, check_input=False)[:, 1], ratio)
    return total
