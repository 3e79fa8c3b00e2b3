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

from ._model import Drive, model_step, turn

#: Steps of the synthetic tracks' integration per step of the fits' model.
TRUTH_SUBSTEPS = 4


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
    field_phase_deg: float = 0.0,
    y_axis: str = "down",
    max_first_frame: int = 49,
) -> pd.DataFrame:
    """A trackpy-style table of simulated rollers: ``frame, particle, x, y`` in pixels.

    Each roller starts at a random place of a 2 mm field of view and at a random first frame
    k (0 to ``max_first_frame``); particle ids are ``initial.roller_id``. The recording's field
    is B0 (cos(ωt + φ), −sin(ωt + φ)) with t from frame 0 and φ = ``field_phase_deg``, so a roller
    first seen at frame k starts with the field at phase ω k Δt + φ; its initial conditions are
    given in the frame where the field points along +x at its own first frame (the frame of an
    initial-conditions file, and of ``tracks --infer``'s estimates).

    Parameters
    ----------
    initial : InitialConditions
        The rollers (one frequency and field each, as in a file).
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
        Seeds the offsets, the first frames and the noise.
    scheme : {"rk4", "paper"}
        Integrator: RK4 at a quarter of the largest step <= 5 ms dividing the frame interval,
        or the paper's rotate–project at the largest step <= 0.1 ms dividing it.
    field_phase_deg : float
        Phase φ of the field at frame 0 [deg].
    y_axis : {"up", "down"}
        ``"down"`` (the default) writes y as image rows and trackpy do (negated); ``"up"``
        writes the right-handed y.
    max_first_frame : int
        Largest first frame.
    """
    params = params or RollerParameters()
    # a quarter of the fit's step: the tracks stand for continuous motion, so that their own
    # discretisation error (up to 0.5 um over 3 s for the strongest rollers at 4 ms) is not
    # signal that a fit of the ratios would read
    step = model_step(frame_interval_s) / TRUTH_SUBSTEPS
    if scheme == "paper":
        step = frame_interval_s / math.ceil(frame_interval_s / DEFAULT_DT_S["paper"] - 1e-9)
    settings = SimulationSettings(
        scheme=scheme,
        dt_s=step,
        duration_s=(n_frames - 1) * frame_interval_s,
        sample_interval_s=frame_interval_s,
    )
    settings = stable_settings(initial, params, settings)
    traj = simulate_trajectories(initial, params, settings, trajectory_interval_s=frame_interval_s)
    rng = np.random.default_rng(seed)
    k = len(initial)
    start = rng.uniform(0.0, 2000.0, (k, 1, 2))
    first = rng.integers(0, max_first_frame + 1, k)
    phases = np.array(
        [
            Drive(float(f), 0.0, frame_interval_s, params).start_phase_deg(field_phase_deg, int(j))
            for f, j in zip(initial.frequency_hz, first, strict=True)
        ]
    )
    track = turn(traj.position_m * UM_PER_M, -phases)
    xy = track + start + noise_um * rng.standard_normal((k, n_frames, 2))
    if y_axis == "down":
        xy[:, :, 1] = -xy[:, :, 1]
    return pd.DataFrame(
        {
            "frame": (first[:, None] + np.arange(n_frames)).ravel(),
            "particle": np.repeat(initial.roller_id, n_frames),
            "x": xy[:, :, 0].ravel() / pixel_size_um,
            "y": xy[:, :, 1].ravel() / pixel_size_um,
        }
    )
