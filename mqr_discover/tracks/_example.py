"""A particle drawn in the figure: the data the figure needs, and nothing that draws."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Example:
    """One particle drawn in the figure: measured and (with inference) modelled series.

    Attributes
    ----------
    particle : int
    t_s : ndarray, shape (n,) — time from the particle's first frame [s], frames that exist
    xy_um : ndarray, shape (n, 2) — measured positions relative to the first frame [µm]
    speed_t_s : ndarray, shape (s,) — times of the smoothed speeds (every frame) [s]
    speed_um_s : ndarray, shape (s,) — speed from the smoothed positions [µm/s]
    model_t_s : ndarray or None — times of the model series [s]
    model_xy_um, model_speed_um_s : ndarray or None — the fitted model over the whole track
    fit_window_s : float or None — duration fitted [s]
    """

    particle: int
    t_s: FloatArray
    xy_um: FloatArray
    speed_t_s: FloatArray
    speed_um_s: FloatArray
    model_t_s: FloatArray | None
    model_xy_um: FloatArray | None
    model_speed_um_s: FloatArray | None
    fit_window_s: float | None
