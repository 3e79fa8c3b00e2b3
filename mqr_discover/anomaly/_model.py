"""The anomaly classifier: a class-weighted random forest with a recorded decision threshold."""

from __future__ import annotations

from typing import Any

import numpy as np
from joblib import Parallel, delayed, effective_n_jobs
from numpy.typing import ArrayLike, NDArray
from sklearn.base import BaseEstimator, ClassifierMixin
from sklearn.ensemble import RandomForestClassifier
from sklearn.metrics import roc_curve
from sklearn.utils.multiclass import check_classification_targets, type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data

#: How the decision threshold is chosen (recorded in ``metrics.json``).
THRESHOLD_RULE = (
    "maximise Youden's J = TPR - FPR (the same as maximising balanced accuracy) over the "
    "out-of-bag probabilities of the training set; the test set is not used"
)


class AnomalyClassifier(ClassifierMixin, BaseEstimator):
    """Random forest for a rare positive class, with prior-corrected probabilities.

    The forest is fitted with ``class_weight="balanced"`` so that the rare class shapes the
    splits. Its leaf fractions are then class-weighted; :meth:`predict_proba` undoes the
    weighting (odds times ``w_neg / w_pos``), so that ``predict_proba(X)[:, 1]`` estimates the
    actual rate of the positive class and can be compared with simulated rates. The decision
    threshold of :meth:`predict` is chosen by :data:`THRESHOLD_RULE` on out-of-bag predictions.

    Parameters
    ----------
    n_estimators : int
        Number of trees.
    max_samples : float
        Fraction of the training rows drawn (bootstrap) for each tree.
    min_samples_leaf : int
        Minimum rows in a leaf; also limits the size of the saved model.
    max_features : float, int, str or None
        Features considered per split, as for ``RandomForestClassifier``.
    n_jobs : int or None
        Parallel jobs for fitting and predicting.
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
    threshold_ : float
        Decision threshold on the prior-corrected positive probability.
    oob_balanced_accuracy_ : float
        Balanced accuracy of the out-of-bag predictions at ``threshold_``.
    n_features_in_ : int
    feature_names_in_ : ndarray of str
        Only when fitted on a DataFrame.
    """

    def __init__(
        self,
        n_estimators: int = 160,
        max_samples: float = 0.5,
        min_samples_leaf: int = 5,
        max_features: float | int | str | None = 0.5,
        n_jobs: int | None = None,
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

    def fit(self, X: ArrayLike, y: ArrayLike) -> AnomalyClassifier:
        """Fit the forest and choose the decision threshold.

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
                "Only binary classification is supported: AnomalyClassifier needs exactly two "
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
        p_oob, seen = self._calibrate_oob(X_arr, codes)
        fpr, tpr, thresholds = roc_curve(codes[seen], p_oob[seen])
        best = int(np.argmax(tpr - fpr))
        self.threshold_ = float(min(thresholds[best], 1.0))
        self.oob_balanced_accuracy_ = float((tpr[best] + 1.0 - fpr[best]) / 2.0)
        return self

    def _calibrate_oob(
        self, X: NDArray[np.float64], codes: NDArray[np.intp]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Set each tree's class-weight ratio and return the prior-corrected out-of-bag
        probability of each training row, with which rows have one (a row drawn into every
        tree's bootstrap has none)."""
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
        seen = count > 0
        return np.divide(total, count, out=np.zeros_like(total), where=seen), seen

    def predict_proba(self, X: ArrayLike) -> NDArray[np.float64]:
        """Class probabilities, prior-corrected; columns follow ``classes_``."""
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
        """``classes_[1]`` where the positive probability reaches ``threshold_``."""
        p = self.predict_proba(X)[:, 1]
        return self.classes_[(p >= self.threshold_).astype(np.intp)]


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
