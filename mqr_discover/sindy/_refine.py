"""The roller model's terms against the support found: the terms it needs, and the terms it never
has, tested on the data.

**Why a threshold alone cannot do it.** At extreme mobility ratios an equation holds terms of
very different sizes: at μ_⊥/μ_r = 1/40, ``dvx/dt`` holds the μ_r terms at about 3 of its
typical rate and the μ_⊥ g terms (``mx mz By^2``, ``my mz Bx By``) at 0.02–0.03. The sizes
are already dimensionless (a term's typical contribution over its equation's typical rate), so
no rescaling of the variables changes them; under noise the candidates that no model holds
come out of the full regression at the same sizes, so that every threshold either keeps
dozens of them or drops the small true terms, and the cross-validated error cannot tell
(terms of size 0.02 are 4e-4 of the rates' variance, below its standard error over folds).
At μ_⊥/μ_r = 40 the same happens the other way: the threshold the cross-validation picks keeps
groups of candidates no model holds that the data do not determine.

**What is done instead.** The mobilities estimated from the rates predict every coefficient
of the roller model (``model_terms``). Two kinds of term are then put *on trial*: those it
needs that the fit left out (*proposed*: added to the support), and the recovered ones that no
roller model has (*doubted*). Each stays only where the data determine it — a Wald test of
each term on trial, its standard error from the sandwich covariance over trajectories (which
are independent, whatever the correlations within one), at level ``refine_alpha`` split over
the terms on trial (Bonferroni); the least significant term on trial is dropped and the fit
repeated until every one left passes. The same test runs on every cross-validation fold and
bootstrap resample, on its own trajectories, so that the inclusion probabilities, the
intervals and the claim check see the procedure as a whole. Terms that no roller model holds
are never proposed, and those the data determine are kept: a dataset that follows another
model keeps its significant extra terms, and the structural warning says so.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reference_model import RollerParameters

from ._estimate import Estimate, claimed_coefficients, resampled_coefficients, structure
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
    never : ndarray of bool, shape (5, F)
        Terms no roller model has, at any mobilities.
    outside : ndarray of bool, shape (5, F)
        Recovered terms that the roller model never has.
    missing : ndarray of bool, shape (5, F)
        Terms it needs left out: predicted above a quarter of the smallest threshold, of one
        sign at the mobilities of 97.5 % of the bootstrap resamples.
    needed : ndarray of bool, shape (5, F)
        Every term it needs by that rule, kept or not (``missing`` is those left out).
    undetermined : ndarray of bool, shape (5, F)
        Terms left out predicted as large, whose sign the resamples' mobilities do not agree
        on (a term that vanishes near equal mobilities): the data cannot say whether the
        model needs them.
    predicted : ndarray, shape (5, F), or None
        Each term's predicted size at the estimated mobilities (None when one diverged).
    size : ndarray, shape (5, F)
        The recovered terms' sizes.
    """

    never: BoolArray
    outside: BoolArray
    missing: BoolArray
    needed: BoolArray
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
    never = ~np.any(structure(model) != 0, axis=2)  # zero rows of the (5, F, 5) structure
    kept = model.coef_ != 0
    needed = np.zeros_like(kept)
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
        resampled = resampled_coefficients(model, estimate)
        if len(resampled) >= 2:
            agree = np.sum(np.sign(resampled) == np.sign(coef), axis=0)
            same = agree >= 0.975 * len(resampled)
        large = predicted >= 0.25 * min(st.thresholds)
        needed = large & same
        undetermined = large & ~same & ~kept
    return ModelTerms(
        never,
        kept & never,
        needed & ~kept,
        needed,
        undetermined,
        predicted,
        term_sizes(model, model.coef_),
    )


