"""The sparse regression of SINDy on per-trajectory sufficient statistics.

Each trajectory contributes the Gram matrix of its regression rows and their products with the
rates; sums of these give exactly the least-squares problems of the stacked data, so that the
cross-validation by trajectory and the bootstrap over trajectories cost a few small matrix sums
instead of refits on 10⁴ rows. Equations that share parameters (a :class:`~._symmetry.Group`)
are one regression: their rows are stacked.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray
from sklearn.exceptions import ConvergenceWarning

from ._diagnostics import DependentInput
from ._library import STATE
from ._settings import SindySettings
from ._symmetry import Group

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: SR3 stopping at its iteration limit (its support is refitted by least squares: ``unbias``).
SR3_EXPECTED: tuple[tuple[type[Warning], str], ...] = (
    (ConvergenceWarning, re.escape("SR3 did not converge")),
)


@contextmanager
def expected_warnings(rules: tuple[tuple[type[Warning], str], ...]) -> Iterator[None]:
    """Ignore exactly the warnings of ``rules`` (category and message) inside the block."""
    with warnings.catch_warnings():
        for category, message in rules:
            warnings.filterwarnings("ignore", message=message, category=category)
        yield


def reduction_matrix(
    full: IntArray, keep_cols: IntArray, dependent: Sequence[DependentInput]
) -> FloatArray:
    """The map, shape (F_kept, F_full), from coefficients of the whole tensor library to the
    kept monomials that gives the same rates on the data.

    A monomial ``s u`` whose input factor ``u`` is dependent on the data (``u = Σ a_j u_j``)
    equals ``Σ a_j s u_j`` on every sample, so its coefficient is moved onto those.
    """
    n_state = len(STATE)
    index = {tuple(int(v) for v in row): i for i, row in enumerate(np.asarray(full))}
    kept_pos = {int(c): j for j, c in enumerate(keep_cols)}
    reduce = np.zeros((len(keep_cols), len(full)))
    for c, j in kept_pos.items():
        reduce[j, c] = 1.0
    relations = {tuple(d["exponents"]): d["combination"] for d in dependent}
    for i, row in enumerate(np.asarray(full)):
        u = tuple(int(v) for v in row[n_state:])
        if i in kept_pos or u not in relations:
            continue
        for exps, a in relations[u]:
            target = index[tuple(int(v) for v in row[:n_state]) + tuple(exps)]
            if target not in kept_pos:  # pragma: no cover - kept inputs are closed
                raise RuntimeError("input relation onto a dropped monomial")
            reduce[kept_pos[target], i] += a
    return reduce


def reduce_groups(groups: Sequence[Group], reduce: FloatArray, *, tol: float = 1e-9) -> list[Group]:
    """Groups over the kept monomials (:func:`reduction_matrix`), without the parameters that
    became linear combinations of others (or zero)."""
    out = []
    for g in groups:
        maps = np.einsum("kf,efp->ekp", reduce, g.maps)
        stacked = maps.reshape(-1, maps.shape[2])
        keep = _independent_columns(stacked, tol)
        out.append(Group(g.equations, maps[:, :, keep], [g.names[i] for i in keep]))
    return out


def _independent_columns(a: FloatArray, tol: float) -> list[int]:
    """Columns of ``a``, in order, that are not (within ``tol``) combinations of earlier ones."""
    basis: list[FloatArray] = []
    keep = []
    for j in range(a.shape[1]):
        col = a[:, j].copy()
        norm = np.linalg.norm(col)
        if norm == 0:
            continue
        for _ in range(2):  # Gram-Schmidt, twice for orthogonality
            for q in basis:
                col -= (q @ col) * q
        if np.linalg.norm(col) > tol * norm:
            basis.append(col / np.linalg.norm(col))
            keep.append(j)
    return keep


@dataclass(frozen=True, eq=False)
class Statistics:
    """Per-trajectory sufficient statistics over the kept monomials, columns pre-scaled to unit
    RMS (``col_scale``) so that the sums stay well within floating point.

    Attributes
    ----------
    gram : ndarray, shape (K, F, F)
    cross : ndarray, shape (K, F, 5)
    squares : ndarray, shape (K, 5)
    counts : ndarray of int, shape (K,)
        Rows per trajectory (samples, or test-function windows).
    col_scale : ndarray, shape (F,)
    full_gram : ndarray, shape (F_full, F_full)
        Of the whole tensor library (diagnostics), pre-scaled the same way.
    full_scale : ndarray, shape (F_full,)
        The pre-scaling of the whole library's columns.
    """

    gram: FloatArray
    cross: FloatArray
    squares: FloatArray
    counts: IntArray
    col_scale: FloatArray
    full_gram: FloatArray
    full_scale: FloatArray

    @property
    def n_total(self) -> int:
        return int(self.counts.sum())

    @classmethod
    def of(
        cls,
        thetas: Sequence[FloatArray],
        rows_y: Sequence[FloatArray],
        keep_cols: IntArray,
        scale: FloatArray | None = None,
    ) -> Statistics:
        """The statistics of rows ``thetas`` (each (n_rows_k, F_full)) and rates ``rows_y``
        (each (n_rows_k, 5)); ``scale`` (F_full,) pre-scales the columns (default: to unit
        RMS)."""
        n_rows = sum(len(y) for y in rows_y)
        if scale is None:
            full_scale = np.sqrt(sum(np.sum(np.square(th), axis=0) for th in thetas) / n_rows)
            full_scale[full_scale == 0] = 1.0
        else:
            full_scale = np.asarray(scale, dtype=np.float64)
        grams, cross, squares = [], [], []
        full_gram = np.zeros((len(full_scale), len(full_scale)))
        for th, y in zip(thetas, rows_y, strict=True):
            a = th / full_scale
            g = a.T @ a
            full_gram += g
            grams.append(g[np.ix_(keep_cols, keep_cols)])
            cross.append(a[:, keep_cols].T @ y)
            squares.append(np.sum(np.square(y), axis=0))
        return cls(
            gram=np.stack(grams),
            cross=np.stack(cross),
            squares=np.stack(squares),
            counts=np.array([len(y) for y in rows_y], dtype=np.int64),
            col_scale=full_scale[keep_cols],
            full_gram=full_gram,
            full_scale=full_scale,
        )

    def residuals(self, coef: FloatArray) -> FloatArray:
        """Per trajectory and equation, the sum of squared residuals of ``coef``.

        Parameters
        ----------
        coef : ndarray, shape (5, F)
            Coefficients of the (unscaled) kept monomials.

        Returns
        -------
        ndarray, shape (K, 5)
        """
        xi = coef * self.col_scale  # onto the pre-scaled columns
        quad = np.einsum("ef,kfg,eg->ke", xi, self.gram, xi)
        lin = np.einsum("ef,kfe->ke", xi, self.cross)
        return np.maximum(quad - 2 * lin + self.squares, 0.0)


@dataclass(frozen=True, eq=False)
class Problem:
    """One group's regression, scaled: parameters and rates at unit RMS.

    ``gram`` (K, P, P), ``cross`` (K, P), ``squares`` (K,) and ``counts`` (K,) per trajectory;
    a scaled parameter ``p`` gives the unscaled coefficients ``maps[e] @ (p * y_scale /
    col_scale)`` of the group's equations.
    """

    group: Group
    gram: FloatArray
    cross: FloatArray
    squares: FloatArray
    counts: IntArray
    col_scale: FloatArray
    y_scale: float
    rows: FloatArray | None

    @classmethod
    def of(cls, group: Group, stats: Statistics, identity: bool) -> Problem:
        """The group's regression from the per-trajectory statistics of the kept monomials
        (the rows of a group's equations are stacked: its Gram matrix is the sum over its
        equations of ``Pₑᵀ G Pₑ``, ``Pₑ`` the map of its parameters onto the equation's
        monomials)."""
        s = stats.col_scale
        pre = [group.maps[e] * s[:, None] for e in range(len(group.equations))]
        grams, cross, squares = [], [], []
        for k in range(len(stats.counts)):
            if identity:  # a monomial group: the statistics are already there
                e = group.equations[0]
                grams.append(stats.gram[k])
                cross.append(stats.cross[k, :, e])
                squares.append(stats.squares[k, e])
                continue
            g = np.zeros((group.n_params, group.n_params))
            b = np.zeros(group.n_params)
            for e, eq in enumerate(group.equations):
                # pre-scaled columns a = Θ / s: (a Pₑ)ᵀ(a Pₑ) = Pₑᵀ (aᵀa) Pₑ, (a Pₑ)ᵀ y = Pₑᵀ aᵀy
                g += pre[e].T @ stats.gram[k] @ pre[e]
                b += pre[e].T @ stats.cross[k, :, eq]
            grams.append(g)
            cross.append(b)
            squares.append(float(np.sum(stats.squares[k, list(group.equations)])))
        gram = np.stack(grams)
        counts = stats.counts * len(group.equations)
        n = counts.sum()
        # a noise-corrected sum of squares can come out negative where a candidate's signal is
        # below the noise it is corrected for: that column carries nothing measurable
        col = np.sqrt(np.maximum(np.diagonal(gram.sum(0)), 0.0) / n)
        col[col == 0] = 1.0
        ys = float(np.sqrt(np.sum(squares) / n)) or 1.0
        # The design is Θ P (non-identity) or the pre-scaled Θ / s (identity): the maps from
        # parameters to unscaled coefficients are P, or diag(1 / s).
        maps = np.diag(1.0 / s)[None] if identity else group.maps
        # The terms thresholded: each real monomial's scaled coefficient (its typical
        # contribution over the group's typical rate) as a function of the scaled parameters.
        rows = (
            None
            if identity
            else np.concatenate(
                [(s[:, None] * group.maps[e]) / col[None, :] for e in range(len(group.equations))]
            )
        )
        return cls(
            group=Group(group.equations, maps, group.names),
            gram=gram / np.outer(col, col),
            cross=np.stack(cross) / (col * ys),
            squares=np.asarray(squares) / ys**2,
            counts=counts,
            col_scale=col,
            y_scale=ys,
            rows=rows,
        )

    def coefficients(self, p: FloatArray) -> FloatArray:
        """Unscaled coefficients of the group's equations, shape (n_equations, F).

        A term the constrained fit set to zero comes out at rounding level (1e-16 of the
        rates); terms whose scaled size is below 1e-8 — far below any threshold — are exactly 0.
        """
        coef = np.einsum("efp,p->ef", self.group.maps, p * self.y_scale / self.col_scale)
        if self.rows is not None:
            scaled = (self.rows @ p).reshape(coef.shape)
            coef[np.abs(scaled) < 1e-8] = 0.0
        return coef

    def mse(self, p: FloatArray, trajectories: IntArray | slice = slice(None)) -> float:
        """Mean squared scaled residual of ``p`` over ``trajectories``."""
        g = self.gram[trajectories].sum(0)
        b = self.cross[trajectories].sum(0)
        c = self.squares[trajectories].sum()
        return float((p @ g @ p - 2 * p @ b + c) / self.counts[trajectories].sum())


def psd(gram: FloatArray) -> FloatArray:
    """``gram`` itself when positive semi-definite, else its nearest such matrix (negative
    eigenvalues set to zero): a Gram matrix corrected for noise (:mod:`._noise`) can lose a
    little of its definiteness along directions the data do not determine."""
    w, u = np.linalg.eigh(0.5 * (gram + gram.T))
    if w[0] >= 0:
        return gram
    return (u * np.maximum(w, 0.0)) @ u.T


def stlsq(
    gram: FloatArray,
    b: FloatArray,
    threshold: float,
    max_iter: int,
    active: NDArray[np.bool_] | None = None,
    rows: FloatArray | None = None,
) -> FloatArray:
    """Sequentially thresholded least squares (pysindy's ``STLSQ`` with ``alpha=0``) on the
    Gram form of the problem: ``min ‖Ap − y‖²`` with ``gram = AᵀA``, ``b = Aᵀy``.

    Each iteration solves the least-squares problem on the active terms and drops those below
    ``threshold``, until the support stops changing; the result is the least-squares fit on
    the final support. ``active`` (boolean, over the terms) starts from a support instead of
    every term.

    With ``rows`` (n_terms, P), the terms are ``rows @ p`` rather than ``p`` itself: the
    parameters are constrained so that every dropped term is exactly zero (the least-squares
    fit on the null space of the dropped rows), and the thresholds apply to the terms. A group
    of symmetric candidates is thresholded this way on its real monomials.
    """
    if rows is None:
        return _stlsq_plain(gram, b, threshold, max_iter, active)
    live = np.any(rows != 0, axis=1)
    support = live.copy() if active is None else np.asarray(active, dtype=bool) & live
    p = np.zeros(len(b))
    for _ in range(max_iter):
        if not support.any():
            return np.zeros(len(b))
        p = _constrained_lstsq(gram, b, rows[live & ~support])
        new = support & (np.abs(rows @ p) >= threshold)
        if new.sum() == support.sum():
            break
        support = new
    support &= np.abs(rows @ p) >= threshold
    return _constrained_lstsq(gram, b, rows[live & ~support]) if support.any() else np.zeros(len(b))


def constraint_basis(zero_rows: FloatArray, n: int) -> FloatArray:
    """An orthonormal basis, shape (n, d), of the parameters ``p`` (n,) with
    ``zero_rows @ p = 0`` (the null space of ``zero_rows``, rank to 1e-10 of its largest
    singular value)."""
    if not len(zero_rows):
        return np.eye(n)
    _, sv, vt = np.linalg.svd(zero_rows, full_matrices=True)
    rank = int(np.sum(sv > 1e-10 * sv[0])) if len(sv) and sv[0] > 0 else 0
    return np.asarray(vt[rank:].T)


def _constrained_lstsq(gram: FloatArray, b: FloatArray, zero_rows: FloatArray) -> FloatArray:
    """``argmin pᵀ G p − 2 bᵀ p`` subject to ``zero_rows @ p = 0``."""
    n = len(b)
    basis = constraint_basis(zero_rows, n)
    if basis.shape[1] == 0:
        return np.zeros(n)
    g = basis.T @ gram @ basis
    q = np.linalg.lstsq(g, basis.T @ b, rcond=None)[0]
    return basis @ q


def _stlsq_plain(
    gram: FloatArray,
    b: FloatArray,
    threshold: float,
    max_iter: int,
    active: NDArray[np.bool_] | None,
) -> FloatArray:
    n = len(b)
    jitter = 1e-12 * np.trace(gram) / max(n, 1)
    r = scipy.linalg.cholesky(gram + jitter * np.eye(n))
    q = scipy.linalg.solve_triangular(r, b, trans="T")
    support = np.ones(n, dtype=bool) if active is None else np.asarray(active, dtype=bool).copy()
    coef = np.zeros(n)
    for _ in range(max_iter):
        if not support.any():
            return np.zeros(n)
        coef = _lstsq_on(r, q, support)
        new = support & (np.abs(coef) >= threshold)
        if new.sum() == support.sum():
            break
        support = new
    support &= np.abs(coef) >= threshold
    return _lstsq_on(r, q, support) if support.any() else np.zeros(n)


def _lstsq_on(r: FloatArray, q: FloatArray, support: NDArray[np.bool_]) -> FloatArray:
    out = np.zeros(len(q))
    out[support] = np.linalg.lstsq(r[:, support], q, rcond=None)[0]
    return out


def path(
    gram: FloatArray,
    b: FloatArray,
    lams: FloatArray,
    st: SindySettings,
    rows: FloatArray | None = None,
) -> FloatArray:
    """Fits along the increasing thresholds, shape (n_thresholds, P): each threshold starts
    from the terms that survived the previous one (a warm path)."""
    if st.optimizer == "sr3" and rows is None:
        return _sr3_path(gram, b, lams, st)
    out = np.zeros((len(lams), len(b)))
    terms = (lambda p: p) if rows is None else (lambda p: rows @ p)
    active = None
    for li, lam in enumerate(lams):
        out[li] = stlsq(gram, b, float(lam), st.stlsq_max_iter, active, rows)
        active = terms(out[li]) != 0
        if not active.any():
            break
    return out


def _sr3_path(gram: FloatArray, b: FloatArray, lams: FloatArray, st: SindySettings) -> FloatArray:
    import pysindy as ps

    n = len(b)
    jitter = 1e-12 * np.trace(gram) / n
    r = scipy.linalg.cholesky(gram + jitter * np.eye(n))
    q = scipy.linalg.solve_triangular(r, b, trans="T")
    # Normalised so that rᵀr has a unit diagonal: nu then weighs the relaxation against a data
    # term of order one.
    norm = np.sqrt(np.mean(np.diag(gram)))
    out = np.zeros((len(lams), n))
    for li, lam in enumerate(lams):
        opt = ps.SR3(
            reg_weight_lam=ps.SR3.calculate_l0_weight(float(lam), st.sr3_nu),
            regularizer="L0",
            relax_coeff_nu=st.sr3_nu,
            max_iter=200,
            tol=1e-8,
            unbias=True,
        )
        with expected_warnings(SR3_EXPECTED):
            opt.fit(r / norm, q / norm)
        out[li] = opt.coef_[0]
    return out


@dataclass(frozen=True, eq=False)
class Selection:
    """The cross-validated threshold path of one group.

    ``cv_mse`` and ``cv_se`` (n_thresholds,): held-out mean squared scaled residual and its
    standard error over folds; ``chosen``: index of the selected threshold; ``path``
    (n_thresholds, P): full-data fits; ``fold_fits`` (n_folds, P) at the chosen threshold and
    ``folds``: the trajectories held out by each.
    """

    cv_mse: FloatArray
    cv_se: FloatArray
    chosen: int
    path: FloatArray
    fold_fits: FloatArray
    folds: list[IntArray]


def select(
    problem: Problem, lams: FloatArray, st: SindySettings, folds: list[IntArray]
) -> Selection:
    """Threshold of the group by cross-validation over trajectories (``min`` or ``1se``)."""
    k = len(problem.counts)
    cv = np.zeros((len(folds), len(lams)))
    fold_paths = []
    for f, val in enumerate(folds):
        train = np.setdiff1d(np.arange(k), val)
        p = path(
            psd(problem.gram[train].sum(0)), problem.cross[train].sum(0), lams, st, problem.rows
        )
        fold_paths.append(p)
        cv[f] = [problem.mse(p[li], val) for li in range(len(lams))]
    full = path(psd(problem.gram.sum(0)), problem.cross.sum(0), lams, st, problem.rows)
    mse, se = cv.mean(0), cv.std(0, ddof=1) / np.sqrt(len(folds))
    best = int(np.argmin(mse))
    chosen = (
        best if st.selection == "min" else int(np.flatnonzero(mse <= mse[best] + se[best]).max())
    )
    fold_fits = np.stack([p[chosen] for p in fold_paths])
    return Selection(mse, se, chosen, full, fold_fits, folds)


def folds_by_trajectory(n: int, n_folds: int, rng: np.random.Generator) -> list[IntArray]:
    """Trajectories split at random into ``min(n_folds, n)`` folds."""
    return list(np.array_split(rng.permutation(n), min(n_folds, n)))


def resample_weights(k: int, n: int, rng: np.random.Generator) -> FloatArray:
    """How often each of ``k`` trajectories is drawn in each of ``n`` resamples with
    replacement, shape (n, k)."""
    out = np.zeros((n, k))
    for row in out:
        row[:] = np.bincount(rng.integers(0, k, size=k), minlength=k)
    return out


def bootstrap_fits(
    problems: Sequence[Problem],
    lams: FloatArray,
    chosen: Sequence[int],
    st: SindySettings,
    rng: np.random.Generator,
) -> tuple[FloatArray, FloatArray]:
    """Refits on ``n_bootstrap`` resamples of the trajectories at the chosen thresholds (one
    STLSQ fit from every candidate, as pysindy's ``EnsembleOptimizer`` does, not the path).

    Returns
    -------
    weights : ndarray, shape (n_bootstrap, K)
        How often each trajectory was drawn.
    fits : ndarray, shape (n_bootstrap, 5, F)
        Unscaled coefficients of the kept monomials.
    """
    k = len(problems[0].counts)
    n_feat = problems[0].group.maps.shape[1]
    weights = resample_weights(k, st.n_bootstrap, rng)
    fits = np.zeros((st.n_bootstrap, len(STATE), n_feat))
    for b, w in enumerate(weights):
        for prob, c in zip(problems, chosen, strict=True):
            g = psd(np.einsum("k,kpq->pq", w, prob.gram))
            v = np.einsum("k,kp->p", w, prob.cross)
            if st.optimizer == "sr3" and prob.rows is None:
                p = path(g, v, lams[c : c + 1], st)[0]
            else:
                p = stlsq(g, v, float(lams[c]), st.stlsq_max_iter, None, prob.rows)
            fits[b, list(prob.group.equations)] = prob.coefficients(p)
    return weights, fits
