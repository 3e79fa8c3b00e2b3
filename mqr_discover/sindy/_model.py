"""The SINDy estimator for MQR trajectories: differentiation, library, sparse fit, selection.

pysindy 2.1 supplies the differentiation (``FiniteDifference``, ``SmoothedFiniteDifference``)
and the sparse regression (``STLSQ``); the library is a pysindy feature library
(:class:`~mqr_discover._sindy_library.MonomialLibrary`). The regression runs on per-trajectory
sufficient statistics (Gram matrices), which gives exactly the least-squares problems of the
stacked data at a fraction of the cost and makes cross-validation by trajectory cheap.
"""

from __future__ import annotations

import re
import warnings
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
import pysindy as ps
import scipy.linalg
from numpy.typing import NDArray
from pysindy.utils import AxesArray
from scipy.integrate import solve_ivp
from sklearn.exceptions import ConvergenceWarning

from reference_model import rotating_field

from ._diagnostics import dependent_input_monomials, drop_input_factors, gram_diagnostics
from ._library import INPUTS, STATE, MonomialLibrary, evaluate_monomials, tensor_exponents

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

try:  # pysindy's own category (private module in pysindy 2.1)
    from pysindy.utils._axes import AxesWarning
except ImportError:  # pragma: no cover - a later pysindy
    AxesWarning = SyntaxWarning  # type: ignore[assignment,misc]  # its base class in pysindy 2.1

#: Warnings the fit expects, as (category, message regex): nothing else is filtered.
#: STLSQ stopping at ``stlsq_max_iter`` on one threshold of the path (the next threshold starts
#: from the support it reached), or cutting every term at a high threshold (an empty equation is
#: a point of the path, scored by the cross-validation like any other).
STLSQ_EXPECTED: tuple[tuple[type[Warning], str], ...] = (
    (ConvergenceWarning, re.escape("STLSQ did not converge")),
    (UserWarning, re.escape("Sparsity parameter is too big")),
)
#: SR3 stopping at its iteration limit (its support is refitted by least squares: ``unbias``).
SR3_EXPECTED: tuple[tuple[type[Warning], str], ...] = (
    (ConvergenceWarning, re.escape("SR3 did not converge")),
)
#: pysindy's ``WeakPDELibrary`` labelling axes of a 1-D intermediate array.
WEAK_EXPECTED: tuple[tuple[type[Warning], str], ...] = (
    (AxesWarning, r"\d+ axes labeled for array with \d+ axes"),
)


@contextmanager
def _expected(rules: tuple[tuple[type[Warning], str], ...]) -> Iterator[None]:
    """Ignore exactly the warnings of ``rules`` (category and message) inside the block."""
    with warnings.catch_warnings():
        for category, message in rules:
            warnings.filterwarnings("ignore", message=message, category=category)
        yield


class IntegrationError(ValueError):
    """The recovered equations could not be integrated (the integrator itself failed)."""


Differentiation = Literal["auto", "finite_difference", "savgol"]
Optimizer = Literal["stlsq", "sr3", "ensemble"]
Formulation = Literal["strong", "weak"]


