"""The mobilities from the recovered coefficients, and the check of a claimed truth.

**Estimate.** Every true coefficient is c, μ_⊥, μ_⊥ g, μ_r or g times a fixed number
(:func:`~._truth.structure_matrix`), with c = μ_r / (a μ̃_t) and g = a μ̃_t. The three
mobilities are fitted to the data's rates under that structure — least squares of the roller
model itself on the weak-form rows, each equation normalised by its rates' sum of squares;
equivalently, the structure fitted to the unrestricted least-squares coefficients over every
candidate in the metric of their Gram matrix. So the estimate does not depend on the sparse
support: a small true term left out (μ_⊥ − μ_r near equal mobilities) is not read as a
measured zero. With noise in the states (weak form), the statistics are corrected for the
bias it puts into the candidate terms (errors in variables: :mod:`._noise`). Intervals: the
same fit on each of ``n_bootstrap_estimate`` bootstrap resamples of the trajectories
(percentiles; the support's resamples and more, each a sum of per-trajectory statistics),
stretched by Student's t at the number of trajectories the spread rests on
(:func:`effective_trajectories`); the noise being independent between trajectories, its
spread is in theirs once its bias is removed.

**Check.** Each claimed mobility is compared with its estimate: outside the estimated 95 %
interval (noise included, widened by ``check_rtol`` for the quadrature's own error), the claim
is inconsistent. Besides, a claimed model is compared with the data's own model on trajectories neither was
fitted to: for each trajectory the residual of the claimed coefficients against that of the fit
made without the trajectory's cross-validation fold. A true claim does not predict held-out
trajectories worse than an estimate does; a one-sided test over the (independent) trajectories
per equation, at level ``check_alpha`` split over the five equations, flags a claim that does,
by more than ``check_margin`` of the rates' variance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from reference_model import DEFAULT_MOBILITY, RollerParameters

from ._library import STATE
from ._model import MQRSindy
from ._regression import Statistics, resample_weights
from ._settings import SindySettings
from ._truth import STRUCTURE, scaled_constants, structure_matrix

FloatArray = NDArray[np.float64]

MOBILITY_NAMES = ("mu_r", "mu_perp", "mu_t")
UNIT = "1/(N m s)"


#: Bounds of the fitted mobilities [1/(N m s)], far outside any roller's (the bulk Stokes
#: mobility is 2.3e16): a mobility that reaches one has diverged (the coefficients hold no
#: finite mobility) and is reported so.
MOBILITY_BOUNDS = (1e5, 1e22)
_LOG_BOUNDS = (math.log(MOBILITY_BOUNDS[0]), math.log(MOBILITY_BOUNDS[1]))


def _constants(log_mu: FloatArray, radius_m: float) -> FloatArray:
    """The structural constants :data:`~._truth.STRUCTURE` (scaled units) of ``log μ``."""
    mu_r, mu_perp, mu_t = np.exp(np.clip(log_mu, *_LOG_BOUNDS))
    k = scaled_constants(RollerParameters(radius_m=radius_m, mu_r=mu_r, mu_perp=mu_perp, mu_t=mu_t))
    return np.array([k["c"], k["mu_perp"], k["mu_perp"] * k["g"], k["mu_r"], k["g"]])


def _normal_equations(
    cross: FloatArray, gram: FloatArray, squares: FloatArray, basis: FloatArray, scale: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``M``, ``v`` of ``Σ_e ‖Θ S_e κ − ẏ_e‖² / q_e = κᵀMκ − 2κᵀv + const``."""
    m = np.zeros((len(STRUCTURE), len(STRUCTURE)))
    v = np.zeros(len(STRUCTURE))
    for e in range(len(STATE)):
        s_e = basis[e] * scale[:, None]  # onto the pre-scaled columns
        m += s_e.T @ gram @ s_e / squares[e]
        v += s_e.T @ cross[:, e] / squares[e]
    return m, v


def fit_mobilities(
    cross: FloatArray,
    gram: FloatArray,
    squares: FloatArray,
    basis: FloatArray,
    scale: FloatArray,
    radius_m: float,
) -> FloatArray:
    """μ_r, μ_⊥, μ̃_t [1/(N m s)] of the roller model fitted to rates whose products with the
    pre-scaled candidates are ``cross`` (F, 5), in the metric ``gram`` (F, F).

    Returns
    -------
    ndarray, shape (3,)
        NaN for a mobility that diverged (reached :data:`MOBILITY_BOUNDS`) or a failed fit.
    """
    m, v = _normal_equations(cross, gram, squares, basis, scale)
    return _solve(m, v, radius_m)


