"""Settings of the SINDy stage: the estimator (:class:`SindySettings`) and the run
(:class:`FitOptions`). The command line reads its defaults from here."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Literal

from reference_model import InputError

Differentiation = Literal["auto", "finite_difference", "savgol"]
Optimizer = Literal["stlsq", "sr3", "ensemble"]
Formulation = Literal["strong", "weak"]
Library = Literal["symmetric", "monomial"]
Truth = Literal["manifest", "none"]

LIBRARIES: tuple[str, ...] = ("symmetric", "monomial")
FORMULATIONS: tuple[str, ...] = ("weak", "strong")
TRUTHS: tuple[str, ...] = ("manifest", "none")


@dataclass(frozen=True)
class SindySettings:
    """Settings of :class:`~mqr_discover.sindy.MQRSindy` (dimensionless unless stated).

    Attributes
    ----------
    state_degree, input_degree : int
        The candidate terms are built from every monomial of ``vx vy mx my mz`` of degree
        <= ``state_degree`` times every monomial of ``Bx By dBx dBy`` of degree
        <= ``input_degree``, minus the input monomials that are exact linear combinations of
        earlier ones on the data.
    library : {"symmetric", "monomial"}
        ``symmetric`` (default, measured better under noise: docs/sindy.md): only the
        combinations of those monomials that turn with the plane, as the model does — the
        right-hand side of ``(vx, vy)`` and of ``(mx, my)`` is a vector, that of ``mz`` a
        scalar, under a rotation about z of every in-plane vector (v, m_xy, B, dB/dt). The two
        components of a vector equation share their coefficients. ``monomial``: every monomial
        in every equation, independently.
    differentiation : {"auto", "finite_difference", "savgol"}
        Strong form only. ``finite_difference``: central differences of order ``fd_order``.
        ``savgol``: pysindy's ``SmoothedFiniteDifference`` (Savitzky–Golay smoothing of the
        states, used for the library too). ``auto``: ``savgol`` when the noise estimated from
        the data exceeds ``auto_noise_level``, else ``finite_difference``.
    fd_order : int
        Order of accuracy of the finite differences.
    savgol_window, savgol_polyorder : int
        Savitzky–Golay window [samples] and polynomial order.
    auto_noise_level : float
        Noise level (fraction of a variable's standard deviation, estimated from 4th
        differences) above which ``auto`` smooths.
    thresholds : tuple of float
        STLSQ thresholds tried, on coefficients of the scaled problem (candidate columns and
        rates scaled to unit RMS): a term whose typical contribution is below this fraction of
        the typical rate of its equation is cut.
    cv_folds : int
        Folds of the cross-validation by trajectory that selects the threshold.
    selection : {"1se", "min"}
        Per equation, ``min`` takes the threshold of least held-out error, ``1se`` the largest
        threshold whose error is within one standard error of that minimum.
    stlsq_max_iter : int
        STLSQ iterations.
    collinearity_tol : float
        Relative residual under which an input monomial counts as dependent.
    optimizer : {"stlsq", "sr3", "ensemble"}
        ``stlsq``: sequentially thresholded least squares along the threshold path.
        ``sr3``: pysindy ``SR3`` with the L0 penalty of the same threshold
        (``reg_weight_lam = threshold² / (2 nu)``), refitted on its support. ``ensemble``: the
        median of the ``n_bootstrap`` fits on bootstrap resamples of the trajectories, a term
        kept when its inclusion probability is at least ``ensemble_inclusion``.
    formulation : {"weak", "strong"}
        ``weak`` (default): per trajectory ``weak_subdomains`` random windows with test
        functions ``(1 - s²)^weak_p``; the rate is integrated by parts onto the test function
        (no differentiation). ``strong``: regress differentiated states on the candidates.
    sr3_nu : float
        Relaxation ``nu`` of SR3 (on the problem normalised to a unit-diagonal Gram matrix).
    n_bootstrap : int
        Resamples of the trajectories (with replacement) refitted at the selected thresholds:
        each term's inclusion probability, the support's stability, and the ``ensemble``
        optimizer.
    n_bootstrap_estimate : int
        Resamples of the trajectories for the mobilities' 95 % intervals (percentiles, then
        stretched by Student's t at the effective number of trajectories), the
        ``n_bootstrap`` of the support among them: the mobilities are refitted to each
        resample's summed statistics, with no sparse regression, so that many are cheap
        (from 100, each 2.5 % tail rests on two or three resamples).
    ensemble_inclusion : float
        Inclusion probability a term needs to be kept by ``ensemble``, in (0, 1].
    weak_subdomains : int
        Test-function windows per trajectory.
    weak_half_width_samples : int
        Half-width of a window in sampling intervals, used when ``weak_half_width_s`` is
        None: the window follows the data's sampling (10 intervals = 50 ms at 5 ms).
    weak_half_width_s : float or None
        Half-width of a window [s], fixed; None (default) scales it with the sampling.
    weak_p : int
        Exponent of the test function.
    min_window_samples : int
        A weak-form window holding fewer samples than this is warned about: the integrals
        are then coarse quadratures.
    max_condition_number : float
        Warn above this condition number of the scaled candidate matrix: a relative error
        ε in the rates can then become an error of up to this many times ε in a coefficient.
    min_per_block : int
        Warn when a (field, frequency) block has fewer trajectories than this, when there are
        fewer than 3 frequencies or 2 field magnitudes (the input terms of degree 2 are then
        exact or near aliases), or fewer trajectories than twice ``cv_folds``.
    noise_correction : bool
        Weak form: correct the regression's statistics for the noise in the states (errors in
        variables, docs/sindy.md) when it exceeds ``auto_noise_level``.
    interval_rtol : float
        Least half-width of a mobility's 95 % interval, as a fraction of its value: the weak
        form's quadrature error, which resampling the trajectories does not see (measured
        noise-free: bench/sindy_stress.py).
    stable_inclusion : float
        The support is warned about as unstable when a recovered term's inclusion
        probability is below this, or a term left out has at least 1 - this / 5 (the
        resamples refit from every candidate and keep a few more terms than the path), in
        (0, 1).
    refine_support : bool
        Put on trial the terms the roller model needs at the estimated mobilities that the
        thresholds left out, and the recovered terms no roller model has: each is kept only
        where the data determine it (a Wald test by trajectory:
        ``mqr_discover.sindy._refine``); False: the support is the thresholds' alone.
    refine_alpha : float
        Level of that test, split over the terms on trial.
    check_alpha : float
        Level of the one-sided test of a claimed truth (docs/sindy.md, "Checking a claim").
    check_margin : float
        A claim is inconsistent only if its held-out error exceeds that of the data's own
        model by more than this fraction of the rates' variance as well as significantly:
        the size below which a difference is not worth a verdict (errors in variables and
        the integrator's own error make a true model lose by less).
    check_rtol : float
        A claimed mobility is inconsistent when it lies outside its estimated 95 % interval
        widened by this fraction of each end (the weak form's quadrature error, which no
        interval measures).
    """

    state_degree: int = 2
    input_degree: int = 2
    library: Library = "symmetric"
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
    n_bootstrap: int = 100
    n_bootstrap_estimate: int = 1000
    ensemble_inclusion: float = 0.5
    weak_subdomains: int = 100
    weak_half_width_samples: int = 10
    weak_half_width_s: float | None = None
    weak_p: int = 4
    min_window_samples: int = 9
    max_condition_number: float = 1e4
    min_per_block: int = 2
    noise_correction: bool = True
    interval_rtol: float = 1e-3
    stable_inclusion: float = 0.5
    refine_support: bool = True
    refine_alpha: float = 0.01
    check_alpha: float = 0.01
    check_margin: float = 0.01
    check_rtol: float = 0.02

    def __post_init__(self) -> None:
        def need(ok: bool, message: str) -> None:
            if not ok:
                raise InputError(f"SindySettings: {message}")

        need(
            self.state_degree >= 1 and self.input_degree >= 1,
            "state_degree and input_degree must be >= 1",
        )
        need(
            self.library in LIBRARIES, f"unknown library {self.library!r} ({', '.join(LIBRARIES)})"
        )
        need(
            self.differentiation in ("auto", "finite_difference", "savgol"),
            f"unknown differentiation {self.differentiation!r}",
        )
        need(
            self.savgol_window % 2 == 1 and self.savgol_window > self.savgol_polyorder,
            "savgol_window must be odd and larger than savgol_polyorder",
        )
        need(
            bool(self.thresholds) and all(t > 0 for t in self.thresholds),
            "thresholds must be a non-empty list of positive numbers",
        )
        need(self.cv_folds >= 2, "cv_folds must be >= 2")
        need(self.selection in ("1se", "min"), f"unknown selection {self.selection!r}")
        need(
            self.optimizer in ("stlsq", "sr3", "ensemble"), f"unknown optimizer {self.optimizer!r}"
        )
        need(self.formulation in FORMULATIONS, f"unknown formulation {self.formulation!r}")
        need(self.sr3_nu > 0, "sr3_nu must be > 0")
        need(self.n_bootstrap >= 2, "n_bootstrap must be >= 2")
        need(
            self.n_bootstrap_estimate >= self.n_bootstrap,
            "n_bootstrap_estimate must be >= n_bootstrap (the support's resamples are among them)",
        )
        need(0 < self.ensemble_inclusion <= 1, "ensemble_inclusion must be in (0, 1]")
        need(
            self.weak_subdomains >= 1 and self.weak_p >= 1,
            "weak_subdomains and weak_p must be >= 1",
        )
        need(self.weak_half_width_samples >= 1, "weak_half_width_samples must be >= 1")
        need(
            self.weak_half_width_s is None or self.weak_half_width_s > 0,
            "weak_half_width_s must be > 0 (or None: scaled with the sampling)",
        )
        need(
            self.min_window_samples >= 1 and self.min_per_block >= 1,
            "min_window_samples and min_per_block must be >= 1",
        )
        need(self.max_condition_number > 1, "max_condition_number must be > 1")
        need(0 <= self.interval_rtol < 1, "interval_rtol must be in [0, 1)")
        need(0 < self.stable_inclusion < 1, "stable_inclusion must be in (0, 1)")
        need(0 < self.refine_alpha < 0.5, "refine_alpha must be in (0, 0.5)")
        need(0 < self.check_alpha < 0.5, "check_alpha must be in (0, 0.5)")
        need(self.check_margin >= 0, "check_margin must be >= 0")
        need(0 <= self.check_rtol < 1, "check_rtol must be in [0, 1)")

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return asdict(self)


#: Largest noise fraction accepted: at 10 (1000 % of each variable's std) the states are 99 %
#: noise by variance, and beyond the noisy states overflow the library's cubic terms.
MAX_NOISE = 10.0


def check_noise(value: object, option: str) -> None:
    """A noise fraction is a finite number in [0, :data:`MAX_NOISE`] (``option`` names it)."""
    if isinstance(value, bool) or not (
        isinstance(value, int | float) and math.isfinite(value) and 0 <= value <= MAX_NOISE
    ):
        raise InputError(
            f"{option} must be a fraction of each variable's std in [0, {MAX_NOISE:g}], "
            f"got {value!r}"
        )


@dataclass(frozen=True)
class FitOptions:
    """What ``fit-sindy`` does with the data, besides the estimator's settings.

    Attributes
    ----------
    truth : {"manifest", "none"}
        ``manifest``: the mobilities the manifest states are a claim; it is checked against
        the data and, when stated, the recovery is scored against it. ``none``: fit without
        scoring (also what a manifest that states no mobilities gets).
    noise : float
        Gaussian noise added to the states before fitting, as a fraction of each state
        variable's standard deviation.
    seed : int
        Seeds the noise, the cross-validation folds, the bootstrap and the held-out rollers.
    """

    truth: Truth = "manifest"
    noise: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        if self.truth not in TRUTHS:
            raise InputError(f"--truth must be one of {', '.join(TRUTHS)}, got {self.truth!r}")
        check_noise(self.noise, "--noise")
        if isinstance(self.seed, bool) or not (isinstance(self.seed, int) and self.seed >= 0):
            raise InputError(f"--seed must be an integer >= 0, got {self.seed!r}")
