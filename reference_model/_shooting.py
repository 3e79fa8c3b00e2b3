"""Positions of many candidate rollers of one drive at one fixed RK4 step: the simulator's own
kernel for shooting fits, with the step and the drive checked once instead of at every call.

A fit evaluates the same drive (frequency, field, parameters, step, frames) for thousands of
small batches of candidates; :func:`~reference_model.simulate_trajectories` checks and
prepares every call, which costs far more than the integration of a few rollers over a few
seconds. :class:`Shooter` runs the same kernel with the same arithmetic (the results are
identical to ``simulate_trajectories`` at that step), and instead of refusing a candidate whose
rotation per step exceeds the scheme's bound, returns ``inf`` positions for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels
from ._errors import InputError
from ._parameters import RollerParameters
from ._schema import MT_PER_T, UM_PER_M
from ._simulate import RK4_MAX_ROTATION

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class Shooter:
    """The RK4 integration of candidates of one drive, checked once.

    Parameters
    ----------
    frequency_hz : float — field frequency f [Hz]
    field_mT : float — field magnitude B0 [mT]
    params : RollerParameters — mobilities and radius (its ``field_T``, if set, must be
        ``field_mT``)
    dt_s : float — RK4 step [s], dividing ``frame_interval_s``
    frame_interval_s : float — interval of the positions returned [s]
    n_frames : int — positions per candidate, t = 0, Δt, …, (n_frames − 1) Δt

    Raises
    ------
    InputError
        For a step that does not divide the frame interval, non-positive or non-finite values,
        or a field that contradicts ``params.field_T``.
    """

    frequency_hz: float
    field_mT: float
    params: RollerParameters
    dt_s: float
    frame_interval_s: float
    n_frames: int

    def __post_init__(self) -> None:
        for name, positive in (
            ("frequency_hz", False),
            ("field_mT", False),
            ("dt_s", True),
            ("frame_interval_s", True),
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and (value > 0 if positive else value >= 0)):
                raise InputError(
                    f"Shooter: {name} must be a finite number {'>' if positive else '>='} 0, "
                    f"got {value!r}"
                )
        if not isinstance(self.n_frames, int) or self.n_frames < 2:
            raise InputError(
                f"Shooter: n_frames must be a whole number >= 2, got {self.n_frames!r}"
            )
        steps = self.frame_interval_s / self.dt_s
        if abs(steps - round(steps)) > 1e-9 * steps:
            raise InputError(
                f"Shooter: dt_s {self.dt_s:g} s does not divide the frame interval "
                f"{self.frame_interval_s:g} s"
            )
        if self.params.field_T is not None and not math.isclose(
            self.params.field_T * MT_PER_T, self.field_mT, rel_tol=1e-12
        ):
            raise InputError(
                f"Shooter: params.field_T is {self.params.field_T * MT_PER_T:g} mT, the drive's "
                f"field {self.field_mT:g} mT"
            )

    @property
    def steps_per_frame(self) -> int:
        """RK4 steps between two positions."""
        return round(self.frame_interval_s / self.dt_s)

    def positions(self, m0_Am2: ArrayLike, v_e_um_s: ArrayLike) -> FloatArray:
        """Positions [µm] of candidates from (0, 0), with the field along +x at t = 0.

        Parameters
        ----------
        m0_Am2 : array_like, shape (K, 3)
            Initial moments [A m²].
        v_e_um_s : array_like, shape (K, 2)
            Initial electric (Quincke) velocities v_e(0) [µm/s]; a zero velocity is taken as
            1e-9 µm/s along +x (the model needs a direction).

        Returns
        -------
        ndarray, shape (K, n_frames, 2)
            ``inf`` for a candidate the step cannot integrate within the scheme's bound on the
            rotation per step, or whose values are not finite.
        """
        m0 = np.ascontiguousarray(np.atleast_2d(np.asarray(m0_Am2, dtype=np.float64)))
        v_e = np.atleast_2d(np.asarray(v_e_um_s, dtype=np.float64))
        k = len(m0)
        speed = np.hypot(v_e[:, 0], v_e[:, 1])
        moving = speed > 0
        u0 = np.zeros((k, 2))
        u0[:, 0] = 1.0
        u0[moving] = v_e[moving] / speed[moving, None]
        v0 = np.where(moving, speed, 1e-9) / UM_PER_M
        b0 = self.field_mT / MT_PER_T
        p = self.params
        with np.errstate(all="ignore"):
            rotation = _kernels.rotation_per_step(v0, b0, m0, p.c, p.g, p.mu_perp, self.dt_s)
        good = np.isfinite(rotation) & (rotation <= RK4_MAX_ROTATION)
        good &= np.isfinite(m0).all(axis=1) & np.isfinite(v0)
        idx = np.flatnonzero(good)
        out = np.full((k, self.n_frames, 2), np.inf)
        m = len(idx)
        if m:
            omega = 2.0 * np.pi * self.frequency_hz
            half = 0.5 * self.dt_s * omega
            sps = self.steps_per_frame
            part = np.empty((m, self.n_frames, _kernels.N_TRAJECTORY_COLUMNS))
            every = m == k  # the usual case: no copies of the candidates
            # the shape features are not wanted: every sample weighted 0, into a scratch array
            _kernels.record(
                False,
                m0 if every else m0[idx],
                np.ascontiguousarray(u0 if every else u0[idx]),
                v0 if every else v0[idx],
                np.full(m, b0),
                np.full(m, omega),
                np.full(m, math.cos(half)),
                np.full(m, math.sin(half)),
                self.dt_s,
                sps,
                self.n_frames,
                sps,
                p.c,
                p.g,
                p.mu_perp,
                np.empty(m),
                np.empty(m),
                part,
                np.zeros(m, dtype=np.int64),
                self.frame_interval_s,
                np.zeros(m),
                0.0,
                0.0,
                np.empty((m, _kernels.N_FEATURES)),
            )
            out[idx] = part[:, :, 0:2]
        out *= UM_PER_M
        return out