def _projected(stats: Statistics, basis: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Each trajectory's share of :func:`_normal_equations` before the division by the rates'
    squares: ``S_eᵀ G_k S_e`` (K, 5, 5, 5) and ``S_eᵀ c_ke`` (K, 5, 5), over the equations e.
    A resample's normal equations are then weighted sums of these (no F × F sum per resample)."""
    s = basis * stats.col_scale[None, :, None]  # (5 equations, F, 5 constants)
    gram = np.matmul(stats.gram[:, None], s[None])  # (K, 5, F, 5)
    return np.matmul(s.transpose(0, 2, 1)[None], gram), np.einsum("efa,kfe->kea", s, stats.cross)


def _resampled(
    weights: FloatArray, proj: tuple[FloatArray, FloatArray], squares: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``M``, ``v`` of :func:`_normal_equations` for trajectories drawn ``weights`` (K,) times."""
    q = weights @ squares
    m = np.einsum("k,keab->eab", weights, proj[0])
    v = np.einsum("k,kea->ea", weights, proj[1])
    return np.einsum("eab,e->ab", m, 1 / q), np.einsum("ea,e->a", v, 1 / q)


def _solve(m: FloatArray, v: FloatArray, radius_m: float) -> FloatArray:
    """The mobilities of the normal equations ``M``, ``v`` (:func:`fit_mobilities`)."""
    from scipy.optimize import least_squares

    w, u = np.linalg.eigh(0.5 * (m + m.T))
    w = np.clip(w, w.max() * 1e-14, None)
    root = (u * np.sqrt(w)) @ u.T
    target = np.linalg.solve(root, v)
    kappa = np.linalg.lstsq(m, v, rcond=None)[0]  # the five constants, unconstrained
    torque = scaled_constants(RollerParameters(radius_m=radius_m, mu_r=1.0, mu_perp=1.0, mu_t=1.0))
    lo, hi = _LOG_BOUNDS
    start = []
    for value, unit in (
        (kappa[3], torque["mu_r"]),
        (kappa[1], torque["mu_perp"]),
        (kappa[4] / torque["g"], 1.0),
    ):
        guess = value / unit
        # a guess beyond the bounds starts just inside them (and ends at one: diverged)
        ok = bool(np.isfinite(guess) and guess > 0)
        start.append(
            min(max(math.log(guess), lo + 1), hi - 1) if ok else math.log(DEFAULT_MOBILITY)
        )
    sol = least_squares(
        lambda x: root @ _constants(x, radius_m) - target,
        np.array(start),
        method="trf",
        bounds=(lo, hi),
        xtol=1e-14,
        ftol=1e-14,
        gtol=1e-14,
        x_scale=1.0,
    )
    out = np.exp(sol.x)
    # a mobility at a bound, or a failed fit, is no estimate
    diverged = (sol.status <= 0) | (sol.x <= lo + 1e-6) | (sol.x >= hi - 1e-6)
    return np.where(diverged | ~np.isfinite(out), np.nan, out)


@dataclass(frozen=True)
class Estimate:
    """The mobilities and their 95 % intervals [1/(N m s)].

    Attributes
    ----------
    value : dict of str to float
        μ_r, μ_⊥, μ̃_t (``mu_r mu_perp mu_t``); NaN where the estimate diverged.
    interval : dict of str to (float, float)
        95 % percentile intervals over the bootstrap resamples, stretched about the value
        (log scale) by t_ν / z at ν ``effective_trajectories``, at least ``interval_rtol`` of
        the value on each side (NaN where none).
    radius_m : float
    n_bootstrap : int
        Bootstrap resamples of the trajectories that gave finite mobilities.
    noise_corrected : bool
        Whether the regression was corrected for the noise in the states (errors in
        variables), so that the intervals include it.
    warnings : list of str
        Parts of the estimate that diverged or could not be formed.
    resamples : ndarray, shape (n_bootstrap, 3), or None
        μ_r, μ_⊥, μ̃_t of each bootstrap resample that gave finite ones.
    effective_trajectories : dict of str to float
        The trajectories each mobility's spread rests on (:func:`effective_trajectories`); its
        interval is stretched by Student's t at that many degrees of freedom.
    """

    value: dict[str, float]
    interval: dict[str, tuple[float, float]]
    radius_m: float
    n_bootstrap: int
    noise_corrected: bool = False
    warnings: list[str] = field(default_factory=list)
    resamples: FloatArray | None = None
    effective_trajectories: dict[str, float] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        corrected = (
            ", on statistics corrected for the noise in the states (errors in variables)"
            if self.noise_corrected
            else ""
        )
        out: dict[str, Any] = {
            name: {
                "value": self.value[name],
                "interval_95": list(self.interval[name]),
                "unit": UNIT,
                "effective_trajectories": self.effective_trajectories.get(name, math.inf),
            }
            for name in MOBILITY_NAMES
        }
        out["radius_m"] = self.radius_m
        out["method"] = (
            "the roller model's structure fitted by least squares to the data's rates (not "
            f"to the sparse support){corrected}; intervals: percentiles over "
            f"{self.n_bootstrap} bootstrap resamples of the trajectories, stretched about the "
            "estimate (log scale) by Student's t at the effective number of trajectories"
        )
        out["noise_corrected"] = self.noise_corrected
        out["warnings"] = list(self.warnings)
        return out


def structure(model: MQRSindy) -> FloatArray:
    """:func:`~._truth.structure_matrix` over the model's monomials, shape (5, F, 5): over the
    whole tensor library, reduced onto the kept monomials by the data's input relations."""
    full = structure_matrix(model.full_feature_names_)
    return np.einsum("kf,efc->ekc", model.reduction_, full)


def effective_trajectories(
    proj: tuple[FloatArray, FloatArray], squares: FloatArray, radius_m: float
) -> FloatArray:
    """How many trajectories each mobility's spread rests on, shape (3,): ``(Σ u²)² / Σ u⁴``
    of the trajectories' jackknife influences ``u`` on ``log μ`` (Satterthwaite's effective
    degrees of freedom of a variance that is a sum over independent trajectories). K for equal
    influences; few where a few trajectories carry the estimate. Infinite where no trajectory
    moves it (exact data)."""

    def without(i: int) -> FloatArray:
        w = np.ones(len(squares))
        w[i] = 0.0
        return _solve(*_resampled(w, proj, squares), radius_m)

    jack = np.log(np.array([without(i) for i in range(len(squares))]))
    u = np.nanmean(jack, axis=0) - jack
    u = np.where(np.isfinite(u), u, 0.0)
    fourth = np.sum(u**4, axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(fourth > 0, np.sum(u**2, axis=0) ** 2 / fourth, np.inf)


def _stretched(
    value: FloatArray, lo: FloatArray, hi: FloatArray, nu: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Percentile bounds moved away from ``value`` (on log μ) by ``t_ν / z``, the 97.5 %
    quantiles of Student's t with ν effective trajectories and of the normal: a spread that
    rests on few trajectories is itself uncertain."""
    from scipy.stats import norm, t

    factor = np.where(np.isfinite(nu), t.ppf(0.975, np.maximum(nu, 1.0)) / norm.ppf(0.975), 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return value * (lo / value) ** factor, value * (hi / value) ** factor


def estimate_mobilities(model: MQRSindy, radius_m: float, *, rtol: float = 0.0) -> Estimate:
    """μ_r, μ_⊥ and μ̃_t from a fitted model (see the module docstring); a mobility that
    diverges is NaN with a warning, and resamples that diverge are left out of the intervals.

    Parameters
    ----------
    model : MQRSindy
    radius_m : float
        Particle radius [m].
    rtol : float
        Each interval reaches at least this fraction of the value on either side (the weak
        form's quadrature error, which resampling cannot see).
    """
    stats: Statistics = model.statistics_
    basis = structure(model)
    squares = stats.squares.sum(0)
    notes: list[str] = []
    value = fit_mobilities(
        stats.cross.sum(0), stats.gram.sum(0), squares, basis, stats.col_scale, radius_m
    )
    st = model.settings or SindySettings()
    more = resample_weights(
        model.n_trajectories_,
        st.n_bootstrap_estimate - len(model.bootstrap_weights_),
        np.random.default_rng(model.estimate_seed_),
    )
    proj = _projected(stats, basis)
    b = np.array(
        [
            _solve(*_resampled(w, proj, stats.squares), radius_m)
            for w in (*model.bootstrap_weights_, *more)
        ]
    )
    finite = np.all(np.isfinite(b), axis=1)
    n_boot = int(finite.sum())
    if n_boot < len(b):
        notes.append(
            f"the mobilities diverged in {len(b) - n_boot} of {len(b)} bootstrap resamples of "
            "the trajectories (left out of the intervals)"
        )
    for i, name in enumerate(MOBILITY_NAMES):
        if not np.isfinite(value[i]):
            notes.append(
                f"{name} diverged (no finite mobility fits the data's rates): "
                "reported as null; the equations and the other mobilities stand"
            )
    nu = effective_trajectories(proj, stats.squares, radius_m)
    if n_boot >= 2:
        lo, hi = np.percentile(b[finite], [2.5, 97.5], axis=0)
        lo, hi = _stretched(value, lo, hi, nu)
        lo, hi = np.minimum(lo, value * (1 - rtol)), np.maximum(hi, value * (1 + rtol))
    else:
        lo = hi = np.full(3, np.nan)
        notes.append("fewer than 2 bootstrap resamples gave finite mobilities: no intervals")
    return Estimate(
        value=dict(zip(MOBILITY_NAMES, value.tolist(), strict=True)),
        interval={n: (float(lo[i]), float(hi[i])) for i, n in enumerate(MOBILITY_NAMES)},
        radius_m=radius_m,
        n_bootstrap=n_boot,
        noise_corrected=bool(getattr(model, "noise_corrected_", False)),
        warnings=notes,
        effective_trajectories=dict(zip(MOBILITY_NAMES, nu.tolist(), strict=True)),
        resamples=b[finite],
    )


def resampled_coefficients(model: MQRSindy, estimate: Estimate) -> FloatArray:
    """The roller model over the model's monomials at each resample's mobilities, shape
    (n_bootstrap, 5, F) (:func:`claimed_coefficients` of each; empty without resamples)."""
    mu = estimate.resamples if estimate.resamples is not None else np.zeros((0, 3))
    kappa = np.array([_constants(np.log(m), estimate.radius_m) for m in mu]).reshape(-1, 5)
    return np.einsum("efc,bc->bef", structure(model), kappa)


def claimed_coefficients(model: MQRSindy, params: RollerParameters) -> FloatArray:
    """The claimed model over the model's monomials, shape (5, F): the truth's structure at the
    claimed constants (its terms are all in the library whenever the fit can represent it)."""
    k = scaled_constants(params)
    kappa = np.array([k["c"], k["mu_perp"], k["mu_perp"] * k["g"], k["mu_r"], k["g"]])
    return structure(model) @ kappa


def check_claim(
    model: MQRSindy, claimed: RollerParameters, estimate: Estimate, st: SindySettings
) -> dict[str, Any]:
    """``truth_check`` of ``sindy.json``: the claim against the data (module docstring)."""
    from scipy.stats import norm

    stats: Statistics = model.statistics_
    claim = claimed_coefficients(model, claimed)
    rss_claim = stats.residuals(claim)  # (K, 5)
    rss_oof = np.zeros_like(rss_claim)
    for f, held in enumerate(model.folds_):
        rss_oof[held] = stats.residuals(model.fold_coef_[f])[held]
    total = stats.squares.sum(0)  # (5,)
    d = (rss_claim - rss_oof) / total  # each trajectory's share of the excess, per equation
    k = len(d)
    excess = d.sum(0)
    se = d.std(0, ddof=1) * math.sqrt(k)
    z = np.where(se > 0, excess / np.where(se > 0, se, 1.0), np.inf * np.sign(excess))
    critical = float(norm.ppf(1 - st.check_alpha / len(STATE)))
    worse = (z > critical) & (excess > st.check_margin)
    claimed_mu = {"mu_r": claimed.mu_r, "mu_perp": claimed.mu_perp, "mu_t": claimed.mu_t}
    per_mu = {}
    for name in MOBILITY_NAMES:
        lo, hi = estimate.interval[name]
        value = estimate.value[name]
        checked = bool(np.isfinite(lo) and np.isfinite(hi) and np.isfinite(value))
        lo_t, hi_t = lo * (1 - st.check_rtol), hi * (1 + st.check_rtol)
        outside = checked and not lo_t <= claimed_mu[name] <= hi_t
        per_mu[name] = {
            "claimed": claimed_mu[name],
            "estimated": value,
            "interval_95": [lo, hi],
            "checked": checked,
            "inconsistent": bool(outside),
        }
    outside_any = any(v["inconsistent"] for v in per_mu.values())
    per_eq = {
        eq: {
            "excess_error": float(excess[i]),
            "z": float(z[i]),
            "claimed_error": float(rss_claim[:, i].sum() / total[i]),
            "data_model_error": float(rss_oof[:, i].sum() / total[i]),
            "inconsistent": bool(worse[i]),
        }
        for i, eq in enumerate(STATE)
    }
    return {
        "consistent": not (bool(worse.any()) or outside_any),
        "claimed_parameters": claimed_mu,
        "estimated_parameters": estimate.to_dict(),
        "per_mobility": per_mu,
        "per_equation": per_eq,
        "rule": (
            "inconsistent if a claimed mobility lies outside its estimated 95 % interval "
            f"(noise included), widened by {st.check_rtol:g} of itself on each side "
            "(per_mobility); or if, per equation, the claimed model's error on held-out "
            "trajectories minus that of the fit made without them, as a fraction of the rates' "
            f"sum of squares (excess_error), has z > {critical:.3g} (one-sided, level "
            f"{st.check_alpha:g} over {len(STATE)} equations, over {k} trajectories) and "
            f"excess_error > {st.check_margin:g}"
        ),
    }
