"""Inference of a tracked roller's hidden initial state by shooting with the model.

Per track, over a fitting window of its first frames: multi-start least squares on the positions,
with the track's unknown start position profiled out (the residual is data minus model, less its
mean). The starts are drawn around what the track shows, evaluated together in one batch of the
kernel; the best few are refined with ``scipy.optimize.least_squares`` (Levenberg–Marquardt, its
Jacobian from forward differences computed as one more batch). When the best fit is still far
above the noise, a further round draws more starts, some around the best fit so far.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from reference_model import MT_PER_T, PAM2_PER_AM2, UM_PER_M

from ._model import Drive, positions, rotation

FloatArray = NDArray[np.float64]

#: Typical scale of each candidate coordinate: moment [pA m²] and velocity [µm/s].
SCALE = np.array([1.0, 1.0, 1.0, 10.0, 10.0])
#: Range of ‖m0‖ the random starts are drawn from, log-uniformly [pA m²].
START_MOMENT_RANGE = (0.1, 100.0)
#: Function evaluations of one least-squares refinement at most.
MAX_NFEV = 200
#: Fewest frames of a continuation stage.
MIN_STAGE_FRAMES = 12


@dataclass(frozen=True)
class InferSettings:
    """How the initial state is inferred.

    Attributes
    ----------
    fit_window_s : float — duration fitted, from the first frame [s]
    n_starts : int — random starts of the first round (later rounds draw twice as many)
    n_refine : int — best starts refined with least squares, per round
    max_rounds : int — rounds at most
    n_stages : int — continuation stages: windows doubling up to ``fit_window_s``
    converged_factor : float — a fit converged if its rms residual <= this × the noise
    """

    fit_window_s: float = 3.0
    n_starts: int = 256
    n_refine: int = 4
    max_rounds: int = 3
    n_stages: int = 3
    converged_factor: float = 1.5

    def __post_init__(self) -> None:
        if not self.fit_window_s > 0:
            raise ValueError(f"the fitting window must be positive, got {self.fit_window_s!r}")
        if min(self.n_starts, self.n_refine, self.max_rounds, self.n_stages) < 1:
            raise ValueError("n_starts, n_refine, max_rounds and n_stages must be >= 1")
        if not self.converged_factor > 0:
            raise ValueError("converged_factor must be positive")


@dataclass(frozen=True, eq=False)
class Fit:
    """Best fit of one track.

    Attributes
    ----------
    theta : ndarray, shape (5,)
        Candidate in the track's frame (m [pA m²], v_e(0) [µm/s]).
    covariance : ndarray, shape (5, 5)
        Its covariance from the Jacobian, s² (JᵀJ)⁻¹ with s² the residual variance.
    rms_um : float
        Root mean square of the position residuals, per coordinate [µm].
    n_frames : int
        Frames fitted.
    n_starts : int
        Starts evaluated.
    """

    theta: FloatArray
    covariance: FloatArray
    rms_um: float
    n_frames: int
    n_starts: int


def _residuals(data: FloatArray, model: FloatArray) -> FloatArray:
    """(K, 2 n) residuals with the start position profiled out."""
    diff = data[None] - model
    diff -= diff.mean(axis=1, keepdims=True)
    return diff.reshape(diff.shape[0], -1)


class _Problem:
    """Residuals and batched forward-difference Jacobian of one track."""

    def __init__(self, data: FloatArray, drive: Drive) -> None:
        self.data = data
        self.drive = drive
        self.n = data.shape[0]

    def batch(self, theta: FloatArray) -> FloatArray:
        return _residuals(self.data, positions(theta, self.n, self.drive))

    def fun(self, theta: FloatArray) -> FloatArray:
        return self.batch(theta[None])[0]

    def jac(self, theta: FloatArray) -> FloatArray:
        steps = 1e-6 * np.maximum(np.abs(theta), SCALE)
        batch = np.vstack([theta, theta + np.diag(steps)])
        r = self.batch(batch)
        return ((r[1:] - r[0]) / steps[:, None]).T  # type: ignore[no-any-return]


def _starts(
    rng: np.random.Generator, n: int, v_start: FloatArray, drive: Drive, around: FloatArray | None
) -> FloatArray:
    """Random candidates consistent with the track's initial velocity.

    The moment is drawn uniformly in direction and log-uniformly in size; v_e(0) then follows
    from the measured initial velocity v(0) = v_e(0) + a μ̃_t m_z B(0). With ``around``, half are
    instead perturbations of that candidate.
    """
    lo, hi = np.log(START_MOMENT_RANGE)
    size = np.exp(rng.uniform(lo, hi, n))
    direction = rng.standard_normal((n, 3))
    m = direction / np.linalg.norm(direction, axis=1, keepdims=True) * size[:, None]
    if around is not None:
        half = n // 2
        m[:half] = around[:3] * (1.0 + 0.3 * rng.standard_normal((half, 3)))
    phase = np.radians(drive.phase_deg)
    b0 = drive.field_mT / MT_PER_T * np.array([np.cos(phase), -np.sin(phase)])
    g = drive.params.g * UM_PER_M / PAM2_PER_AM2  # [µm/s per pA m² T]
    v_e = v_start[None] - g * m[:, 2:3] * b0[None]
    return np.column_stack((m, v_e))


def _refine(problem: _Problem, start: FloatArray) -> tuple[FloatArray, float]:
    sol = least_squares(
        problem.fun, start, jac=problem.jac, method="lm", x_scale=SCALE, max_nfev=MAX_NFEV
    )
    return sol.x, float(np.sum(sol.fun**2))


def _stage_frames(n_frames: int, frame_interval_s: float, settings: InferSettings) -> list[int]:
    """Frames of each continuation stage: windows growing by factors of 2 up to the full one."""
    full = min(n_frames, int(np.floor(settings.fit_window_s / frame_interval_s + 1e-9)) + 1)
    stages = [full]
    while len(stages) < settings.n_stages and stages[-1] // 2 >= MIN_STAGE_FRAMES:
        stages.append(stages[-1] // 2)
    return stages[::-1]


def fit_track(
    xy_um: FloatArray,
    v_start_um_s: FloatArray,
    noise_um: float,
    drive: Drive,
    settings: InferSettings,
    rng: np.random.Generator,
) -> Fit:
    """Fit a track's first ``settings.fit_window_s`` with the model.

    The starts are scored on a short first window, where the misfit has few local minima; the
    best are refined there, then carried over windows that double up to the full one
    (continuation), refining at each.

    Parameters
    ----------
    xy_um : ndarray, shape (n, 2)
        Positions [µm] from the first frame.
    v_start_um_s : ndarray, shape (2,)
        Velocity at the first frame estimated from the positions [µm/s].
    noise_um : float
        Localisation noise [µm], for the stopping rule.
    drive : Drive
    settings : InferSettings
    rng : numpy Generator
        Draws the starts.
    """
    stages = _stage_frames(xy_um.shape[0], drive.frame_interval_s, settings)
    problems = [_Problem(xy_um[:n], drive) for n in stages]
    final = problems[-1]
    best, best_cost, around, n_tried = np.zeros(5), np.inf, None, 0
    for round_ in range(settings.max_rounds):
        starts = _starts(rng, settings.n_starts * 2**round_, v_start_um_s, drive, around)
        n_tried += len(starts)
        cost = np.sum(problems[0].batch(starts) ** 2, axis=1)
        for i in np.argsort(cost)[: settings.n_refine]:
            theta = starts[i]
            for problem in problems:
                theta, c = _refine(problem, theta)
            if c < best_cost:
                best, best_cost = theta, c
        if _rms(best_cost, final.n) <= settings.converged_factor * noise_um:
            break
        around = best
    covariance = _covariance(final, best, best_cost)
    return Fit(best, covariance, _rms(best_cost, final.n), final.n, n_tried)


def _rms(cost: float, n_frames: int) -> float:
    return float(np.sqrt(cost / (2 * n_frames)))


def _covariance(problem: _Problem, theta: FloatArray, cost: float) -> FloatArray:
    """s² (JᵀJ)⁻¹, s² = cost / (2n - 7): five parameters and the two profiled start coordinates."""
    jac = problem.jac(theta)
    dof = max(jac.shape[0] - 7, 1)
    return np.linalg.pinv(jac.T @ jac) * (cost / dof)  # type: ignore[no-any-return]


def state_columns(fit: Fit, phase_deg: float) -> dict[str, float]:
    """The fitted initial state in the file units, with standard errors (delta method).

    The moment's x, y and ψ are given in the frame where the field points along +x at the first
    frame (the frame of an initial-conditions file); it is the track's frame when φ = 0.

    Returns
    -------
    dict
        ``m0_x_Am2 … psi_deg`` and their ``*_err_*`` standard errors, ``m0_norm_Am2``,
        ``m0_elevation_deg``, ``m0_azimuth_deg``, ``v0_um_s``.
    """
    a = np.eye(5)
    a[0:2, 0:2] = a[3:5, 3:5] = rotation(phase_deg)
    theta = a @ fit.theta
    cov = a @ fit.covariance @ a.T
    mx, my, mz, vx, vy = theta
    rho2 = max(mx * mx + my * my, 1e-300)
    rho, norm2 = np.sqrt(rho2), rho2 + mz * mz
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