class _Trial:
    """One group's regression over the trajectories drawn ``weights`` (K,) times, in the
    coordinates of an orthonormal basis ``basis`` (P, d₀) of the parameters the terms on trial
    may take: each trajectory's Gram matrix and products with the rates are projected once, so
    that each term dropped costs O(K d₀²), not O(K P²) (at 50 ms sampling a trial drops about a
    hundred terms, on each of a hundred resamples).

    The current support's parameters are ``basis @ reduced``, ``reduced`` (d₀, d) orthonormal.
    """

    def __init__(self, prob: Problem, rows: FloatArray, weights: FloatArray, basis: FloatArray):
        used = np.flatnonzero(weights > 0)
        self.n = len(used)
        self.weights = weights[used]
        self.basis = basis
        self.rows = rows @ basis  # (terms, d₀)
        # the noise-corrected sum made semi-definite before the projection, as the fits do
        self.gram = basis.T @ psd(np.einsum("k,kpq->pq", weights, prob.gram)) @ basis
        self.cross = (weights @ prob.cross) @ basis
        self.grams = basis.T @ (prob.gram[used] @ basis)  # (k, d₀, d₀)
        self.crosses = prob.cross[used] @ basis  # (k, d₀)
        self.reduced = np.eye(basis.shape[1])

    def fit(self) -> tuple[FloatArray, FloatArray]:
        """Least squares on the current support, and each term's standard error from the
        sandwich covariance over trajectories (small-sample factor n / (n - d)).

        Returns
        -------
        p : ndarray, shape (P,)
            Scaled parameters.
        se : ndarray, shape (n_terms,)
            Standard errors of ``rows @ p``.
        """
        m = self.reduced
        d = m.shape[1]
        if d == 0:
            return np.zeros(len(self.basis)), np.zeros(len(self.rows))
        h_inv = np.linalg.pinv(m.T @ self.gram @ m)
        x = m @ (h_inv @ (m.T @ self.cross))  # (d₀,)
        scores = (self.grams @ x - self.crosses) @ m  # (k, d)
        meat = (scores * self.weights[:, None]).T @ scores
        cov = h_inv @ meat @ h_inv * (self.n / max(self.n - d, 1))
        r = self.rows @ m
        se = np.sqrt(np.maximum(np.sum((r @ cov) * r, axis=1), 0.0))
        return self.basis @ x, se

    def drop(self, term: int) -> None:
        """Hold ``rows[term] @ p`` at zero from now on (a dimension less, unless the term
        already is: its row then lies in the span of those held)."""
        row = self.rows[term] @ self.reduced
        if float(np.linalg.norm(row)) > 1e-10 * float(np.linalg.norm(self.rows[term])):
            self.reduced = self.reduced @ constraint_basis(row[None], len(row))


def trial(
    prob: Problem,
    kept: BoolArray,
    proposed: BoolArray,
    doubted: BoolArray,
    weights: FloatArray,
    critical: float,
) -> tuple[FloatArray, BoolArray, FloatArray] | None:
    """Put terms of one group on trial (all masks over the group's flattened (equation,
    monomial) terms): add the ``proposed`` terms to the support ``kept``, then drop the least
    significant term on trial (proposed, or ``doubted`` among ``kept``) until every one left
    has ``|t| >= critical`` (a Wald test by trajectory: :class:`_Trial`).

    Returns
    -------
    (p, support, t) or None
        The scaled parameters on the final support, that support and every term's t (of a
        term dropped, its t when it was dropped); None when the support comes out as ``kept``
        (the fit stands as it was).
    """
    rows = prob.rows if prob.rows is not None else np.eye(len(prob.cross[0]))
    live = np.any(rows != 0, axis=1)
    support = kept | (proposed & live)
    on_trial = (proposed & live & ~kept) | (doubted & kept)
    at_drop = np.full(len(rows), np.nan)
    fits = _Trial(prob, rows, weights, constraint_basis(rows[live & ~support], len(rows[0])))
    while True:
        p, se = fits.fit()
        t = np.abs(rows @ p) / np.where(se > 0, se, np.inf)
        worst = int(np.argmin(np.where(on_trial, t, np.inf)))
        if not on_trial.any() or t[worst] >= critical:
            break
        at_drop[worst] = t[worst]
        support[worst] = on_trial[worst] = False
        fits.drop(worst)
    if np.array_equal(support, kept):
        return None
    return p, support, np.where(np.isnan(at_drop), t, at_drop)


