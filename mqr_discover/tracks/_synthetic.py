"""Synthetic tracks: simulated rollers seen as a tracker would report them."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from reference_model import (
    DEFAULT_DT_S,
    UM_PER_M,
    InitialConditions,
    RollerParameters,
    Scheme,
    SimulationSettings,
    simulate_trajectories,
    stable_settings,
)

#: Largest integration step of the model [s] (the RK4 scheme is converged there).
MAX_DT_S = 5e-3


def model_step(frame_interval_s: float) -> float:
    """Largest RK4 step <= 5 ms that divides the frame interval [s]."""
    return frame_interval_s / math.ceil(frame_interval_s / MAX_DT_S - 1e-9)


def simulate_tracks(
    initial: InitialConditions,
    *,
    frame_interval_s: float,
    n_frames: int,
    noise_um: float,
    pixel_size_um: float = 1.0,
    params: RollerParameters | None = None,
    seed: int = 0,
    scheme: Scheme = "rk4",
) -> pd.DataFrame:
    """A trackpy-style table of simulated rollers: ``frame, particle, x, y`` in pixels.

    Each roller starts at a random place of a 2 mm field of view and at a random first frame
    (0–49); particle ids are ``initial.roller_id``. The field is at +x at each roller's first frame.

    Parameters
    ----------
    initial : InitialConditions
        The rollers.
    frame_interval_s : float
        Time between frames [s].
    n_frames : int
        Frames per roller.
    noise_um : float
        Standard deviation of the Gaussian localisation noise per coordinate [µm].
    pixel_size_um : float
        Pixel size [µm].
    params : RollerParameters, optional
        Model parameters.
    seed : int
        Seeds the offsets and the noise.
    scheme : {"rk4", "paper"}
        Integrator: RK4 at the largest step <= 5 ms dividing the frame interval, or the paper's
        rotate–project at the largest step <= 0.1 ms dividing it.
    """
    step = model_step(frame_interval_s)
    if scheme == "paper":
        step = frame_interval_s / math.ceil(frame_interval_s / DEFAULT_DT_S["paper"] - 1e-9)
    settings = SimulationSettings(
        scheme=scheme,
        dt_s=step,
        duration_s=(n_frames - 1) * frame_interval_s,
        sample_interval_s=frame_interval_s,
    )
    settings = stable_settings(initial, params or RollerParameters(), settings)
    traj = simulate_trajectories(initial, params, settings, trajectory_interval_s=frame_interval_s)
    rng = np.random.default_rng(seed)
    k = len(initial)
    start = rng.uniform(0.0, 2000.0, (k, 1, 2))
    xy = traj.position_m * UM_PER_M + start + noise_um * rng.standard_normal((k, n_frames, 2))
    first = rng.integers(0, 50, k)
    return pd.DataFrame(
        {
            "frame": (first[:, None] + np.arange(n_frames)).ravel(),
            "particle": np.repeat(initial.roller_id, n_frames),
            "x": xy[:, :, 0].ravel() / pixel_size_um,
            "y": xy[:, :, 1].ravel() / pixel_size_um,
        }
    )