@dataclass(frozen=True)
class SindySettings:
    """Settings of :class:`MQRSindy` (all dimensionless unless stated).

    Attributes
    ----------
    state_degree, input_degree : int
        The library is every monomial of ``vx vy mx my mz`` of degree <= ``state_degree`` times
        every monomial of ``Bx By dBx dBy`` of degree <= ``input_degree``, minus the input
        monomials that are exact linear combinations of earlier ones on the data.
    differentiation : {"auto", "finite_difference", "savgol"}
        ``finite_difference``: central differences of order ``fd_order`` on the raw samples.
        ``savgol``: pysindy's ``SmoothedFiniteDifference`` (Savitzky–Golay smoothing of the
        states, used for the library too). ``auto``: ``savgol`` when the noise estimated from the
        data exceeds ``auto_noise_level``, else ``finite_difference``.
    fd_order : int
        Order of accuracy of the finite differences.
    savgol_window, savgol_polyorder : int
        Savitzky–Golay window [samples] and polynomial order.
    auto_noise_level : float
        Noise level (fraction of a variable's standard deviation, estimated from 4th differences)
        above which ``auto`` smooths.
    thresholds : tuple of float
        STLSQ thresholds tried, on coefficients of the scaled problem (library columns and
        derivatives scaled to unit RMS): a term whose typical contribution is below this fraction
        of the typical rate of its equation is cut.
    cv_folds : int
        Folds of the cross-validation by trajectory that selects the threshold.
    selection : {"1se", "min"}
        Per equation, ``min`` takes the threshold of least held-out derivative error, ``1se`` the
        largest threshold whose error is within one standard error of that minimum.
    stlsq_max_iter : int
        STLSQ iterations.
    collinearity_tol : float
        Relative residual under which an input monomial counts as dependent.
    optimizer : {"stlsq", "sr3", "ensemble"}
        Sparse regression along the threshold path (docs/sindy.md, "Optimizers, measured").
        ``stlsq``: pysindy ``STLSQ``, warm path. ``sr3``: pysindy ``SR3`` with the L0 penalty of
        the same threshold (``reg_weight_lam = threshold² / (2 nu)``), refitted on its support.
        ``ensemble``: the ``stlsq`` fit, then ``ensemble_models`` STLSQ paths on bootstrap
        resamples of the *trajectories* at each equation's selected threshold; the coefficients
        are the medians (bragging), a term is kept when its inclusion probability is at least
        ``ensemble_inclusion``.
    formulation : {"weak", "strong"}
        ``weak`` (default, measured better under noise: docs/sindy.md). ``strong``: regress the differentiated states on the library at the samples. ``weak``:
        pysindy's ``WeakPDELibrary`` over the same monomials: per trajectory ``weak_subdomains``
        random windows of half-width ``weak_half_width_s`` with test functions
        ``(1 - s²)^weak_p``; the rate is integrated by parts onto the test function (no
        differentiation, no smoothing: ``differentiation`` and the ``savgol_*``/``fd_order``
        settings are ignored).
    sr3_nu : float
        Relaxation ``nu`` of SR3 (on the problem normalised to a unit-diagonal Gram matrix).
    ensemble_models : int
        Bootstrap resamples of the trajectories.
    ensemble_inclusion : float
        Inclusion probability a term needs to be kept, in (0, 1].
    weak_subdomains : int
        Test-function windows per trajectory (``K`` of ``WeakPDELibrary``).
    weak_half_width_s : float
        Half-width of a window [s] (``H_xt``).
    weak_p : int
        Exponent of the test function.
    """

    state_degree: int = 2
    input_degree: int = 2
    differentiation: Differentiation = "auto"
    fd_order: int = 4
    savgol_window: int = 9
    savgol_polyorder: int = 3
    auto_noise_level: float = 1e-3
    thresholds: tuple[float, ...] = (0.01, 0.02, 0.035, 0.06, 0.1, 0.17, 0.3, 0.5)
    cv_folds: int = 5
    selection: Literal["1se", "min"] = "1se"
    stlsq_max_iter: int = 20
    collinearity_tol: float = 1e-8
    optimizer: Optimizer = "stlsq"
    formulation: Formulation = "weak"
    sr3_nu: float = 1.0
    ensemble_models: int = 30
    ensemble_inclusion: float = 0.5
    weak_subdomains: int = 100
    weak_half_width_s: float = 0.05
    weak_p: int = 4

    def __post_init__(self) -> None:
        if self.state_degree < 1 or self.input_degree < 1:
            raise ValueError("state_degree and input_degree must be >= 1")
        if self.differentiation not in ("auto", "finite_difference", "savgol"):
            raise ValueError(f"unknown differentiation {self.differentiation!r}")
        if self.savgol_window % 2 == 0 or self.savgol_window <= self.savgol_polyorder:
            raise ValueError("savgol_window must be odd and larger than savgol_polyorder")
        if not self.thresholds or any(not t > 0 for t in self.thresholds):
            raise ValueError("thresholds must be a non-empty list of positive numbers")
        if self.cv_folds < 2:
            raise ValueError("cv_folds must be >= 2")
        if self.selection not in ("1se", "min"):
            raise ValueError(f"unknown selection {self.selection!r}")
        if self.optimizer not in ("stlsq", "sr3", "ensemble"):
            raise ValueError(f"unknown optimizer {self.optimizer!r}")
        if self.formulation not in ("strong", "weak"):
            raise ValueError(f"unknown formulation {self.formulation!r}")
        if not self.sr3_nu > 0:
            raise ValueError("sr3_nu must be > 0")
        if self.ensemble_models < 2:
            raise ValueError("ensemble_models must be >= 2")
        if not 0 < self.ensemble_inclusion <= 1:
            raise ValueError("ensemble_inclusion must be in (0, 1]")
        if self.weak_subdomains < 1 or self.weak_p < 1:
            raise ValueError("weak_subdomains and weak_p must be >= 1")
        if not self.weak_half_width_s > 0:
            raise ValueError("weak_half_width_s must be > 0")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return asdict(self)


