"""The candidate terms of the moment law and an RK4 kernel for any coefficient vector.

Units are the scaled ones of the equation-discovery stages: µm, s, pA m² (1e-12 A m²), mT. The
law is dm/dt = w × m with

    w = c_roll (ẑ × v) + c_spin (m × B)_z ẑ + c_align (m × B) + c_prec (−B) + c_zspin ẑ,

so that each term is a covariant (it turns with the plane), norm-preserving vector:

=============  ====================  =========================
name           term                  unit of its coefficient
=============  ====================  =========================
rolling        (ẑ × v) × m           1/µm
spin           (m × B)_z ẑ × m       1/(s pA m² mT)
alignment      (m × B) × m           1/(s pA m² mT)
precession     m × B                 1/(s mT)
z-spin         ẑ × m                 1/s
=============  ====================  =========================

The paper's law is rolling (c_roll = μ_r/(a μ̃_t), rolling without slip) plus spin
(c_spin = μ_⊥). The in-plane velocity keeps the paper's form, v = v0 u + g m_z (B_x, B_y) with
g = a μ̃_t, and the direction u of the electric velocity turns with the spin alone,
du/dt = c_spin (m × B)_z ẑ × u (the paper's Ω_z): the other candidates act on the moment only.

The kernel is the reference simulator's RK4 (the same stages, the field advanced by an exact
rotation per half step, ‖m‖ and ‖u‖ restored after each step, positions integrated with the RK4
weights of the velocity), with the general w; with only rolling and spin it reproduces the
reference positions to rounding.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: The candidate terms, in the order of a coefficient vector.
TERMS = ("rolling", "spin", "alignment", "precession", "z-spin")
N_TERMS = len(TERMS)
#: Each term's formula and the unit of its coefficient.
FORMULAS = {
    "rolling": "(z x v) x m",
    "spin": "(m x B)_z z x m",
    "alignment": "(m x B) x m",
    "precession": "m x B",
    "z-spin": "z x m",
}
UNITS = {
    "rolling": "1/um",
    "spin": "1/(s pAm2 mT)",
    "alignment": "1/(s pAm2 mT)",
    "precession": "1/(s mT)",
    "z-spin": "1/s",
}
#: Largest rotation of m per RK4 step [rad] that a step is chosen for.
MAX_ROTATION = 0.5

_jit = nb.njit(nogil=True, cache=True, error_model="numpy")


def term_vectors(m: FloatArray, v: FloatArray, b: FloatArray) -> FloatArray:
    """Each candidate term at one state, (5, 3), in the order of :data:`TERMS`.

    Parameters
    ----------
    m : ndarray, shape (3,) — moment [pA m²]
    v : ndarray, shape (2,) — in-plane velocity [µm/s]
    b : ndarray, shape (2,) — in-plane field [mT]
    """
    z = np.array([0.0, 0.0, 1.0])
    v3 = np.array([v[0], v[1], 0.0])
    b3 = np.array([b[0], b[1], 0.0])
    mxb = np.cross(m, b3)
    return np.array(
        [
            np.cross(np.cross(z, v3), m),
            mxb[2] * np.cross(z, m),
            np.cross(mxb, m),
            mxb,
            np.cross(z, m),
        ]
    )


@_jit
def _rhs(mx, my, mz, ux, uy, v0, bx, by, cr, cs, ca, cp, cz, g):
    vx = v0 * ux + g * mz * bx
    vy = v0 * uy + g * mz * by
    tz = mx * by - my * bx
    wx = -cr * vy - ca * mz * by - cp * bx
    wy = cr * vx + ca * mz * bx - cp * by
    wz = cs * tz + ca * tz + cz
    oz = cs * tz
    return (wy * mz - wz * my, wz * mx - wx * mz, wx * my - wy * mx, -oz * uy, oz * ux, vx, vy)


@_jit
def _positions(m0, u0, v0, coef, g, b0, omega, h, steps_per_frame, n_frames, out):
    """Positions (K, n_frames, 2) [µm] from (0, 0) into ``out``; the field along +x at t = 0."""
    cr, cs, ca, cp, cz = coef[0], coef[1], coef[2], coef[3], coef[4]
    ch = math.cos(0.5 * h * omega)
    sh = math.sin(0.5 * h * omega)
    hh = 0.5 * h
    s = h / 6.0
    for i in range(m0.shape[0]):
        mx, my, mz = m0[i, 0], m0[i, 1], m0[i, 2]
        ux, uy = u0[i, 0], u0[i, 1]
        mnorm = math.sqrt(mx * mx + my * my + mz * mz)
        cw, sw = 1.0, 0.0
        x, y = 0.0, 0.0
        out[i, 0, 0] = 0.0
        out[i, 0, 1] = 0.0
        for k in range(1, n_frames):
            for _ in range(steps_per_frame):
                cm = cw * ch - sw * sh
                sm = sw * ch + cw * sh
                ce = cm * ch - sm * sh
                se = sm * ch + cm * sh
                k1 = _rhs(mx, my, mz, ux, uy, v0[i], b0 * cw, -b0 * sw, cr, cs, ca, cp, cz, g)
                k2 = _rhs(
                    mx + hh * k1[0],
                    my + hh * k1[1],
                    mz + hh * k1[2],
                    ux + hh * k1[3],
                    uy + hh * k1[4],
                    v0[i],
                    b0 * cm,
                    -b0 * sm,
                    cr,
                    cs,
                    ca,
                    cp,
                    cz,
                    g,
                )
                k3 = _rhs(
                    mx + hh * k2[0],
                    my + hh * k2[1],
                    mz + hh * k2[2],
                    ux + hh * k2[3],
                    uy + hh * k2[4],
                    v0[i],
                    b0 * cm,
                    -b0 * sm,
                    cr,
                    cs,
                    ca,
                    cp,
                    cz,
                    g,
                )
                k4 = _rhs(
                    mx + h * k3[0],
                    my + h * k3[1],
                    mz + h * k3[2],
                    ux + h * k3[3],
                    uy + h * k3[4],
                    v0[i],
                    b0 * ce,
                    -b0 * se,
                    cr,
                    cs,
                    ca,
                    cp,
                    cz,
                    g,
                )
                nx = mx + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
                ny = my + s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
                nz = mz + s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
                qx = ux + s * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
                qy = uy + s * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
                x += s * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
                y += s * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6])
                norm = math.sqrt(nx * nx + ny * ny + nz * nz)
                fm = mnorm / norm if norm > 0.0 else 1.0
                fu = 1.0 / math.sqrt(qx * qx + qy * qy)
                mx, my, mz = nx * fm, ny * fm, nz * fm
                ux, uy = qx * fu, qy * fu
                cw, sw = ce, se
            out[i, k, 0] = x
            out[i, k, 1] = y


def rotation_bound(
    m_norm: FloatArray, v0: FloatArray, coef: FloatArray, g: float, field_mT: float
) -> FloatArray:
    """Upper bound of |w| [rad/s] of each candidate over its whole motion, shape (K,): ‖m‖ and
    |B| are conserved and |v| <= v0 + |g| ‖m‖ B0."""
    c = np.abs(np.asarray(coef, dtype=np.float64))
    speed = v0 + abs(g) * m_norm * field_mT
    return c[0] * speed + (c[1] + c[2]) * m_norm * field_mT + c[3] * field_mT + c[4]


def law_step(frame_interval_s: float, max_dt_s: float, bound_rad_s: float) -> float:
    """The largest step [s] <= ``max_dt_s`` that divides the frame interval and keeps the
    rotation per step within :data:`MAX_ROTATION` at the rotation bound ``bound_rad_s``."""
    largest = min(max_dt_s, MAX_ROTATION / bound_rad_s) if bound_rad_s > 0 else max_dt_s
    return frame_interval_s / math.ceil(frame_interval_s / largest - 1e-9)


def law_positions(
    m0_pAm2: FloatArray,
    v_e_um_s: FloatArray,
    coef: FloatArray,
    g: float,
    *,
    frequency_hz: float,
    field_mT: float,
    dt_s: float,
    frame_interval_s: float,
    n_frames: int,
) -> FloatArray:
    """Positions of candidates under the law with coefficients ``coef``, field along +x at t = 0.

    Parameters
    ----------
    m0_pAm2 : ndarray, shape (K, 3) — initial moments [pA m²]
    v_e_um_s : ndarray, shape (K, 2) — initial electric velocities v0 u(0) [µm/s]
    coef : ndarray, shape (5,) — coefficients in the order of :data:`TERMS` (units there)
    g : float — magnetic drift coefficient a μ̃_t [µm/(s pA m² mT)]
    frequency_hz, field_mT : float — the clockwise field B0 (cos ωt, −sin ωt)
    dt_s : float — RK4 step [s], dividing ``frame_interval_s``
    frame_interval_s : float — interval of the positions [s]
    n_frames : int — positions t = 0, Δt, …

    Returns
    -------
    ndarray, shape (K, n_frames, 2)
        Positions [µm] from (0, 0); non-finite for a candidate whose values are not finite.
    """
    m0 = np.ascontiguousarray(np.atleast_2d(m0_pAm2), dtype=np.float64)
    v_e = np.atleast_2d(np.asarray(v_e_um_s, dtype=np.float64))
    speed = np.hypot(v_e[:, 0], v_e[:, 1])
    moving = speed > 0
    u0 = np.zeros((len(m0), 2))
    u0[:, 0] = 1.0
    u0[moving] = v_e[moving] / speed[moving, None]
    v0 = np.where(moving, speed, 1e-9)
    steps = round(frame_interval_s / dt_s)
    out = np.empty((len(m0), n_frames, 2))
    _positions(
        m0,
        np.ascontiguousarray(u0),
        v0,
        np.ascontiguousarray(coef, dtype=np.float64),
        float(g),
        float(field_mT),
        2.0 * math.pi * frequency_hz,
        float(dt_s),
        steps,
        int(n_frames),
        out,
    )
    return out
