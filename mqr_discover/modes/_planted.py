"""Planted trajectories: analytic paths of each mode, with random sizes, phases and tracking
noise, to check that the mode rule names them (tests and ``bench/modes_planted.py``).

Each kind is a velocity field v(t) in the plane (µm/s), integrated exactly (closed forms), at
the field frequency f; sizes and phases are drawn per copy from ``rng``:

- ``circle``: a clockwise circle at the field's angular speed, speed 60–150 µm/s (circular);
- ``trochoid``: clockwise loops drifting at 10–35 % of the loop speed (helical);
- ``wavy-cw``: a drift turning clockwise by 0.05–0.15 turns per field period, with a
  clockwise circling at the field frequency and 30–60 % of the drift speed superposed
  (helical-wavy);
- ``wavy-ccw``: the same with the drift turning counter-clockwise by 0.05–0.1 turns per
  period (wavy);
- ``loop``: a counter-clockwise circle turning through 1.2–2.5 turns in all (loop);
- ``arc``: a counter-clockwise arc of 90–270° (open-loop);
- ``line``: a straight line (straight).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The mode each planted kind must be given.
PLANTED_MODES: dict[str, str] = {
    "circle": "circular",
    "trochoid": "helical",
    "wavy-cw": "helical-wavy",
    "wavy-ccw": "wavy",
    "loop": "loop",
    "arc": "open-loop",
    "line": "straight",
}


def planted_path(
    kind: str, t_s: FloatArray, frequency_hz: float, rng: np.random.Generator
) -> tuple[FloatArray, FloatArray]:
    """Positions and velocities of one planted trajectory, without noise.

    Parameters
    ----------
    kind : str
        One of :data:`PLANTED_MODES`.
    t_s : ndarray, shape (S,)
        Times [s], from 0.
    frequency_hz : float
        Field frequency f [Hz] (the circling of ``circle``, ``trochoid`` and the wavy kinds).
    rng : Generator
        Draws the copy's sizes and phases.

    Returns
    -------
    position_um, velocity_um_s : ndarray, shape (S, 2)
    """
    t = np.asarray(t_s, dtype=np.float64)
    duration = float(t[-1])
    omega = 2 * np.pi * frequency_hz
    phase = rng.uniform(0, 2 * np.pi)
    speed = rng.uniform(60.0, 150.0)
    if kind in ("circle", "trochoid"):
        drift = 0.0 if kind == "circle" else rng.uniform(0.10, 0.35) * speed
        heading = rng.uniform(0, 2 * np.pi)
        a = -omega * t + phase  # clockwise
        radius = speed / omega
        pos = radius * np.column_stack([np.cos(a), np.sin(a)])
        vel = speed * np.column_stack([np.sin(a), -np.cos(a)])
        d = np.array([np.cos(heading), np.sin(heading)])
        return pos + drift * t[:, None] * d, vel + drift * d
    if kind in ("wavy-cw", "wavy-ccw"):
        # the drift turns slower than the wiggle turns back: once per 7-20 field periods
        per_period = rng.uniform(0.05, 0.15) if kind == "wavy-cw" else -rng.uniform(0.05, 0.1)
        turns = per_period * frequency_hz * duration
        rate = -2 * np.pi * turns / duration  # < 0: clockwise drift
        wiggle = rng.uniform(0.3, 0.6) * speed
        b = rate * t + phase
        a = -omega * t + rng.uniform(0, 2 * np.pi)
        vel = speed * np.column_stack([np.cos(b), np.sin(b)]) + wiggle * np.column_stack(
            [np.sin(a), -np.cos(a)]
        )
        pos = (speed / rate) * np.column_stack(
            [np.sin(b) - np.sin(phase), np.cos(phase) - np.cos(b)]
        )
        pos += (wiggle / omega) * np.column_stack(
            [np.cos(a) - np.cos(a[0]), np.sin(a) - np.sin(a[0])]
        )
        return pos, vel
    if kind in ("loop", "arc"):
        total = (
            rng.uniform(1.2, 2.5) * 2 * np.pi
            if kind == "loop"
            else np.radians(rng.uniform(90, 270))
        )
        rate = total / duration  # counter-clockwise
        b = rate * t + phase
        vel = speed * np.column_stack([-np.sin(b), np.cos(b)])
        pos = (speed / rate) * np.column_stack(
            [np.cos(b) - np.cos(phase), np.sin(b) - np.sin(phase)]
        )
        return pos, vel
    if kind == "line":
        d = np.array([np.cos(phase), np.sin(phase)])
        return speed * t[:, None] * d, np.broadcast_to(speed * d, (len(t), 2)).copy()
    raise ValueError(f"unknown planted kind {kind!r} (known: {', '.join(PLANTED_MODES)})")