def estimate_noise(x: Sequence[FloatArray]) -> FloatArray:
    """Noise of each column as a fraction of its standard deviation, from 4th differences.

    For white noise of variance σ², the 4th difference has variance 70 σ²; a smooth signal
    sampled finely contributes (ω Δt)^4 of its amplitude. The median absolute deviation keeps the
    estimate robust to fast transients.

    Parameters
    ----------
    x : sequence of ndarray, each (n_samples, n_vars)

    Returns
    -------
    ndarray, shape (n_vars,)
    """
    d4 = np.concatenate([np.diff(xi, n=4, axis=0) for xi in x if len(xi) > 4])
    sigma = 1.4826 * np.median(np.abs(d4), axis=0) / np.sqrt(70.0)
    std = np.concatenate(x).std(axis=0)
    return sigma / np.where(std > 0, std, 1.0)  # type: ignore[no-any-return]


@dataclass(frozen=True, eq=False)
class _Statistics:
    """Per-trajectory sufficient statistics of the scaled regression (columns at unit RMS).

    ``gram`` (K, F, F) and ``cross`` (K, F, 5) over the kept columns, ``squares`` (K, 5) and
    ``counts`` (K,) per trajectory; ``full_gram`` over the whole library for diagnostics.
    """

    gram: FloatArray
    cross: FloatArray
    squares: FloatArray
    counts: IntArray
    full_gram: FloatArray
    col_scale: FloatArray
    y_scale: FloatArray

    @property
    def n_total(self) -> int:
        return int(self.counts.sum())

    @classmethod
    def of(
        cls, thetas: list[FloatArray], rows_y: list[FloatArray], keep_cols: IntArray
    ) -> _Statistics:
        n_rows = sum(len(y) for y in rows_y)
        col_scale = np.sqrt(sum(np.sum(np.square(th), axis=0) for th in thetas) / n_rows)
        col_scale[col_scale == 0] = 1.0
        y_scale = np.sqrt(sum(np.sum(np.square(y), axis=0) for y in rows_y) / n_rows)
        y_scale[y_scale == 0] = 1.0
        grams, cross, sq, counts = [], [], [], []
        for th, y in zip(thetas, rows_y, strict=True):
            a = th / col_scale
            b = y / y_scale
            grams.append(a.T @ a)
            cross.append(a[:, keep_cols].T @ b)
            sq.append(np.sum(b**2, axis=0))
            counts.append(len(b))
        g_full = np.stack(grams)
        return cls(
            gram=g_full[:, keep_cols][:, :, keep_cols],
            cross=np.stack(cross),
            squares=np.stack(sq),
            counts=np.asarray(counts),
            full_gram=g_full.sum(0),
            col_scale=col_scale,
            y_scale=y_scale,
        )