def refine_support(model: MQRSindy, estimate: Estimate, st: SindySettings) -> MQRSindy:
    """The model after the trial of its terms (module docstring): the terms the roller model
    needs at ``estimate`` added, and the recovered terms no roller model has dropped, except
    where the data determine them.

    The fits without each cross-validation fold and on each bootstrap resample are tried the
    same way, on their own trajectories and supports: each proposes the terms needed at
    ``estimate`` that it left out and doubts the terms no roller model has that it kept, at
    ``refine_alpha`` split over its own terms on trial. The inclusion probabilities follow
    from the tried resamples. ``diagnostics_["support_trial"]`` lists the terms added to and
    dropped from the full-data fit, with their t and size.
    """
    from scipy.stats import norm

    terms = model_terms(model, estimate, st)
    stats = model.statistics_
    identity = st.library != "symmetric"
    problems = [Problem.of(g, stats, identity=identity) for g in model.groups_]
    n_traj = len(stats.counts)
    n_feat = model.coef_.shape[1]

    def on_trial(coef: FloatArray) -> tuple[BoolArray, BoolArray, float]:
        """The terms ``coef`` proposes and doubts (5, F), and the critical |t| over them."""
        kept = coef != 0
        proposed, doubted = terms.needed & ~kept, terms.never & kept
        n = int(proposed.sum() + doubted.sum())
        return proposed, doubted, float(norm.ppf(1 - st.refine_alpha / (2 * max(n, 1))))

    def refit(coef: FloatArray, weights: FloatArray) -> tuple[FloatArray, list[dict[str, Any]]]:
        out = coef.copy()
        changes: list[dict[str, Any]] = []
        proposed_all, doubted_all, critical = on_trial(coef)
        for prob in problems:
            eqs = list(prob.group.equations)
            kept = coef[eqs].ravel() != 0
            proposed, doubted = proposed_all[eqs].ravel(), doubted_all[eqs].ravel()
            if not (proposed.any() or doubted.any()):
                continue
            found = trial(prob, kept, proposed, doubted, weights, critical)
            if found is None:
                continue
            p, support, t = found
            out[eqs] = prob.coefficients(p)
            for i in np.flatnonzero(support != kept):
                changes.append(
                    {
                        "equation": STATE[eqs[i // n_feat]],
                        "index": i % n_feat,
                        "added": bool(support[i]),
                        "t": t[i],
                    }
                )
        return out, changes

    coef, changes = refit(model.coef_, np.ones(n_traj))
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
    proposed, doubted, critical = on_trial(model.coef_)
    n_proposed, n_doubted = int(proposed.sum()), int(doubted.sum())
    before = term_sizes(model, model.coef_)
    after = term_sizes(model, refined.coef_)
    refined.diagnostics_ = dict(model.diagnostics_)

    def listed(added: bool) -> list[dict[str, Any]]:
        sizes = after if added else before
        return [
            {
                "equation": c["equation"],
                "term": model.feature_names_[c["index"]],
                "t": float(c["t"]),
                "size": float(sizes[STATE.index(c["equation"]), c["index"]]),
            }
            for c in changes
            if c["added"] == added
        ]

    refined.diagnostics_["support_trial"] = {
        "rule": (
            "terms the roller model needs at the estimated mobilities (proposed) and recovered "
            "terms no roller model has (doubted), kept where a Wald test by trajectory gives "
            f"|t| >= {critical:.3g} (level {st.refine_alpha:g} over "
            f"{n_proposed + n_doubted} terms on trial)"
        ),
        "critical_t": critical,
        "n_proposed": n_proposed,
        "n_doubted": n_doubted,
        "added": listed(True),
        "dropped": listed(False),
    }
    return refined
