"""The model seen from a track: positions at the frames of many candidate initial states at once.

A candidate is θ = (m_x, m_y, m_z, v_x, v_y): the initial moment [pA m² = 1e-12 A m²] and the
initial electric (Quincke) velocity v_e(0) = v0 (cos ψ, sin ψ) [µm/s], both in the track's
frame. Writing v_e(0) as a vector, rather than (v0, ψ), leaves no sign ambiguity (v0 > 0 and
ψ + 180° describe the same motion as -v0 and ψ) and no wrap-around of ψ for the optimizer.

The field of a track is B0 (cos(ωt + φ), -sin(ωt + φ)), t = 0 at its first frame. The model is
unchanged by a rotation of everything about z, so a phase φ is the simulator's φ-free problem in
a frame turned by φ: the candidate's in-plane vectors are turned by +φ, simulated with the field
along +x at t = 0, and the positions turned back by -φ.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reference_model import (
    PAM2_PER_AM2,
    UM_PER_M,
    InitialConditions,
    RollerParameters,
    SimulationSettings,
    simulate_trajectories,
    stable_settings,
)

from ._synthetic import model_step

FloatArray = NDArray[np.float64]

#: Unit of the moment in a candidate [A m²].
MOMENT_UNIT_AM2 = 1.0 / PAM2_PER_AM2


@dataclass(frozen=True)
class Drive:
    """The rotating field of a track and the model parameters.

    Attributes
    ----------
    frequency_hz : float — field frequency f [Hz]
    field_mT : float — field magnitude B0 [mT]
    phase_deg : float — field phase φ at the first frame [deg]
    frame_interval_s : float — time between frames [s]
    params : RollerParameters — model parameters
    """

    frequency_hz: float
    field_mT: float
    phase_deg: float
    frame_interval_s: float
    params: RollerParameters


def rotation(angle_deg: float) -> FloatArray:
    """2 x 2 matrix of a counter-clockwise rotation by ``angle_deg``."""
    a = np.radians(angle_deg)
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def to_field_frame(theta: FloatArray, phase_deg: float) -> FloatArray:
    """Candidates (..., 5) expressed in the frame where the field is along +x at t = 0."""
    rot = rotation(phase_deg)
    out = np.array(theta, dtype=np.float64, copy=True)
    out[..., 0:2] = theta[..., 0:2] @ rot.T
    out[..., 3:5] = theta[..., 3:5] @ rot.T
    return out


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


def trajectory(theta: FloatArray, n_frames: int, drive: Drive) -> tuple[FloatArray, FloatArray]:
    """Model positions and velocities of candidates at the frames, positions from (0, 0).

    Parameters
    ----------
    theta : ndarray, shape (K, 5)
        Candidates in the track's frame (module docstring).
    n_frames : int
        Frames t = 0, Δt, …, (n_frames - 1) Δt, n_frames >= 2.
    drive : Drive

    Returns
    -------
    position_um, velocity_um_s : ndarray, shape (K, n_frames, 2)
        In the track's frame [µm] and [µm/s].
    """
    dt = drive.frame_interval_s
    settings = SimulationSettings(
        dt_s=model_step(dt), duration_s=(n_frames - 1) * dt, sample_interval_s=dt
    )
    field_frame = to_field_frame(np.atleast_2d(theta), drive.phase_deg)
    initial = initial_conditions(field_frame, drive)
    # Candidates with strong moments need a smaller step: one step for the whole batch.
    settings = stable_settings(initial, drive.params, settings)
    traj = simulate_trajectories(initial, drive.params, settings, trajectory_interval_s=dt)
    back = rotation(drive.phase_deg)  # row vectors: p R(φ) = R(-φ) p
    return traj.position_m @ back * UM_PER_M, traj.velocity_m_s @ back * UM_PER_M


def positions(theta: FloatArray, n_frames: int, drive: Drive) -> FloatArray:
    """Model positions [µm] of candidates (K, 5) at the frames, (K, n_frames, 2), from (0, 0)."""
    return trajectory(theta, n_frames, drive)[0]
