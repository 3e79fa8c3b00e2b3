"""The roller model's terms against the support found, and the terms it needs tested on the data.

**Why a threshold alone cannot do it.** At extreme mobility ratios an equation holds terms of
very different sizes: at μ_⊥/μ_r = 1/40, ``dvx/dt`` holds the μ_r terms at about 3 of its
typical rate and the μ_⊥ g terms (``mx mz By^2``, ``my mz Bx By``) at 0.02–0.03. The sizes
are already dimensionless (a term's typical contribution over its equation's typical rate), so
no rescaling of the variables changes them; under noise the candidates that no model holds
come out of the full regression at the same sizes, so that every threshold either keeps
dozens of them or drops the small true terms, and the cross-validated error cannot tell
(terms of size 0.02 are 4e-4 of the rates' variance, below its standard error over folds).

**What is done instead.** The mobilities estimated from the support found predict every
coefficient of the roller model (``model_terms``); the terms it needs that the fit left
out are then *proposed*, not imposed: they are added to the support and kept only where the
data determine them — a Wald test of each added term, its standard error from the sandwich
covariance over trajectories (which are independent, whatever the correlations within one),
at level ``refine_alpha`` split over the terms proposed (Bonferroni); the least significant
proposed term is dropped and the fit repeated until every proposed term left passes. The
same test runs on every cross-validation fold and bootstrap resample, on its own
trajectories, so that the inclusion probabilities, the intervals and the claim check see the
procedure as a whole. Terms that no roller model holds are never proposed; a dataset that
follows another model gets no significant proposals, and the structural warning still says
so.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reference_model import RollerParameters

from ._estimate import Estimate, claimed_coefficients, structure
from ._library import STATE
from ._model import MQRSindy
from ._regression import Problem, constraint_basis, psd
from ._settings import SindySettings

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

MOBILITIES = ("mu_r", "mu_perp", "mu_t")


@dataclass(frozen=True, eq=False)
class ModelTerms:
    """The support found against the roller model at the estimated mobilities.

    Attributes
    ----------
    outside : ndarray of bool, shape (5, F)
        Recovered terms that the roller model never has.
    missing : ndarray of bool, shape (5, F)
        Terms it needs left out: predicted above a quarter of the smallest threshold, of one
        sign at the mobilities of 97.5 % of the bootstrap resamples.
    undetermined : ndarray of bool, shape (5, F)
        Terms left out predicted as large, whose sign the resamples' mobilities do not agree
        on (a term that vanishes near equal mobilities): the data cannot say whether the
        model needs them.
    predicted : ndarray, shape (5, F), or None
        Each term's predicted size at the estimated mobilities (None when one diverged).
    size : ndarray, shape (5, F)
        The recovered terms' sizes.
    """

    outside: BoolArray
    missing: BoolArray
    undetermined: BoolArray
    predicted: FloatArray | None
    size: FloatArray


def term_sizes(model: MQRSindy, coef: FloatArray) -> FloatArray:
    """Sizes of the terms ``coef`` (5, F): typical contribution over the equation's typical
    rate, as the thresholds read them (dimensionless)."""
    stats = model.statistics_
    y_rms = np.sqrt(stats.squares.sum(0) / stats.n_total)
    y_rms = np.where(y_rms > 0, y_rms, 1.0)
    return np.abs(coef) * stats.col_scale[None, :] / y_rms[:, None]


def model_terms(model: MQRSindy, estimate: Estimate, st: SindySettings) -> ModelTerms:
    """The recovered terms the roller model does not have, and those it needs left out."""
    basis = structure(model)  # (5, F, 5): zero rows are terms the model never has
    kept = model.coef_ != 0
    outside = kept & ~np.any(basis != 0, axis=2)
    missing = np.zeros_like(kept)
    undetermined = np.zeros_like(kept)
    mu = [estimate.value[k] for k in MOBILITIES]
    predicted = None
    if all(np.isfinite(mu)):
        params = RollerParameters(radius_m=estimate.radius_m, mu_r=mu[0], mu_perp=mu[1], mu_t=mu[2])
        coef = claimed_coefficients(model, params)
        predicted = term_sizes(model, coef)
        # needed: above a quarter of the smallest threshold, and of one sign at the mobilities
        # of nearly every resample (a term that vanishes at equal mobilities is not needed)
        same = np.ones_like(kept)
        if estimate.resamples is not None and len(estimate.resamples) >= 2:
            agree = np.zeros(coef.shape)
            for mu_b in estimate.resamples:
                p_b = RollerParameters(
                    radius_m=estimate.radius_m, mu_r=mu_b[0], mu_perp=mu_b[1], mu_t=mu_b[2]
                )
                agree += np.sign(claimed_coefficients(model, p_b)) == np.sign(coef)
            same = agree >= 0.975 * len(estimate.resamples)
        large = ~kept & (predicted >= 0.25 * min(st.thresholds))
        missing = large & same
        undetermined = large & ~same
    return ModelTerms(outside, missing, undetermined, predicted, term_sizes(model, model.coef_))


def _wald_fit(
    prob: Problem, rows: FloatArray, support: BoolArray, weights: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Least squares of ``prob`` on ``support`` (terms ``rows @ p``, the others held at 0) over
    the trajectories weighted by ``weights`` (K,), and each term's standard error from the
    sandwich covariance over trajectories (small-sample factor n / (n - d)).

    Returns
    -------
    p : ndarray, shape (P,)
        Scaled parameters.
    se : ndarray, shape (n_terms,)
        Standard errors of ``rows @ p``.
    """
    live = np.any(rows != 0, axis=1)
    gram = psd(np.einsum("k,kpq->pq", weights, prob.gram))
    b = weights @ prob.cross
    basis = constraint_basis(rows[live & ~support], len(b))
    if basis.shape[1] == 0:
        return np.zeros(len(b)), np.zeros(len(rows))
    h = basis.T @ gram @ basis
    h_inv = np.linalg.pinv(h)
    p = basis @ (h_inv @ (basis.T @ b))
    scores = (np.einsum("kpq,q->kp", prob.gram, p) - prob.cross) @ basis  # (K, d)
    meat = np.einsum("k,ki,kj->ij", weights, scores, scores)
    n, d = int(np.count_nonzero(weights)), basis.shape[1]
    cov = h_inv @ meat @ h_inv * (n / max(n - d, 1))
    r = rows @ basis
    se = np.sqrt(np.maximum(np.einsum("ti,ij,tj->t", r, cov, r), 0.0))
    return p, se


