"""The model seen from a track: positions at the frames of many candidate initial states at once.

A candidate is θ = (m_x, m_y, m_z, v_x, v_y): the initial moment [pA m² = 1e-12 A m²] and the
initial electric (Quincke) velocity v_e(0) = v0 (cos ψ, sin ψ) [µm/s], both in the track's
frame. Writing v_e(0) as a vector, rather than (v0, ψ), leaves no sign ambiguity (v0 > 0 and
ψ + 180° describe the same motion as -v0 and ψ) and no wrap-around of ψ for the optimizer.

The field seen by a track is B0 (cos(ωt + φ), -sin(ωt + φ)), t = 0 at its first frame (φ is the
recording's phase at frame 0 advanced by ω × the first frame's time). The model is unchanged by a
rotation of everything about z, so a phase φ is the simulator's φ-free problem in a frame turned
by φ: the candidate's in-plane vectors are turned by +φ, simulated with the field along +x at
t = 0, and the positions turned back by -φ. Each candidate of a batch may have its own φ.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reference_model import (
    DEFAULT_DT_S,
    PAM2_PER_AM2,
    UM_PER_M,
    InitialConditions,
    RollerParameters,
    Shooter,
    SimulationSettings,
    simulate_trajectories,
    stable_settings,
)

FloatArray = NDArray[np.float64]

#: Unit of the moment in a candidate [A m²].
MOMENT_UNIT_AM2 = 1.0 / PAM2_PER_AM2
#: Largest integration step of the model [s]: the RK4 default, where the scheme is converged.
MAX_DT_S = DEFAULT_DT_S["rk4"]


def model_step(frame_interval_s: float) -> float:
    """Largest RK4 step <= :data:`MAX_DT_S` that divides the frame interval [s]."""
    return frame_interval_s / math.ceil(frame_interval_s / MAX_DT_S - 1e-9)


@dataclass(frozen=True)
class Drive:
    """The rotating field of a recording and the model parameters.

    Attributes
    ----------
    frequency_hz : float — field frequency f [Hz]
    field_mT : float — field magnitude B0 [mT]
    frame_interval_s : float — time between frames [s]
    params : RollerParameters — model parameters
    """

    frequency_hz: float
    field_mT: float
    frame_interval_s: float
    params: RollerParameters

    def start_phase_deg(self, phase_deg: float, first_frame: int) -> float:
        """Phase [deg] of the field at a particle's first frame, in [0, 360), for the
        recording's phase ``phase_deg`` at frame 0: φ + ω × first_frame × Δt."""
        cycles = (self.frequency_hz * self.frame_interval_s * first_frame) % 1.0
        return float((phase_deg + 360.0 * cycles) % 360.0)


