"""scikit-learn's own estimator checks on the anomaly classifier."""

from __future__ import annotations

from sklearn.utils.estimator_checks import parametrize_with_checks

from mqr_discover.anomaly._model import AnomalyClassifier


def _expected_failures(estimator: AnomalyClassifier) -> dict[str, str]:
    return {
        "check_classifiers_train": "predict applies the decision threshold chosen on "
        "out-of-bag predictions (threshold_), not argmax of predict_proba: the class is rare",
    }


@parametrize_with_checks(
    [AnomalyClassifier(n_estimators=10, n_jobs=1, random_state=0)],
    expected_failed_checks=_expected_failures,
)
def test_sklearn_estimator_checks(estimator, check):
    check(estimator)
