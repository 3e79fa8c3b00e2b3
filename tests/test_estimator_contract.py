"""scikit-learn's own estimator checks on every fitted object of the package, with no
expected failure, and the tuned threshold tested for what it is."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.model_selection import FixedThresholdClassifier
from sklearn.utils.estimator_checks import parametrize_with_checks

from mqr_discover.anomaly import AnomalyForest, with_threshold, youden_threshold
from mqr_discover.explanation import GroupRule


@parametrize_with_checks(
    [
        AnomalyForest(n_estimators=10, n_jobs=1, random_state=0),
        # the wrapper the model file holds, around the forest (at its default threshold: the
        # check that predict is the argmax of predict_proba holds only there, by design)
        FixedThresholdClassifier(
            AnomalyForest(n_estimators=10, n_jobs=1, random_state=0),
            response_method="predict_proba",
        ),
        GroupRule(random_state=0),
    ]
)
# scikit-learn's checks fit on 10-15 samples, where half of them (the forest's max_samples)
# is a small bootstrap, and feed NaN labels, which its FixedThresholdClassifier casts before
# refusing them (it warns so around any estimator): both warnings are about the checks' data.
@pytest.mark.filterwarnings("ignore:Using the fractional value max_samples:UserWarning:sklearn")
@pytest.mark.filterwarnings("ignore:invalid value encountered in cast:RuntimeWarning:sklearn")
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)


def test_the_tuned_threshold_flags_what_reaches_it_and_keeps_the_forest():
    rng = np.random.default_rng(1)
    X = rng.uniform(size=(3000, 2))
    y = (rng.uniform(size=3000) < 0.02 + 0.3 * (X[:, 0] > 0.8)).astype(int)
    forest = AnomalyForest(n_estimators=30, n_jobs=1, random_state=0).fit(X, y)
    threshold, balanced = youden_threshold(y, forest.oob_proba_)
    decision = with_threshold(forest, X, y, threshold)
    assert decision.estimator_.estimator is forest  # not refitted
    p = forest.predict_proba(X)[:, 1]
    np.testing.assert_array_equal(decision.predict(X), (p >= threshold).astype(int))
    np.testing.assert_array_equal(decision.predict_proba(X), forest.predict_proba(X))
    # a rare class: the tuned threshold sits far below 0.5 and flags more than the argmax does
    assert 0 < threshold < 0.5
    assert decision.predict(X).sum() > forest.predict(X).sum()
    assert balanced > 0.7