def rotation(angle_deg: float | FloatArray) -> FloatArray:
    """Matrix (2, 2), or (..., 2, 2) for an array of angles, of a counter-clockwise rotation
    by ``angle_deg``."""
    a = np.radians(np.asarray(angle_deg, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    return np.stack((np.stack((c, -s), -1), np.stack((s, c), -1)), -2)


def _unit(angle_deg: float | FloatArray, ndim: int) -> complex | NDArray[np.complex128]:
    """e^{i angle}, shaped (K, 1, ...) to turn ``ndim - 1`` dimensional rows of complex."""
    a = np.radians(np.asarray(angle_deg, dtype=np.float64))
    if a.ndim:
        return np.exp(1j * a).reshape(a.shape[0], *([1] * (ndim - 2)))
    return complex(np.cos(a), np.sin(a))


def turn(vectors: FloatArray, angle_deg: float | FloatArray) -> FloatArray:
    """Row vectors (K, ..., 2) turned counter-clockwise by one angle or one angle per row."""
    # (x, y) as x + iy: one complex product per vector (the fits turn every candidate twice)
    v = np.ascontiguousarray(vectors, dtype=np.float64)
    z = v.view(np.complex128)[..., 0] * _unit(angle_deg, v.ndim)
    return np.ascontiguousarray(z)[..., None].view(np.float64)


def to_field_frame(theta: FloatArray, phase_deg: float | FloatArray) -> FloatArray:
    """Candidates (K, 5) expressed in the frame where the field is along +x at t = 0 (one phase,
    or one per candidate)."""
    theta = np.atleast_2d(np.asarray(theta, dtype=np.float64))
    out = np.empty((theta.shape[0], 6))
    out[:, 0:2] = theta[:, 0:2]
    out[:, 2:4] = theta[:, 3:5]
    # moment (x, y) and v_e in one complex array of two columns
    out.view(np.complex128)[:, 0:2] *= _unit(phase_deg, 3)
    return np.column_stack((out[:, 0:2], theta[:, 2], out[:, 2:4]))


def initial_conditions(theta_field: FloatArray, drive: Drive) -> InitialConditions:
    """The simulator's initial conditions of candidates (K, 5) given in the field frame."""
    vx, vy = theta_field[:, 3], theta_field[:, 4]
    v0 = np.maximum(np.hypot(vx, vy), 1e-9)  # the simulator needs v0 > 0
    return InitialConditions.from_arrays(
        frequency_hz=drive.frequency_hz,
        field_mT=drive.field_mT,
        m0_Am2=theta_field[:, 0:3] * MOMENT_UNIT_AM2,
        v0_um_s=v0,
        psi_deg=np.degrees(np.arctan2(vy, vx)) % 360.0,
    )


def trajectory(
    theta: FloatArray,
    n_frames: int,
    drive: Drive,
    phase_deg: float | FloatArray,
    params: RollerParameters | None = None,
    dt_s: float | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Model positions and velocities of candidates at the frames, positions from (0, 0).

    Parameters
    ----------
    theta : ndarray, shape (K, 5)
        Candidates in the track's frame (module docstring).
    n_frames : int
        Frames t = 0, Δt, …, (n_frames - 1) Δt, n_frames >= 2.
    drive : Drive
    phase_deg : float or ndarray, shape (K,)
        Field phase at t = 0 [deg], one for all candidates or one each.
    params : RollerParameters, optional
        Model parameters in place of ``drive.params``.
    dt_s : float, optional
        Integration step [s], dividing the frame interval; by default the largest stable one
        for the batch. A fit passes one step for all its evaluations (:func:`fit_step`), so that
        its differences never mix two discretisations.

    Returns
    -------
    position_um, velocity_um_s : ndarray, shape (K, n_frames, 2)
        In the track's frame [µm] and [µm/s].

    Raises
    ------
    ValueError
        For candidates that ``dt_s`` cannot integrate stably (or at all).
    """
    dt = drive.frame_interval_s
    settings = SimulationSettings(
        dt_s=model_step(dt) if dt_s is None else dt_s,
        duration_s=(n_frames - 1) * dt,
        sample_interval_s=dt,
    )
    params = params or drive.params
    field_frame = to_field_frame(theta, phase_deg)
    initial = initial_conditions(field_frame, drive)
    if dt_s is None:
        # candidates with strong moments need a smaller step: one step for the whole batch
        settings = stable_settings(initial, params, settings)
    traj = simulate_trajectories(initial, params, settings, trajectory_interval_s=dt)
    back = -np.asarray(phase_deg, dtype=np.float64)
    return (
        turn(traj.position_m * UM_PER_M, back),
        turn(traj.velocity_m_s * UM_PER_M, back),
    )


@functools.lru_cache(maxsize=64)
def _shooter(drive: Drive, params: RollerParameters, dt_s: float, n_frames: int) -> Shooter:
    """One checked :class:`~reference_model.Shooter` per drive, step and span: a fit evaluates
    the same one thousands of times."""
    return Shooter(
        drive.frequency_hz, drive.field_mT, params, dt_s, drive.frame_interval_s, n_frames
    )


def positions(
    theta: FloatArray,
    n_frames: int,
    drive: Drive,
    phase_deg: float | FloatArray,
    params: RollerParameters | None = None,
    dt_s: float | None = None,
) -> FloatArray:
    """Model positions [µm] of candidates (K, 5) at the frames, (K, n_frames, 2), from (0, 0)
    (see :func:`trajectory`). At a given step, through the simulator's
    :class:`~reference_model.Shooter` (the same kernel, checked once): a candidate the step
    cannot integrate has ``inf`` positions instead of raising."""
    if dt_s is None:
        return trajectory(theta, n_frames, drive, phase_deg, params, dt_s)[0]
    shooter = _shooter(drive, params or drive.params, dt_s, n_frames)
    field_frame = to_field_frame(theta, phase_deg)
    pos = shooter.positions(field_frame[:, 0:3] * MOMENT_UNIT_AM2, field_frame[:, 3:5])
    with np.errstate(invalid="ignore"):
        return turn(pos, -np.asarray(phase_deg, dtype=np.float64))


def fit_step(drive: Drive, params: RollerParameters, moment_bound: float, v_bound: float) -> float:
    """The largest stable step [s] for every candidate inside the bounds (each moment component
    within ±``moment_bound`` pA m², each v_e component within ±``v_bound`` µm/s): the worst
    corner of the box, so that one step serves a whole fit."""
    dt = drive.frame_interval_s
    corner = InitialConditions.from_arrays(
        frequency_hz=drive.frequency_hz,
        field_mT=drive.field_mT,
        m0_Am2=[[moment_bound * MOMENT_UNIT_AM2] * 3],
        v0_um_s=np.sqrt(2.0) * v_bound,
        psi_deg=0.0,
    )
    settings = SimulationSettings(dt_s=model_step(dt), duration_s=dt, sample_interval_s=dt)
    return float(stable_settings(corner, params, settings).dt)