class MQRSindy:
    """Sparse identification of the MQR velocity and moment equations from trajectories.

    Parameters
    ----------
    settings : SindySettings
    random_state : int or numpy.random.SeedSequence
        Seeds the assignment of trajectories to cross-validation folds.

    Attributes
    ----------
    exponents_ : ndarray of int, shape (n_features, 9)
        The library after removing exactly dependent input factors.
    feature_names_ : list of str
    coef_ : ndarray, shape (5, n_features)
        Recovered coefficients in scaled units, rows ``vx vy mx my mz``.
    threshold_ : ndarray, shape (5,)
        Selected STLSQ threshold per equation.
    cv_mse_, cv_se_ : ndarray, shape (n_thresholds, 5)
        Held-out mean squared error of the scaled derivatives (1 = the variance of the rate) and
        its standard error over folds.
    path_n_terms_ : ndarray of int, shape (n_thresholds, 5)
        Terms per equation of the full-data fit at each threshold.
    differentiation_ : str
        The method used (``auto`` resolved).
    noise_estimate_ : ndarray, shape (5,)
        Estimated noise of each state variable (fraction of its standard deviation).
    dependent_inputs_ : list of dict
        Input monomials dropped as exact combinations of others (with the relation).
    diagnostics_ : dict
        :func:`~mqr_discover._sindy_diagnostics.gram_diagnostics` of the library in use, plus
        ``condition_number_naive`` of the full tensor library and ``dependent_inputs``.
    state_scale_ : ndarray, shape (5,)
        Standard deviation of each state variable in the training data.
    n_samples_ : int
        Rows used in the regression (test-function windows for the weak formulation).
    inclusion_probability_ : ndarray, shape (5, n_features), or None
        With ``optimizer="ensemble"``: the fraction of bootstrap models that keep each term.
    """

    def __init__(
        self,
        settings: SindySettings | None = None,
        random_state: int | np.random.SeedSequence = 0,
    ) -> None:
        self.settings = settings
        self.random_state = random_state

    # -- fitting --------------------------------------------------------------------------

    def fit(self, z: Sequence[FloatArray], t: Sequence[FloatArray]) -> MQRSindy:
        """Fit on trajectories.

        Parameters
        ----------
        z : sequence of ndarray, each (n_samples_k, 9)
            Per trajectory the columns ``vx vy mx my mz Bx By dBx dBy`` in scaled units
            (µm/s, pAm2, mT, mT/s); the states may be noisy, the inputs are taken as exact.
        t : sequence of ndarray, each (n_samples_k,)
            Sample times [s], increasing.

        Returns
        -------
        self
        """
        st = self.settings or SindySettings()
        z, t = self._validate(z, t, st)
        n_state = len(STATE)
        states = [zi[:, :n_state] for zi in z]
        self.noise_estimate_ = estimate_noise(states)
        self.state_scale_ = np.concatenate(states).std(axis=0)
        full, keep_cols, full_names, thetas, rows_y = self._library_rows(z, t, st)
        stats = _Statistics.of(thetas, rows_y, keep_cols)
        naive = gram_diagnostics(stats.full_gram / stats.n_total, full_names)
        self.exponents_ = full[keep_cols]
        self.feature_names_ = [full_names[i] for i in keep_cols]
        self.diagnostics_ = gram_diagnostics(stats.gram.sum(0) / stats.n_total, self.feature_names_)
        self.diagnostics_["condition_number_naive"] = naive["condition_number"]
        self.diagnostics_["n_features_naive"] = naive["n_features"]
        self.diagnostics_["n_null_directions_naive"] = naive["n_null_directions"]
        self.diagnostics_["dependent_inputs"] = [
            {k: v for k, v in d.items() if k != "exponents"} for d in self.dependent_inputs_
        ]
        self.n_samples_ = stats.n_total
        lams = np.asarray(st.thresholds, dtype=np.float64)
        rng = np.random.default_rng(self.random_state)
        chosen, path = self._select(stats, lams, st, rng)
        self.threshold_ = lams[chosen]
        scaled = np.stack([path[chosen[e], e] for e in range(n_state)])
        self.inclusion_probability_ = None
        if st.optimizer == "ensemble":
            scaled = self._ensemble(stats, lams, chosen, st, rng)
        self.coef_ = scaled * stats.y_scale[:, None] / stats.col_scale[keep_cols][None, :]
        return self

    def _library_rows(
        self, z: list[FloatArray], t: list[FloatArray], st: SindySettings
    ) -> tuple[IntArray, IntArray, list[str], list[FloatArray], list[FloatArray]]:
        """The full tensor library, the columns kept after removing exactly dependent input
        factors (found on the raw inputs, which are exact), and the regression rows."""
        n_state = len(STATE)
        full = tensor_exponents(st.state_degree, st.input_degree)
        self.dependent_inputs_ = dependent_input_monomials(
            full, np.concatenate([zi[:, n_state:] for zi in z]), tol=st.collinearity_tol
        )
        keep_cols = _row_positions(full, drop_input_factors(full, self.dependent_inputs_))
        library = MonomialLibrary(full).fit(z[0])
        if st.formulation == "weak":
            self.differentiation_ = "weak"
            thetas, rows_y = _weak_rows(full, z, t, st, self.random_state)
        else:
            rows_x, rows_y = self._strong_rows(z, t, st)
            thetas = [np.asarray(th).view(np.ndarray) for th in library.transform(rows_x)]
        return full, keep_cols, library.get_feature_names(), thetas, rows_y

    def _select(
        self, stats: _Statistics, lams: FloatArray, st: SindySettings, rng: np.random.Generator
    ) -> tuple[IntArray, FloatArray]:
        """Threshold per equation, cross-validated by trajectory; the full-data path."""
        n_state = len(STATE)
        gram, bvec, cvec, nvec = stats.gram, stats.cross, stats.squares, stats.counts
        k = len(nvec)
        n_folds = min(st.cv_folds, k)
        folds = np.array_split(rng.permutation(k), n_folds)
        cv = np.zeros((n_folds, len(lams), n_state))
        for f, val in enumerate(folds):
            train = np.setdiff1d(np.arange(k), val)
            path = self._path(gram[train].sum(0), bvec[train].sum(0), lams, st)
            gv, bv, cvv, nv = gram[val].sum(0), bvec[val].sum(0), cvec[val].sum(0), nvec[val].sum()
            for li in range(len(lams)):
                xi = path[li]  # (5, F)
                cv[f, li] = (
                    np.einsum("ef,fg,eg->e", xi, gv, xi) - 2 * np.einsum("ef,fe->e", xi, bv) + cvv
                ) / nv
        path = self._path(gram.sum(0), bvec.sum(0), lams, st)
        self.cv_mse_ = cv.mean(0)
        self.cv_se_ = cv.std(0, ddof=1) / np.sqrt(n_folds)
        self.path_n_terms_ = np.count_nonzero(path, axis=2)
        chosen = np.empty(n_state, dtype=np.int64)
        for e in range(n_state):
            best = int(np.argmin(self.cv_mse_[:, e]))
            if st.selection == "min":
                chosen[e] = best
            else:
                ok = self.cv_mse_[:, e] <= self.cv_mse_[best, e] + self.cv_se_[best, e]
                chosen[e] = int(np.flatnonzero(ok).max())
        return chosen, path

    def _ensemble(
        self,
        stats: _Statistics,
        lams: FloatArray,
        chosen: IntArray,
        st: SindySettings,
        rng: np.random.Generator,
    ) -> FloatArray:
        """Bootstrap over trajectories (the unit of independent data), STLSQ path on each;
        keeps the median of terms included often enough."""
        n_state = len(STATE)
        k = len(stats.counts)
        boot = np.empty((st.ensemble_models, n_state, stats.gram.shape[1]))
        stop = int(chosen.max()) + 1
        for m in range(st.ensemble_models):
            pick = np.bincount(rng.integers(0, k, size=k), minlength=k).astype(np.float64)
            bpath = self._path(
                np.einsum("k,kfg->fg", pick, stats.gram), np.einsum("k,kfe->fe", pick, stats.cross),
                lams[:stop], st,
            )  # fmt: skip
            boot[m] = np.stack([bpath[chosen[e], e] for e in range(n_state)])
        inclusion = np.mean(boot != 0, axis=0)
        self.inclusion_probability_ = inclusion
        return np.where(inclusion >= st.ensemble_inclusion, np.median(boot, axis=0), 0.0)  # type: ignore[no-any-return]

    def _strong_rows(
        self, z: list[FloatArray], t: list[FloatArray], st: SindySettings
    ) -> tuple[list[FloatArray], list[FloatArray]]:
        """Per trajectory the library inputs (smoothed states, inputs) and the derivatives."""
        n_state = len(STATE)
        method = st.differentiation
        if method == "auto":
            noisy = float(self.noise_estimate_.max()) > st.auto_noise_level
            method = "savgol" if noisy else "finite_difference"
        self.differentiation_ = method
        # Derivatives (and smoothed states) with pysindy, ends trimmed.
        if method == "savgol":
            diff: ps.BaseDifferentiation = ps.SmoothedFiniteDifference(
                smoother_kws={"window_length": st.savgol_window, "polyorder": st.savgol_polyorder}
            )
            trim = st.savgol_window // 2 + 1
        else:
            diff = ps.FiniteDifference(order=st.fd_order)
            trim = st.fd_order // 2 + 1
        rows_x, rows_y = [], []
        for zi, ti in zip(z, t, strict=True):
            dx = np.asarray(diff(zi[:, :n_state], t=ti))  # no warning is expected here
            xs = np.asarray(getattr(diff, "smoothed_x_", zi[:, :n_state]))
            sl = slice(trim, len(ti) - trim)
            rows_x.append(np.hstack([xs[sl], zi[sl, n_state:]]))
            rows_y.append(dx[sl])
        return rows_x, rows_y

    @staticmethod
    def _path(gram: FloatArray, b: FloatArray, lams: FloatArray, st: SindySettings) -> FloatArray:
        """STLSQ fits along the increasing thresholds, shape (n_thresholds, 5, n_features).

        ``gram = AᵀA`` and ``b = AᵀY``: with ``R`` the Cholesky factor of ``gram`` the problem
        ``min ‖Rξ − R⁻ᵀb‖`` has the least-squares solutions of ``min ‖Aξ − Y‖`` on every support.
        Each threshold starts from the terms that survived the previous one (a warm path), so
        only the first fit sees the whole library.
        """
        n_feat, n_eq = b.shape
        jitter = 1e-12 * np.trace(gram) / n_feat
        r = scipy.linalg.cholesky(gram + jitter * np.eye(n_feat))
        q = scipy.linalg.solve_triangular(r, b, trans="T")
        out = np.zeros((len(lams), n_eq, n_feat))
        if st.optimizer == "sr3":
            # Normalised so that rᵀr has a unit diagonal (the scaled columns have unit RMS):
            # nu then weighs the relaxation against a data term of order one.
            norm = np.sqrt(np.mean(np.diag(gram)))
            for e in range(n_eq):
                for li, lam in enumerate(lams):
                    opt = ps.SR3(
                        reg_weight_lam=ps.SR3.calculate_l0_weight(float(lam), st.sr3_nu),
                        regularizer="L0", relax_coeff_nu=st.sr3_nu, max_iter=200, tol=1e-8,
                        unbias=True,
                    )  # fmt: skip
                    with _expected(SR3_EXPECTED):
                        opt.fit(r / norm, q[:, e] / norm)
                    out[li, e] = opt.coef_[0]
            return out
        for e in range(n_eq):
            active = np.arange(n_feat)
            for li, lam in enumerate(lams):
                if len(active) == 0:
                    break
                # The initial guess only skips pysindy's redundant first lstsq: STLSQ's first
                # iteration regresses on every column it is given anyway.
                opt = ps.STLSQ(
                    threshold=float(lam), alpha=0.0, max_iter=st.stlsq_max_iter,
                    initial_guess=np.zeros((1, len(active))),
                )  # fmt: skip
                with _expected(STLSQ_EXPECTED):
                    opt.fit(r[:, active], q[:, e])
                out[li, e, active] = opt.coef_[0]
                active = active[opt.coef_[0] != 0]
        return out

    @staticmethod
    def _validate(
        z: Sequence[FloatArray], t: Sequence[FloatArray], st: SindySettings
    ) -> tuple[list[FloatArray], list[FloatArray]]:
        if len(z) != len(t):
            raise ValueError("z and t must hold the same number of trajectories")
        if len(z) < 2:
            raise ValueError("SINDy needs at least 2 trajectories")
        need = max(st.savgol_window, st.fd_order + 1) + 2 * (st.savgol_window // 2 + 1) + 1
        zz, tt = [], []
        for zi, ti in zip(z, t, strict=True):
            zi = np.asarray(zi, dtype=np.float64)
            ti = np.asarray(ti, dtype=np.float64)
            if zi.ndim != 2 or zi.shape[1] != len(STATE) + len(INPUTS):
                raise ValueError(f"each trajectory must have shape (n, 9), got {zi.shape}")
            if len(ti) != len(zi):
                raise ValueError("each t must have one time per sample")
            if len(ti) < need:
                raise ValueError(f"each trajectory needs at least {need} samples, got {len(ti)}")
            if not (np.all(np.isfinite(zi)) and np.all(np.isfinite(ti))):
                raise ValueError("trajectories contain non-finite values")
            dt = np.diff(ti)
            if np.any(dt <= 0) or np.ptp(dt) > 1e-6 * dt.mean():
                raise ValueError("sample times must be increasing and evenly spaced")
            zz.append(zi)
            tt.append(ti)
        return zz, tt

    # -- using the model ------------------------------------------------------------------

    @classmethod
    def from_coefficients(
        cls,
        feature_names: Sequence[str],
        exponents: IntArray,
        coef: FloatArray,
        state_scale: FloatArray,
    ) -> MQRSindy:
        """A fitted model from known coefficients (e.g. read back from ``sindy.json``).

        Parameters
        ----------
        feature_names : sequence of str
            Monomial names, ``vx mz`` style.
        exponents : ndarray of int, shape (n_features, 9)
            Powers of ``vx vy mx my mz Bx By dBx dBy`` in each monomial.
        coef : ndarray, shape (5, n_features)
            Coefficients in scaled units, rows ``vx vy mx my mz``.
        state_scale : ndarray, shape (5,)
            Standard deviation of each state variable in the training data (sets the
            integrator's absolute tolerance and blow-up limit).
        """
        model = cls()
        model.feature_names_ = list(feature_names)
        model.exponents_ = np.asarray(exponents, dtype=np.int64)
        model.coef_ = np.asarray(coef, dtype=np.float64)
        model.state_scale_ = np.asarray(state_scale, dtype=np.float64)
        return model

    def predict(self, z: FloatArray) -> FloatArray:
        """Time derivatives of the state, shape (n_samples, 5), from samples (n_samples, 9)."""
        return evaluate_monomials(self.exponents_, np.atleast_2d(z)) @ self.coef_.T

    def simulate(
        self,
        x0: FloatArray,
        t: FloatArray,
        *,
        frequency_hz: float,
        field_mT: float,
        rtol: float = 1e-9,
        blow_up: float = 1e3,
    ) -> FloatArray:
        """Integrate the recovered equations in a rotating field (docs/model.md).

        Parameters
        ----------
        x0 : ndarray, shape (5,)
            Initial ``vx vy mx my mz`` [µm/s, pAm2].
        t : ndarray, shape (n,)
            Output times [s], starting at the initial time.
        frequency_hz, field_mT : float
            The field B(t) = B0 (cos ωt, −sin ωt) and its rate.
        rtol : float
            Relative tolerance of the DOP853 integrator.
        blow_up : float
            Stop (and fill with NaN) once a variable exceeds this many training standard
            deviations.

        Returns
        -------
        ndarray, shape (n, 5)
            The states at ``t``; the rows after a blow-up (see ``blow_up``) are NaN.

        Raises
        ------
        IntegrationError
            If the integrator fails before the end without a blow-up (e.g. its step size
            underflows at a singularity the ``blow_up`` limit does not catch).
        """
        active = np.flatnonzero(np.any(self.coef_ != 0, axis=0))
        exps = self.exponents_[active]
        coef = self.coef_[:, active]
        limit = blow_up * self.state_scale_

        def rhs(time: float, x: FloatArray) -> FloatArray:
            b, db = rotating_field(time, frequency_hz, field_mT)
            zrow = np.concatenate([x, b, db])[None, :]
            return coef @ evaluate_monomials(exps, zrow)[0]

        def escaped(time: float, x: FloatArray) -> float:
            return float(np.min(limit - np.abs(x)))

        escaped.terminal = True  # type: ignore[attr-defined]
        sol = solve_ivp(
            rhs, (t[0], t[-1]), x0, method="DOP853", t_eval=t, rtol=rtol,
            atol=1e-9 * self.state_scale_, events=escaped,
        )  # fmt: skip
        if sol.status < 0:  # 0: reached t[-1]; 1: stopped by the blow-up event
            raise IntegrationError(
                f"integrating the recovered equations failed at t = {sol.t[-1]:.6g} s "
                f"(of {t[-1]:.6g} s): {sol.message}"
            )
        out = np.full((len(t), len(x0)), np.nan)
        out[: sol.y.shape[1]] = sol.y.T
        return out


def _weak_rows(
    exponents: IntArray,
    z: list[FloatArray],
    t: list[FloatArray],
    st: SindySettings,
    random_state: int | np.random.SeedSequence,
) -> tuple[list[FloatArray], list[FloatArray]]:
    """Weak-form rows of each trajectory with pysindy's ``WeakPDELibrary``.

    Returns, per trajectory, the integrals of every monomial against the test functions
    (``weak_subdomains`` rows) and the rates integrated by parts, ``-∫ φ' x dt``. One library
    (one set of windows, drawn from numpy's global generator, seeded here and restored) serves
    every trajectory with the same time grid.
    """
    n_state = len(STATE)
    seq = random_state if isinstance(random_state, np.random.SeedSequence) else None
    seq = seq or np.random.SeedSequence(int(random_state))  # type: ignore[arg-type]
    # A child of the seed that does not touch the caller's SeedSequence (no spawn()).
    child = np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, 0x3EA6))
    seed_int = int(child.generate_state(1)[0] % 2**31)
    libs: dict[tuple[int, float], Any] = {}
    # pysindy draws the windows from numpy's global generator.
    saved = np.random.get_state()  # noqa: NPY002
    thetas, rates = [], []
    try:
        np.random.seed(seed_int)  # noqa: NPY002
        for zi, ti in zip(z, t, strict=True):
            key = (len(ti), round(float(ti[1] - ti[0]), 12))
            x = AxesArray(zi, {"ax_sample": 0, "ax_coord": 1})
            with _expected(WEAK_EXPECTED):
                if key not in libs:
                    grid = ti - ti[0]
                    if not 2 * st.weak_half_width_s < grid[-1]:
                        raise ValueError("weak_half_width_s is too large for the trajectories")
                    libs[key] = ps.WeakPDELibrary(
                        function_library=MonomialLibrary(exponents),
                        spatiotemporal_grid=grid, K=st.weak_subdomains,
                        H_xt=st.weak_half_width_s, p=st.weak_p,
                    ).fit([x])  # fmt: skip
                lib = libs[key]
                thetas.append(np.asarray(lib.transform([x])[0]))
                rates.append(np.asarray(lib.convert_u_dot_integral(x[:, :n_state])))
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    return thetas, rates


def _row_positions(full: IntArray, subset: IntArray) -> IntArray:
    """Positions of the rows of ``subset`` in ``full``."""
    index = {tuple(r): i for i, r in enumerate(full.tolist())}
    return np.array([index[tuple(r)] for r in subset.tolist()], dtype=np.int64)
