"""The SINDy estimator for MQR trajectories: rows, candidate terms, sparse fit, selection,
bootstrap; and the fitted model's right-hand side, integration and initial state.

pysindy 2.1 supplies the weak-form library (``WeakPDELibrary``), the differentiation of the
strong form and SR3; the candidate terms are pysindy feature libraries
(:class:`~mqr_discover.sindy._library.MonomialLibrary`), combined by the model's symmetry
(:mod:`~mqr_discover.sindy._symmetry`); the regression runs on per-trajectory sufficient
statistics (:mod:`~mqr_discover.sindy._regression`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from reference_model import PAM2_PER_AM2, rotating_field

from ._diagnostics import dependent_input_monomials, drop_input_factors, gram_diagnostics
from ._library import STATE, MonomialLibrary, evaluate_monomials, tensor_exponents
from ._noise import corrected_statistics
from ._regression import (
    Problem,
    Selection,
    Statistics,
    bootstrap_fits,
    folds_by_trajectory,
    reduce_groups,
    reduction_matrix,
    select,
)
from ._rows import WeakWindow, estimate_noise, strong_rows, validate, weak_rows, weak_window
from ._settings import SindySettings
from ._symmetry import monomial_groups, symmetric_groups

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


#: Evaluations of the recovered equations per output sample after which a rollout stops as
#: diverged (a recovered model of the rollers needs 1-6 at the default tolerance).
MAX_RHS_CALLS_PER_SAMPLE = 40


class IntegrationError(ValueError):
    """The recovered equations could not be integrated (the integrator itself failed)."""


def initial_state(
    v0_um_s: ArrayLike,
    psi_deg: ArrayLike,
    m0_Am2: ArrayLike,
    *,
    frequency_hz: ArrayLike,
    field_mT: ArrayLike,
    g: float,
    t0_s: ArrayLike = 0.0,
) -> FloatArray:
    """The state ``x0 = (vx, vy, mx, my, mz)`` that :meth:`MQRSindy.simulate` starts from.

    The state holds the *total* velocity ``v = v_e + g m_z B`` (docs/model.md), not the
    electric part ``v_e = v0 (cos ψ, sin ψ)`` that a roller's initial conditions give: with
    ``v_e`` alone the drift ``g m_z B(t0)`` is missing and a rollout starts from the wrong
    velocity.

    Parameters
    ----------
    v0_um_s, psi_deg : array_like, shape (N,) or scalar
        Initial speed ‖v_e‖ [µm/s] and direction of v_e, counter-clockwise from +x [deg].
    m0_Am2 : array_like, shape (N, 3) or (3,)
        Initial moment [A m²] (the units of ``rollers.parquet``).
    frequency_hz, field_mT : array_like
        The rotating field B(t) = B0 (cos ωt, −sin ωt).
    g : float
        Drift coefficient a μ̃_t [µm s⁻¹ (pAm2 mT)⁻¹] (``scaled_constants(params)["g"]``, or
        :meth:`MQRSindy.drift` of a fitted model).
    t0_s : array_like
        Time of the initial state [s].

    Returns
    -------
    ndarray, shape (N, 5) or (5,)
        ``vx vy`` [µm/s], ``mx my mz`` [pAm2].
    """
    m0 = np.asarray(m0_Am2, dtype=np.float64)
    single = m0.ndim == 1
    m0 = np.atleast_2d(m0) * PAM2_PER_AM2
    n = len(m0)
    psi = np.radians(np.broadcast_to(np.asarray(psi_deg, dtype=np.float64), (n,)))
    v0 = np.broadcast_to(np.asarray(v0_um_s, dtype=np.float64), (n,))
    b, _ = rotating_field(
        np.broadcast_to(np.asarray(t0_s, dtype=np.float64), (n,)),
        np.broadcast_to(np.asarray(frequency_hz, dtype=np.float64), (n,)),
        np.broadcast_to(np.asarray(field_mT, dtype=np.float64), (n,)),
    )
    v = v0[:, None] * np.column_stack([np.cos(psi), np.sin(psi)]) + g * m0[:, 2:3] * b
    out = np.column_stack([v, m0])
    return out[0] if single else out


#: Fewest samples per period of the fastest field for the noise to be estimated from the data:
#: below, the 4th differences hold as much signal as noise.
MIN_SAMPLES_NOISE = 16


def measurable_noise(
    z: Sequence[FloatArray],
    t: Sequence[FloatArray],
    estimate: FloatArray,
) -> FloatArray:
    """The noise ``estimate`` [µm/s, pAm2] (5,) where the sampling lets 4th differences
    measure it, zero where it does not (fewer than :data:`MIN_SAMPLES_NOISE` samples per
    period of the fastest field, found from ``|dB/dt| / |B|`` in ``z``)."""
    worst = np.inf
    for zi, ti in zip(z, t, strict=True):
        b = np.hypot(zi[:, 5], zi[:, 6])
        db = np.hypot(zi[:, 7], zi[:, 8])
        ok = b > 0
        if ok.any() and len(ti) > 1:
            omega = float(np.max(db[ok] / b[ok]))
            if omega > 0:
                worst = min(worst, 2 * np.pi / (omega * float(ti[1] - ti[0])))
    if worst < MIN_SAMPLES_NOISE:
        return np.zeros_like(estimate)
    return np.asarray(estimate, dtype=np.float64).copy()


class MQRSindy:
    """Sparse identification of the MQR velocity and moment equations from trajectories.

    Parameters
    ----------
    settings : SindySettings
    random_state : int or numpy.random.SeedSequence
        Seeds the test-function windows, the cross-validation folds and the bootstrap.

    Attributes
    ----------
    exponents_ : ndarray of int, shape (n_features, 9)
        The real monomials, after removing exactly dependent input factors.
    feature_names_ : list of str
    coef_ : ndarray, shape (5, n_features)
        Recovered coefficients in scaled units, rows ``vx vy mx my mz``.
    threshold_ : ndarray, shape (5,)
        Selected threshold per equation (shared by the equations of a group).
    cv_mse_, cv_se_ : ndarray, shape (n_thresholds, 5)
        Held-out mean squared error of the scaled rates (1 = their variance) and its standard
        error over folds, per equation (the group's for grouped equations).
    path_n_terms_ : ndarray of int, shape (n_thresholds, 5)
        Monomials per equation of the full-data fit at each threshold.
    inclusion_probability_ : ndarray, shape (5, n_features)
        Fraction of the bootstrap fits (trajectories resampled) that keep each term.
    bootstrap_coef_ : ndarray, shape (n_bootstrap, 5, n_features)
    bootstrap_weights_ : ndarray, shape (n_bootstrap, n_trajectories)
        How often each trajectory was drawn in each resample.
    estimate_seed_ : numpy.random.SeedSequence
        Seeds the further resamples of the mobilities' intervals (``n_bootstrap_estimate``).
    fold_coef_ : ndarray, shape (n_folds, 5, n_features)
        Fits without each cross-validation fold, at the selected thresholds.
    folds_ : list of ndarray of int
        The trajectories each fold holds out.
    statistics_ : Statistics
        Per-trajectory sufficient statistics of the kept monomials.
    full_feature_names_ : list of str
        The whole tensor library, dependent input factors included.
    reduction_ : ndarray, shape (n_features, n_full)
        Coefficients of the whole library onto the kept monomials, the same rates on the data.
    differentiation_ : str
        ``weak``, or the method of the strong form (``auto`` resolved).
    window_ : WeakWindow or None
        The weak form's test-function window.
    noise_estimate_ : ndarray, shape (5,)
        Estimated noise of each state variable (fraction of its standard deviation).
    dependent_inputs_ : list of dict
        Input monomials dropped as exact combinations of others (with the relation).
    diagnostics_ : dict
        ``mqr_discover.sindy._diagnostics.gram_diagnostics`` of the monomials in use,
        plus ``condition_number_naive`` of the full tensor library, ``dependent_inputs`` and
        ``n_parameters`` of the regression.
    state_scale_ : ndarray, shape (5,)
        Standard deviation of each state variable in the training data.
    n_samples_ : int
        Rows per equation in the regression (test-function windows for the weak form).
    n_trajectories_ : int
    weak_operators_ : list of (ndarray, ndarray) or None
        Weak form: per trajectory the library's integrals as matrices ``W``, ``D``, each
        (weak_subdomains, n_samples_k): rows ``W @ Θ(x)`` and rates ``D @ x``
        (``mqr_discover.sindy._rows.weak_operators``). None for the strong form.
    full_exponents_ : ndarray of int, shape (n_full, 9)
        The whole tensor library.
    keep_cols_ : ndarray of int, shape (n_features,)
        Positions of the kept monomials in the whole library.
    groups_ : list of Group
        The regressions (a symmetric group, or one monomial equation, each).
    noise_std_ : ndarray, shape (5,)
        The noise of each state variable [µm/s, pAm2] the fit took the data to carry
        (given, or ``mqr_discover.sindy._model.measurable_noise``).
    noise_corrected_ : bool
        Whether the statistics were corrected for that noise (``mqr_discover.sindy._noise``).
    """

    def __init__(
        self,
        settings: SindySettings | None = None,
        random_state: int | np.random.SeedSequence = 0,
    ) -> None:
        self.settings = settings
        self.random_state = random_state

    # -- fitting ------------------------------------------------------------------------

    def fit(
        self,
        z: Sequence[FloatArray],
        t: Sequence[FloatArray],
        noise_std: ArrayLike | None = None,
    ) -> MQRSindy:
        """Fit on trajectories.

        Parameters
        ----------
        z : sequence of ndarray, each (n_samples_k, 9)
            Per trajectory the columns ``vx vy mx my mz Bx By dBx dBy`` in scaled units
            (µm/s, pAm2, mT, mT/s); the states may be noisy, the inputs are taken as exact.
            ``vx vy`` is the total velocity.
        t : sequence of ndarray, each (n_samples_k,)
            Sample times [s], increasing and evenly spaced.
        noise_std : array_like, shape (5,), optional
            The noise of ``vx vy mx my mz`` in ``z`` [µm/s, pAm2], for the errors-in-variables
            correction of the weak form (``noise_correction``); default: estimated from the
            data (``mqr_discover.sindy._model.measurable_noise``).

        Returns
        -------
        self
        """
        st = self.settings or SindySettings()
        z, t = validate(z, t, st)
        n_state = len(STATE)
        states = [zi[:, :n_state] for zi in z]
        self.noise_estimate_ = estimate_noise(states)
        self.state_scale_ = np.concatenate(states).std(axis=0)
        self.n_trajectories_ = len(z)
        full = tensor_exponents(st.state_degree, st.input_degree)
        self.dependent_inputs_ = dependent_input_monomials(
            full, np.concatenate([zi[:, n_state:] for zi in z]), tol=st.collinearity_tol
        )
        keep_cols = _row_positions(full, drop_input_factors(full, self.dependent_inputs_))
        library = MonomialLibrary(full).fit(z[0])
        full_names = library.get_feature_names()
        self.window_: WeakWindow | None = None
        self.weak_operators_: list[tuple[FloatArray, FloatArray]] | None = None
        self.full_exponents_ = full
        self.keep_cols_ = keep_cols
        if st.formulation == "weak":
            self.differentiation_ = "weak"
            self.window_ = weak_window(t, st)
            thetas, rows_y, self.weak_operators_ = weak_rows(
                full, z, t, st, self.window_, self.random_state
            )
        else:
            self.differentiation_, rows_x, rows_y = strong_rows(z, t, st, self.noise_estimate_)
            thetas = [np.asarray(th).view(np.ndarray) for th in library.transform(rows_x)]
        stats = raw = Statistics.of(thetas, rows_y, keep_cols)
        # spawn(3) keeps the first two children of spawn(2): fits made before are unchanged
        cv_seed, boot_seed, self.estimate_seed_ = np.random.SeedSequence(
            _entropy(self.random_state)
        ).spawn(3)
        sigma = (
            measurable_noise(z, t, self.noise_estimate_ * self.state_scale_)
            if noise_std is None
            else np.broadcast_to(np.asarray(noise_std, dtype=np.float64), (n_state,)).copy()
        )
        self.noise_std_ = sigma
        self.noise_corrected_ = bool(
            st.noise_correction
            and self.weak_operators_ is not None
            and np.max(sigma / np.where(self.state_scale_ > 0, self.state_scale_, 1.0))
            > st.auto_noise_level
        )
        if self.noise_corrected_:
            assert self.weak_operators_ is not None
            stats = corrected_statistics(stats, self.weak_operators_, z, full, keep_cols, sigma)
        self.statistics_ = stats
        self.exponents_ = full[keep_cols]
        self.feature_names_ = [full_names[i] for i in keep_cols]
        self.full_feature_names_ = full_names
        self.reduction_ = reduction_matrix(full, keep_cols, self.dependent_inputs_)
        identity = st.library != "symmetric"
        if identity:
            groups = monomial_groups(len(keep_cols))
        else:
            groups = symmetric_groups(full, st.state_degree, st.input_degree)
            groups = reduce_groups(groups, self.reduction_)
        problems = [Problem.of(g, stats, identity=identity) for g in groups]
        self.groups_ = groups
        # the conditioning is the design's: of the candidates as sampled, before any correction
        raw_problems = (
            problems if raw is stats else [Problem.of(g, raw, identity=identity) for g in groups]
        )
        self._diagnose(raw, full_names, raw_problems)
        # parameters whose noise-corrected sum of squares is negative: their signal is below
        # the noise the correction removes, so the data do not measure them
        self.diagnostics_["n_unmeasured_parameters"] = int(
            sum(np.sum(np.diagonal(p.gram.sum(0)) < 0) for p in problems)
        )
        self.n_samples_ = stats.n_total
        lams = np.asarray(st.thresholds, dtype=np.float64)
        folds = folds_by_trajectory(len(z), st.cv_folds, np.random.default_rng(cv_seed))
        selections = [select(p, lams, st, folds) for p in problems]
        self._store_selection(problems, selections, lams)
        weights, boot = bootstrap_fits(
            problems, lams, [s.chosen for s in selections], st, np.random.default_rng(boot_seed)
        )
        self.bootstrap_weights_, self.bootstrap_coef_ = weights, boot
        self.inclusion_probability_ = np.mean(boot != 0, axis=0)
        if st.optimizer == "ensemble":
            keep = self.inclusion_probability_ >= st.ensemble_inclusion
            self.coef_ = np.where(keep, np.median(boot, axis=0), 0.0)
        return self

    def _diagnose(self, stats: Statistics, full_names: list[str], problems: list[Problem]) -> None:
        naive = gram_diagnostics(stats.full_gram / stats.n_total, full_names)
        self.diagnostics_: dict[str, Any] = gram_diagnostics(
            stats.gram.sum(0) / stats.n_total, self.feature_names_
        )
        self.diagnostics_["condition_number_naive"] = naive["condition_number"]
        self.diagnostics_["n_features_naive"] = naive["n_features"]
        self.diagnostics_["n_null_directions_naive"] = naive["n_null_directions"]
        self.diagnostics_["dependent_inputs"] = [
            {k: v for k, v in d.items() if k in ("term", "relation")}
            for d in self.dependent_inputs_
        ]
        self.diagnostics_["n_parameters"] = {
            " ".join(STATE[e] for e in p.group.equations): p.group.n_params for p in problems
        }
        conds = []
        for p in problems:
            ev = np.linalg.eigvalsh(p.gram.sum(0) / p.counts.sum())
            conds.append(float(np.sqrt(ev[-1] / ev[0])) if ev[0] > 0 else float("inf"))
        # The regression's own condition number: of the candidates actually regressed on.
        self.diagnostics_["condition_number_regression"] = max(conds)

    def _store_selection(
        self, problems: list[Problem], selections: list[Selection], lams: FloatArray
    ) -> None:
        n_state, n_feat = len(STATE), len(self.feature_names_)
        self.coef_ = np.zeros((n_state, n_feat))
        self.threshold_ = np.zeros(n_state)
        self.cv_mse_ = np.zeros((len(lams), n_state))
        self.cv_se_ = np.zeros((len(lams), n_state))
        self.path_n_terms_ = np.zeros((len(lams), n_state), dtype=np.int64)
        self.folds_ = selections[0].folds
        self.fold_coef_ = np.zeros((len(self.folds_), n_state, n_feat))
        for prob, sel in zip(problems, selections, strict=True):
            eqs = list(prob.group.equations)
            self.coef_[eqs] = prob.coefficients(sel.path[sel.chosen])
            self.threshold_[eqs] = lams[sel.chosen]
            self.cv_mse_[:, eqs] = sel.cv_mse[:, None]
            self.cv_se_[:, eqs] = sel.cv_se[:, None]
            for li in range(len(lams)):
                self.path_n_terms_[li, eqs] = np.count_nonzero(
                    prob.coefficients(sel.path[li]), axis=1
                )
            for f in range(len(self.folds_)):
                self.fold_coef_[f][eqs] = prob.coefficients(sel.fold_fits[f])

    # -- using the model ----------------------------------------------------------------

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

    def drift(self) -> float:
        """The drift coefficient g = a μ̃_t the model recovered [µm s⁻¹ (pAm2 mT)⁻¹]: the
        mean of the coefficients of ``mz dBx`` in dvx/dt and ``mz dBy`` in dvy/dt.

        Raises
        ------
        ValueError
            If the model has neither term.
        """
        values = [
            self.coef_[STATE.index(eq), self.feature_names_.index(term)]
            for eq, term in (("vx", "mz dBx"), ("vy", "mz dBy"))
            if term in self.feature_names_
        ]
        values = [v for v in values if v != 0]
        if not values:
            raise ValueError("the model has no drift term (mz dBx, mz dBy): pass g explicitly")
        return float(np.mean(values))

    def initial_state(
        self,
        v0_um_s: ArrayLike,
        psi_deg: ArrayLike,
        m0_Am2: ArrayLike,
        *,
        frequency_hz: ArrayLike,
        field_mT: ArrayLike,
        t0_s: ArrayLike = 0.0,
        g: float | None = None,
    ) -> FloatArray:
        """:func:`initial_state` with the model's own drift (:meth:`drift`) unless ``g`` is
        given: the state :meth:`simulate` needs from a roller's v0, ψ, m0 and field."""
        return initial_state(
            v0_um_s,
            psi_deg,
            m0_Am2,
            frequency_hz=frequency_hz,
            field_mT=field_mT,
            g=self.drift() if g is None else g,
            t0_s=t0_s,
        )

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
            Initial ``vx vy mx my mz`` [µm/s, pAm2]. ``vx vy`` is the **total** velocity
            ``v = v_e + g m_z B(t0)``, not the electric part ``v0 (cos ψ, sin ψ)``: build it
            from a roller's initial conditions with :meth:`initial_state`.
        t : ndarray, shape (n,)
            Output times [s], starting at the initial time.
        frequency_hz, field_mT : float
            The field B(t) = B0 (cos ωt, −sin ωt) and its rate.
        rtol : float
            Relative tolerance of the DOP853 integrator.
        blow_up : float
            Stop (and fill with NaN) once a variable exceeds this many training standard
            deviations, or once the integrator has evaluated the equations
            ``MAX_RHS_CALLS_PER_SAMPLE`` (40) times per output sample (a model so stiff or
            diverging that it would take minutes).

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
        from scipy.integrate import solve_ivp

        active = np.flatnonzero(np.any(self.coef_ != 0, axis=0))
        fexps = self.exponents_[active].astype(np.float64)
        coef = self.coef_[:, active]
        limit = blow_up * self.state_scale_

        calls = [0]
        max_calls = MAX_RHS_CALLS_PER_SAMPLE * len(t)

        def rhs(time: float, x: FloatArray) -> FloatArray:
            calls[0] += 1
            b, db = rotating_field(time, frequency_hz, field_mT)
            zrow = np.concatenate([x, b, db])
            return coef @ np.prod(zrow**fexps, axis=1)

        stop_at: list[float] = []

        def escaped(time: float, x: FloatArray) -> float:
            if calls[0] > max_calls and not stop_at:  # stiff or diverging: stop here
                stop_at.append(time)
            margin = float(np.min(limit - np.abs(x)))
            # continuous in time (the solver locates the event by root finding)
            return min(margin, stop_at[0] - time) if stop_at else margin

        escaped.terminal = True  # type: ignore[attr-defined]
        # A diverging model overflows before the blow-up event sees it: the solver then stops
        # (an IntegrationError), rather than a floating-point warning per step.
        with np.errstate(over="ignore", invalid="ignore"):
            sol = solve_ivp(
                rhs,
                (t[0], t[-1]),
                x0,
                method="DOP853",
                t_eval=t,
                rtol=rtol,
                atol=1e-9 * self.state_scale_,
                events=escaped,
            )
        if sol.status < 0:  # 0: reached t[-1]; 1: stopped by the blow-up event
            raise IntegrationError(
                f"integrating the recovered equations failed at t = {sol.t[-1]:.6g} s "
                f"(of {t[-1]:.6g} s): {sol.message}"
            )
        out = np.full((len(t), len(x0)), np.nan)
        out[: sol.y.shape[1]] = sol.y.T
        return out


def _entropy(random_state: int | np.random.SeedSequence) -> Any:
    if isinstance(random_state, np.random.SeedSequence):
        # A child that does not touch the caller's SeedSequence (no spawn()).
        return np.random.SeedSequence(
            random_state.entropy, spawn_key=(*random_state.spawn_key, 0x5E1)
        ).generate_state(4)
    return int(random_state)


def _row_positions(full: IntArray, subset: IntArray) -> IntArray:
    """Positions of the rows of ``subset`` in ``full``."""
    index = {tuple(r): i for i, r in enumerate(full.tolist())}
    return np.array([index[tuple(r)] for r in subset.tolist()], dtype=np.int64)