def propose(
    prob: Problem,
    kept: BoolArray,
    proposed: BoolArray,
    weights: FloatArray,
    critical: float,
) -> tuple[FloatArray, BoolArray, FloatArray] | None:
    """Add the ``proposed`` terms to the support ``kept`` of one group (both over the group's
    flattened (equation, monomial) terms) and drop the least significant proposed term until
    every one left has ``|t| >= critical``.

    Returns
    -------
    (p, added, t) or None
        The scaled parameters on the final support, the proposed terms it keeps, and every
        term's t; None when no proposed term is kept (the fit stands as it was).
    """
    rows = prob.rows if prob.rows is not None else np.eye(len(prob.cross[0]))
    live = np.any(rows != 0, axis=1)
    test = proposed & live & ~kept
    while test.any():
        p, se = _wald_fit(prob, rows, kept | test, weights)
        t = np.abs(rows @ p) / np.where(se > 0, se, np.inf)
        worst = int(np.argmin(np.where(test, t, np.inf)))
        if t[worst] >= critical:
            return p, test, t
        test[worst] = False
    return None


def refine_support(model: MQRSindy, estimate: Estimate, st: SindySettings) -> MQRSindy:
    """The model with the terms the roller model needs at ``estimate`` added where the data
    determine them (module docstring); ``model`` itself when none is proposed or kept.

    The fits without each cross-validation fold and on each bootstrap resample are refined
    the same way, on their own trajectories, with the same proposals; the inclusion
    probabilities follow from the refined resamples. ``diagnostics_["support_additions"]``
    lists the terms added to the full-data fit with their t and size.
    """
    from scipy.stats import norm

    terms = model_terms(model, estimate, st)
    n_proposed = int(terms.missing.sum())
    if n_proposed == 0:
        return model
    critical = float(norm.ppf(1 - st.refine_alpha / (2 * n_proposed)))
    stats = model.statistics_
    identity = st.library != "symmetric"
    problems = [Problem.of(g, stats, identity=identity) for g in model.groups_]
    n_traj = len(stats.counts)

    def refit(coef: FloatArray, weights: FloatArray) -> tuple[FloatArray, list[dict[str, Any]]]:
        out = coef.copy()
        added: list[dict[str, Any]] = []
        for prob in problems:
            eqs = list(prob.group.equations)
            proposed = terms.missing[eqs].ravel()
            if not proposed.any():
                continue
            found = propose(prob, coef[eqs].ravel() != 0, proposed.copy(), weights, critical)
            if found is None:
                continue
            p, new, t = found
            out[eqs] = prob.coefficients(p)
            n_feat = coef.shape[1]
            for i in np.flatnonzero(new):
                added.append({"equation": STATE[eqs[i // n_feat]], "index": i % n_feat, "t": t[i]})
        return out, added

    coef, added = refit(model.coef_, np.ones(n_traj))
    if not added:
        return model
    refined = copy.copy(model)
    refined.coef_ = coef
    folds = np.zeros_like(model.fold_coef_)
    for f, held in enumerate(model.folds_):
        w = np.ones(n_traj)
        w[held] = 0.0
        folds[f] = refit(model.fold_coef_[f], w)[0]
    refined.fold_coef_ = folds
    boot = np.stack(
        [
            refit(c, w)[0]
            for c, w in zip(model.bootstrap_coef_, model.bootstrap_weights_, strict=True)
        ]
    )
    refined.bootstrap_coef_ = boot
    refined.inclusion_probability_ = np.mean(boot != 0, axis=0)
    if st.optimizer == "ensemble":
        keep = refined.inclusion_probability_ >= st.ensemble_inclusion
        refined.coef_ = np.where(keep, np.median(boot, axis=0), 0.0)
    sizes = term_sizes(model, refined.coef_)
    refined.diagnostics_ = dict(model.diagnostics_)
    refined.diagnostics_["support_additions"] = {
        "rule": (
            "terms the roller model needs at the mobilities estimated from the support found, "
            f"kept where a Wald test by trajectory gives |t| >= {critical:.3g} (level "
            f"{st.refine_alpha:g} over {n_proposed} proposed terms)"
        ),
        "n_proposed": n_proposed,
        "added": [
            {
                "equation": a["equation"],
                "term": model.feature_names_[a["index"]],
                "t": float(a["t"]),
                "size": float(sizes[STATE.index(a["equation"]), a["index"]]),
            }
            for a in added
        ],
    }
    return refined
