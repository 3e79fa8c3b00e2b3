"""Inference of a tracked roller's hidden initial state by shooting with the model.

Per track, over a fitting window of its first frames: multi-start least squares on the positions
that exist (gaps are left out), with the track's unknown start position profiled out (the
residual is data minus model, less its mean). The starts are drawn around what the track
shows, evaluated together in one batch of the kernel; the best few are refined with
``scipy.optimize.least_squares`` (trust-region reflective inside the model's physical range,
its Jacobian from forward differences computed as one more batch). When the best fit is still
far above the noise, a further round draws more starts, some around the best fit so far.

The work is bounded: the state stays inside :data:`MOMENT_BOUND_PAM2` and the speed bound of
the track, each refinement takes at most :data:`MAX_NFEV` evaluations, and the fit stops at
its time budget with the best state so far. A candidate that the simulator refuses or that
gives non-finite positions counts as a failed candidate, never as the run's error.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from reference_model import MT_PER_T, PAM2_PER_AM2, UM_PER_M, RollerParameters

from ._model import Drive, fit_step, positions, rotation
from ._settings import InferSettings

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Typical scale of each candidate coordinate: moment [pA m²], velocity [µm/s], phase [deg].
SCALE = np.array([1.0, 1.0, 1.0, 10.0, 10.0, 10.0])
#: Range of ‖m0‖ the random starts are drawn from, log-uniformly [pA m²].
START_MOMENT_RANGE = (0.1, 100.0)
#: Physical range of each moment component [pA m²]: 3 x the largest moment of the paper's
#: campaign (30 pA m²), rounded up.
MOMENT_BOUND_PAM2 = 100.0
#: Smallest bound of each component of v_e [µm/s]; a track's bound is the larger of this and
#: twice its fastest smoothed speed plus the largest magnetic drift.
SPEED_BOUND_UM_S = 500.0
#: Function evaluations of one least-squares refinement at most.
MAX_NFEV = 200
#: Fewest frames of a continuation stage.
MIN_STAGE_FRAMES = 12

STATUS_OK = "ok"


@dataclass(frozen=True)
class SharedUncertainty:
    """Uncertainty of what a track's fit holds fixed, carried into its state's errors.

    Attributes
    ----------
    ratio_covariance : tuple of tuple of float, or None
        Covariance (2, 2) of (ln μ_⊥/μ_r, ln μ̃_t/μ_r), e.g. from ``calibrate --tracks``.
    phase_sd_deg : float
        Standard error of the field phase given to the fit [deg] (a fitted recording phase).
    """

    ratio_covariance: tuple[tuple[float, float], tuple[float, float]] | None = None
    phase_sd_deg: float = 0.0

    @property
    def any(self) -> bool:
        """Whether there is anything to carry."""
        return self.ratio_covariance is not None or self.phase_sd_deg > 0


class FitFailedError(Exception):
    """No candidate of a particle could be evaluated (the particle's outcome, with a reason)."""


@dataclass(frozen=True, eq=False)
class Fit:
    """Best fit of one track.

    Attributes
    ----------
    theta : ndarray, shape (5,)
        Candidate in the track's frame (m [pA m²], v_e(0) [µm/s]).
    phase_deg : float
        Field phase at the track's first frame used (given) or fitted [deg].
    covariance : ndarray, shape (5, 5)
        Covariance of ``theta`` from the Jacobian, s² (JᵀJ)⁻¹ with s² the residual variance
        (at least the noise's), plus the propagated uncertainty of the mobility ratios and the
        field phase the fit held fixed (:class:`SharedUncertainty`), G Σ Gᵀ with
        G = −(JᵀJ)⁻¹ Jᵀ ∂r/∂(shared).
    phase_err_deg : float
        Standard error of a fitted phase [deg] (0 when the phase was given).
    rms_um : float
        Root mean square of the position residuals, per coordinate [µm].
    n_frames : int
        Frames fitted (that exist in the window).
    n_starts : int
        Starts evaluated.
    status : str
        ``"ok"``, or why the fit stopped early (time budget).
    """

    theta: FloatArray
    phase_deg: float
    covariance: FloatArray
    phase_err_deg: float
    rms_um: float
    n_frames: int
    n_starts: int
    status: str

    def chi2_per_dof(self, noise_um: float) -> float:
        """χ² per degree of freedom of the fit at a noise [µm]: 2n residuals less the state
        (5, or 6 with a fitted phase) and the two profiled start coordinates."""
        n = 2 * self.n_frames
        dof = max(n - self.theta.size - (0 if self.phase_err_deg == 0.0 else 1) - 2, 1)
        return float(self.rms_um**2 * n / noise_um**2 / dof) if noise_um > 0 else float("inf")


def _residuals(data: FloatArray, model: FloatArray) -> FloatArray:
    """(K, 2 n) residuals with the start position profiled out."""
    diff = data[None] - model
    diff -= diff.mean(axis=1, keepdims=True)
    return diff.reshape(diff.shape[0], -1)


class Problem:
    """Residuals and batched forward-difference Jacobian of one track's window.

    Parameters
    ----------
    data : ndarray, shape (n, 2)
        Measured positions [µm] at the frames ``index``.
    index : ndarray of int, shape (n,)
        Frames of the positions from the first (0), increasing.
    drive : Drive
    phase_deg : float or None
        Field phase at the first frame [deg]; None fits it (a sixth candidate coordinate).
    params : RollerParameters, optional
        In place of ``drive.params``.
    """

    def __init__(
        self,
        data: FloatArray,
        index: IntArray,
        drive: Drive,
        phase_deg: float | None,
        params: RollerParameters | None = None,
    ) -> None:
        self.data = data
        self.index = index
        self.span = int(index[-1]) + 1
        self.drive = drive
        self.phase_deg = phase_deg
        self.params = params
        self.dim = 6 if phase_deg is None else 5
        self.dt_s: float | None = None

    @property
    def n(self) -> int:
        """Positions fitted."""
        return int(self.data.shape[0])

    def _phase(self, theta: FloatArray) -> float | FloatArray:
        return theta[:, 5] if self.phase_deg is None else self.phase_deg

    def batch(self, theta: FloatArray) -> FloatArray:
        """Residuals (K, 2n) of candidates (K, dim); rows the simulator refuses or that give
        non-finite positions are ``inf``."""
        theta = np.atleast_2d(theta)
        try:
            with np.errstate(all="ignore"):
                pos = positions(
                    theta[:, :5],
                    self.span,
                    self.drive,
                    self._phase(theta),
                    self.params,
                    self.dt_s,
                )
            out = _residuals(self.data, pos[:, self.index])
        except ValueError:
            if len(theta) == 1:
                return np.full((1, 2 * self.n), np.inf)
            half = len(theta) // 2
            return np.vstack((self.batch(theta[:half]), self.batch(theta[half:])))
        out[~np.isfinite(out).all(axis=1)] = np.inf
        return out

    def fun(self, theta: FloatArray) -> FloatArray:
        return self.batch(theta[None])[0]

    def jac(self, theta: FloatArray) -> FloatArray:
        steps = 1e-6 * np.maximum(np.abs(theta), SCALE[: self.dim])
        batch = np.vstack([theta, theta + np.diag(steps)])
        r = self.batch(batch)
        return ((r[1:] - r[0]) / steps[:, None]).T


def bounds(v_bound: float, fit_phase: bool) -> tuple[FloatArray, FloatArray]:
    """Lower and upper bounds of a candidate: the model's physical range."""
    hi = np.array([MOMENT_BOUND_PAM2] * 3 + [v_bound] * 2 + ([np.inf] if fit_phase else []))
    return -hi, hi


def speed_bound(speed_um_s: FloatArray, drive: Drive) -> float:
    """Bound of each v_e component [µm/s] of a track whose smoothed speeds are given."""
    g = drive.params.g * UM_PER_M / PAM2_PER_AM2  # [µm/s per pA m² T]
    drift = g * MOMENT_BOUND_PAM2 * drive.field_mT / MT_PER_T
    fastest = float(np.max(speed_um_s)) if len(speed_um_s) else 0.0
    return max(SPEED_BOUND_UM_S, 2.0 * fastest + drift)


def _starts(
    rng: np.random.Generator,
    n: int,
    v_start: FloatArray,
    drive: Drive,
    phase_deg: float | None,
    around: FloatArray | None,
    lower: FloatArray,
    upper: FloatArray,
) -> FloatArray:
    """Random candidates consistent with the track's initial velocity, inside the bounds.

    The moment is drawn uniformly in direction and log-uniformly in size (and a fitted phase
    uniformly); v_e(0) then follows from the measured initial velocity
    v(0) = v_e(0) + a μ̃_t m_z B(0). With ``around``, half are instead perturbations of it.
    """
    lo, hi = np.log(START_MOMENT_RANGE)
    size = np.exp(rng.uniform(lo, hi, n))
    direction = rng.standard_normal((n, 3))
    m = direction / np.linalg.norm(direction, axis=1, keepdims=True) * size[:, None]
    phase = rng.uniform(0.0, 360.0, n) if phase_deg is None else np.full(n, phase_deg)
    half = n // 2
    if around is not None:
        m[:half] = around[:3] * (1.0 + 0.3 * rng.standard_normal((half, 3)))
        if phase_deg is None:
            phase[:half] = around[5] + 10.0 * rng.standard_normal(half)
    rad = np.radians(phase)
    b0 = drive.field_mT / MT_PER_T * np.column_stack((np.cos(rad), -np.sin(rad)))
    g = drive.params.g * UM_PER_M / PAM2_PER_AM2  # [µm/s per pA m² T]
    v_e = v_start[None] - g * m[:, 2:3] * b0
    out = np.column_stack((m, v_e) if phase_deg is not None else (m, v_e, phase))
    inner_lo = np.where(np.isfinite(lower), 0.999 * lower, lower)
    inner_hi = np.where(np.isfinite(upper), 0.999 * upper, upper)
    return np.clip(out, inner_lo, inner_hi)


def _refine(
    problem: Problem, start: FloatArray, lower: FloatArray, upper: FloatArray
) -> tuple[FloatArray, float]:
    """Least squares from ``start``; a start the simulator refuses gives an infinite cost."""
    if not np.all(np.isfinite(problem.fun(start))):
        return start, np.inf
    start = np.clip(start, lower, upper)
    try:
        sol = least_squares(
            problem.fun,
            start,
            jac=problem.jac,
            bounds=(lower, upper),
            method="trf",
            x_scale=SCALE[: problem.dim],
            max_nfev=MAX_NFEV,
        )
    except (ValueError, np.linalg.LinAlgError):  # non-finite residuals on the way
        return start, np.inf
    cost = float(np.sum(sol.fun**2))
    return sol.x, cost if np.isfinite(cost) else np.inf


def stage_spans(span: int, window_frames: int, settings: InferSettings) -> list[int]:
    """Frames (spans) of each continuation stage: windows growing by factors of 2 up to the
    full one."""
    full = min(span, window_frames)
    stages = [full]
    while len(stages) < settings.n_stages and stages[-1] // 2 >= MIN_STAGE_FRAMES:
        stages.append(stages[-1] // 2)
    return stages[::-1]


def fit_track(
    xy_um: FloatArray,
    frames: IntArray,
    window_frames: int,
    v_start_um_s: FloatArray,
    v_bound_um_s: float,
    noise_um: float,
    drive: Drive,
    phase_deg: float | None,
    settings: InferSettings,
    rng: np.random.Generator,
    *,
    params: RollerParameters | None = None,
    n_starts: int | None = None,
    shared: SharedUncertainty | None = None,
) -> Fit:
    """Fit a track's first ``window_frames`` frames with the model.

    The starts are scored on a short first window, where the misfit has few local minima; the
    best are refined there, then carried over windows that double up to the full one
    (continuation), refining at each.

    Parameters
    ----------
    xy_um : ndarray, shape (n, 2)
        Positions [µm] at ``frames``.
    frames : ndarray of int, shape (n,)
        Their frames from the first (0), increasing (gaps allowed).
    window_frames : int
        Frames of the fitting window (from the first frame, gaps included).
    v_start_um_s : ndarray, shape (2,)
        Velocity at the first frame estimated from the positions [µm/s].
    v_bound_um_s : float
        Bound of each component of v_e [µm/s] (:func:`speed_bound`).
    noise_um : float
        Localisation noise [µm], for the stopping rule.
    drive : Drive
    phase_deg : float or None
        Field phase at the first frame [deg]; None fits it.
    settings : InferSettings
    rng : numpy Generator
        Draws the starts.
    params : RollerParameters, optional
        In place of ``drive.params``.
    n_starts : int, optional
        In place of ``settings.n_starts``.
    shared : SharedUncertainty, optional
        Uncertainty of the ratios and the phase held fixed, carried into the covariance.

    Raises
    ------
    FitFailedError
        When no candidate could be evaluated.
    """
    deadline = time.monotonic() + settings.max_seconds
    stages = stage_spans(int(frames[-1]) + 1, window_frames, settings)
    problems = []
    for span in stages:
        keep = frames < span
        problems.append(Problem(xy_um[keep], frames[keep], drive, phase_deg, params))
    final = problems[-1]
    lower, upper = bounds(v_bound_um_s, phase_deg is None)
    # one step for every evaluation of this fit: its differences never mix two discretisations
    step = fit_step(drive, params or drive.params, MOMENT_BOUND_PAM2, v_bound_um_s)
    for problem in problems:
        problem.dt_s = step
    best, best_cost, around, n_tried = np.zeros(final.dim), np.inf, None, 0
    status = STATUS_OK
    first_round = settings.n_starts if n_starts is None else n_starts
    for round_ in range(settings.max_rounds):
        starts = _starts(
            rng, first_round * 2**round_, v_start_um_s, drive, phase_deg, around, lower, upper
        )
        n_tried += len(starts)
        cost = np.sum(problems[0].batch(starts) ** 2, axis=1)
        cost[~np.isfinite(cost)] = np.inf
        if not np.isfinite(best_cost) and np.isfinite(cost.min()):
            # the best start so far, in case the budget ends before any refinement
            first = starts[int(np.argmin(cost))]
            best, best_cost = first, float(np.sum(final.fun(first) ** 2))
        for i in np.argsort(cost)[: settings.n_refine]:
            if not np.isfinite(cost[i]):
                break
            if time.monotonic() > deadline:
                status = f"time budget of {settings.max_seconds:g} s exceeded: best state so far"
                break
            theta, c = starts[i], float(cost[i])
            for problem in problems:
                theta, c = _refine(problem, theta, lower, upper)
                if not np.isfinite(c):
                    break
            if c < best_cost:
                best, best_cost = theta, c
        if status != STATUS_OK or _rms(best_cost, final.n) <= settings.converged_factor * noise_um:
            break
        around = best if np.isfinite(best_cost) else None
    if not np.isfinite(best_cost):
        raise FitFailedError(
            f"no candidate state could be simulated over the fitting window ({n_tried} starts)"
        )
    covariance = _covariance(final, best, best_cost, noise_um, shared)
    fitted_phase = phase_deg is None
    phase = float(best[5] % 360.0) if phase_deg is None else float(phase_deg)
    phase_err = float(np.sqrt(max(covariance[5, 5], 0.0))) if fitted_phase else 0.0
    return Fit(
        best[:5].copy(),
        phase,
        covariance[:5, :5],
        phase_err,
        _rms(best_cost, final.n),
        final.n,
        n_tried,
        status,
    )


def _rms(cost: float, n_frames: int) -> float:
    return float(np.sqrt(cost / (2 * n_frames)))


def _covariance(
    problem: Problem,
    theta: FloatArray,
    cost: float,
    noise_um: float,
    shared: SharedUncertainty | None = None,
) -> FloatArray:
    """s² (JᵀJ)⁻¹ + G Σ Gᵀ: s² = max(cost / (2n - p - 2), noise²) (p parameters and the two
    profiled start coordinates; a fit better than the noise is luck, not precision), and the
    shared unknowns' covariance Σ carried through G = −(JᵀJ)⁻¹ Jᵀ ∂r/∂(shared)."""
    jac = problem.jac(theta)
    if not np.all(np.isfinite(jac)):
        return np.full((problem.dim, problem.dim), np.nan)
    dof = max(jac.shape[0] - problem.dim - 2, 1)
    normal_inv = np.linalg.pinv(jac.T @ jac)
    cov = normal_inv * max(cost / dof, noise_um**2)
    if shared is None or not shared.any:
        return cov
    columns, variances = _shared_columns(problem, theta, shared)
    if columns:
        b = np.column_stack(columns)
        g = -normal_inv @ (jac.T @ b)
        if np.all(np.isfinite(g)):
            cov = cov + g @ variances @ g.T
    return cov


def _shared_columns(
    problem: Problem, theta: FloatArray, shared: SharedUncertainty
) -> tuple[list[FloatArray], FloatArray]:
    """Forward differences of the residuals in the shared unknowns, and their covariance."""
    r0 = problem.fun(theta)
    params = problem.params or problem.drive.params
    columns: list[FloatArray] = []
    blocks: list[FloatArray] = []
    if shared.ratio_covariance is not None:
        h = 1e-5
        for shifted in (
            params.replace(mu_perp=params.mu_perp * np.exp(h)),
            params.replace(mu_t=params.mu_t * np.exp(h)),
        ):
            other = Problem(problem.data, problem.index, problem.drive, problem.phase_deg, shifted)
            other.dt_s = problem.dt_s
            columns.append((other.fun(theta) - r0) / h)
        blocks.append(np.asarray(shared.ratio_covariance, dtype=np.float64))
    if shared.phase_sd_deg > 0 and problem.phase_deg is not None:
        h = 1e-4
        other = Problem(
            problem.data, problem.index, problem.drive, problem.phase_deg + h, problem.params
        )
        other.dt_s = problem.dt_s
        columns.append((other.fun(theta) - r0) / h)
        blocks.append(np.array([[shared.phase_sd_deg**2]]))
    from scipy.linalg import block_diag

    return columns, (block_diag(*blocks) if blocks else np.zeros((0, 0)))


def state_columns(fit: Fit) -> dict[str, float]:
    """The fitted initial state in the file units, with standard errors (delta method).

    The moment's x, y and ψ are given in the frame where the field points along +x at the
    particle's first frame (the frame of an initial-conditions file).

    Returns
    -------
    dict
        ``m0_x_Am2 … psi_deg`` and their ``*_err_*`` standard errors, ``m0_norm_Am2``,
        ``m0_elevation_deg``, ``m0_azimuth_deg``, ``v0_um_s``.
    """
    a = np.eye(5)
    a[0:2, 0:2] = a[3:5, 3:5] = rotation(fit.phase_deg)
    theta = a @ fit.theta
    cov = a @ fit.covariance @ a.T
    mx, my, mz, vx, vy = theta
    rho2 = max(mx * mx + my * my, 1e-300)
    rho, norm2 = np.sqrt(rho2), max(rho2 + mz * mz, 1e-300)
    norm, v2 = np.sqrt(norm2), max(vx * vx + vy * vy, 1e-300)
    deg = 180.0 / np.pi
    grads = {
        "m0_norm": (norm / PAM2_PER_AM2, np.array([mx, my, mz, 0, 0]) / norm / PAM2_PER_AM2),
        "m0_elevation": (
            np.arctan2(mz, rho) * deg,
            np.array([-mz * mx / (rho * norm2), -mz * my / (rho * norm2), rho / norm2, 0, 0]) * deg,
        ),
        "m0_azimuth": (
            np.arctan2(my, mx) * deg % 360.0,
            np.array([-my / rho2, mx / rho2, 0, 0, 0]) * deg,
        ),
        "v0": (np.sqrt(v2), np.array([0, 0, 0, vx, vy]) / np.sqrt(v2)),
        "psi": (np.arctan2(vy, vx) * deg % 360.0, np.array([0, 0, 0, -vy / v2, vx / v2]) * deg),
    }
    units = {
        "m0_norm": "Am2",
        "m0_elevation": "deg",
        "m0_azimuth": "deg",
        "v0": "um_s",
        "psi": "deg",
    }
    out: dict[str, float] = {}
    for i, axis in enumerate("xyz"):
        out[f"m0_{axis}_Am2"] = float(theta[i] / PAM2_PER_AM2)
        out[f"m0_{axis}_err_Am2"] = float(np.sqrt(max(cov[i, i], 0.0)) / PAM2_PER_AM2)
    for name, (value, grad) in grads.items():
        out[f"{name}_{units[name]}"] = float(value)
        out[f"{name}_err_{units[name]}"] = float(np.sqrt(max(grad @ cov @ grad, 0.0)))
    return out
