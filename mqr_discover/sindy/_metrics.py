"""Scores of a recovered coefficient matrix against the truth (the equations of docs/model.md)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _pair(recovered: ArrayLike, truth: ArrayLike) -> tuple[FloatArray, FloatArray]:
    rec = np.atleast_2d(np.asarray(recovered, dtype=np.float64))
    tru = np.atleast_2d(np.asarray(truth, dtype=np.float64))
    if rec.shape != tru.shape:
        raise ValueError(f"shapes differ: recovered {rec.shape}, truth {tru.shape}")
    return rec, tru


def support_scores(recovered: ArrayLike, truth: ArrayLike) -> dict[str, float]:
    """Precision, recall and F1 of the recovered support (non-zero entries) over the true one.

    Parameters
    ----------
    recovered, truth : array_like, shape (n_equations, n_features)

    Returns
    -------
    dict
        ``support_precision`` (true terms among the recovered ones; 1.0 if none was recovered),
        ``support_recall`` (recovered among the true terms), ``support_f1`` and the counts
        ``n_true_terms``, ``n_recovered_terms``, ``n_correct_terms``.
    """
    rec, tru = _pair(recovered, truth)
    found, true = rec != 0, tru != 0
    tp = int(np.sum(found & true))
    n_found, n_true = int(found.sum()), int(true.sum())
    precision = tp / n_found if n_found else 1.0
    recall = tp / n_true if n_true else 1.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    return {
        "support_precision": precision,
        "support_recall": recall,
        "support_f1": f1,
        "n_true_terms": n_true,
        "n_recovered_terms": n_found,
        "n_correct_terms": tp,
    }


def coef_rel_error(recovered: ArrayLike, truth: ArrayLike) -> float:
    """Relative coefficient error ‖Ξ − Ξ*‖_F / ‖Ξ*‖_F over all terms (spurious ones included)."""
    rec, tru = _pair(recovered, truth)
    return float(np.linalg.norm(rec - tru) / np.linalg.norm(tru))


def per_equation_errors(
    recovered: ArrayLike, truth: ArrayLike, equations: Sequence[str]
) -> dict[str, dict[str, float]]:
    """Per equation: relative coefficient error and support F1, keyed by equation name."""
    rec, tru = _pair(recovered, truth)
    out = {}
    for i, eq in enumerate(equations):
        s = support_scores(rec[i], tru[i])
        out[eq] = {
            "coef_rel_error": coef_rel_error(rec[i], tru[i]),
            "support_f1": s["support_f1"],
            "n_recovered_terms": s["n_recovered_terms"],
            "n_true_terms": s["n_true_terms"],
        }
    return out


def trajectory_rel_error(predicted: ArrayLike, reference: ArrayLike, scale: ArrayLike) -> float:
    """Relative L2 error of a trajectory, each variable divided by ``scale`` first.

    Parameters
    ----------
    predicted, reference : array_like, shape (n_samples, n_vars)
    scale : array_like, shape (n_vars,)
        Typical size of each variable (e.g. its standard deviation in the training data), so
        that velocities [µm/s] and moments [pAm2] weigh alike.

    Returns
    -------
    float
        ``‖(X − X_ref) / s‖_F / ‖X_ref / s‖_F``; ``inf`` if the prediction is not finite.
    """
    pred = np.asarray(predicted, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if pred.shape != ref.shape:
        return float("inf")
    s = np.asarray(scale, dtype=np.float64)
    if not np.all(np.isfinite(pred)):
        return float("inf")
    return float(np.linalg.norm((pred - ref) / s) / np.linalg.norm(ref / s))
