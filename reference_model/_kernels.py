"""Numba kernels of the two integration schemes (SI units, one chunk of rollers per call).

State of a roller: the moment m (3,), the unit direction u (2,) of the electric velocity
v_e = v0 u, and the phase of the clockwise field B(t) = B0 (cos ωt, -sin ωt), which the kernels
carry as (cos ωt, sin ωt) and advance by an exact rotation per (half) step, so that rollers of
any frequency can share a chunk and the roller loop stays free of calls (and so vectorizes).
Rotate–project needs cos and sin of |Ω| dt, which stays small: Taylor polynomials, exact to
rounding there, keep that loop call-free too.

Continuous ODE (docs/model.md):
    v = v0 u + g m_z (B_x, B_y),  Ω = (-c v_y, c v_x, μ_⊥ (m_x B_y - m_y B_x)),
    dm/dt = Ω × m,  du/dt = Ω_z (-u_y, u_x).

The mean turning angle is accumulated without a call per sample: the sum of wrapped angle
increments equals angle(v_N) - angle(v_0) + 2π W, where the winding count W changes by ±1 when
the short arc between consecutive samples crosses the branch cut of atan2 (the negative x axis).
All kernels use the same floating-point operations per roller, without fast-math contraction,
so a roller's result does not depend on the chunk it is in or on SIMD lanes.

The same pass streams the trajectory's shape features (docs/modes.md): per label sample, the
changes of sign of the curvature (the sign of the cross product of consecutive velocities,
outside a dead band), the local minima of the speed that it rises from again by at least an
amplitude and those of them below a stop speed, turns of more than 90° between samples, and
the displacement and path over the whole field periods. Columns of the
feature rows: :data:`FEATURE_COLUMNS`.

Trajectory rows hold, per sample: x, y, v_x, v_y, m_x, m_y, m_z, B_x, B_y, dB_x/dt, dB_y/dt.
"""

from __future__ import annotations

import math

import llvmlite.binding as _llvm
import numba as nb
import numpy as np

# LLVM cannot tell Numba's arrays apart, so it vectorizes a loop only behind run-time checks
# that its arrays do not overlap, and gives up beyond a few of them (8 by default). The sample
# loop updates some twenty arrays: allow the checks it needs (one pass before the loop, not
# per element). Without this the sample loop does not vectorize.
for _option in ("-runtime-memory-check-threshold=2048", "-vectorize-memory-check-threshold=2048"):
    _llvm.set_option("", _option)

_jit = nb.njit(nogil=True, cache=True, error_model="numpy")
# Helpers are inlined at Numba-IR level: LLVM would leave the large RK4 step as a call, which
# stops the roller loop from vectorizing.
_inline = nb.njit(nogil=True, cache=True, error_model="numpy", inline="always")

N_TRAJECTORY_COLUMNS = 11

#: Columns of the streamed feature rows (SI): displacement over the whole field periods x, y
#: [m], path over them [m], changes of sign of the curvature, speed minima, stops, turns of
#: more than 90° between consecutive samples.
FEATURE_COLUMNS = (
    "drift_x_m",
    "drift_y_m",
    "path_whole_m",
    "turn_reversals",
    "speed_minima",
    "stops",
    "sharp_turns",
)
N_FEATURES = len(FEATURE_COLUMNS)


@_inline
def _minima(s, ext, d, s0, amp):
    """One step of a detector of the minima of ``s`` with hysteresis ``amp``.

    ``d`` is +1 while rising (``ext`` the largest value since the last minimum), -1 while
    falling (``ext`` the smallest since the last maximum), 0 before the first move by ``amp``
    (``ext`` the smallest so far; ``s0`` the first value). A minimum is confirmed when ``s``
    has risen by ``amp`` above the smallest value of a fall. Returns (ext, d, minimum, low):
    ``minimum`` 1.0 when one is confirmed, ``low`` its value. Selects only, no branches (the
    sample loop vectorizes).
    """
    rising = d > 0.0
    hi = s if s > ext else ext
    lo = s if s < ext else ext
    ext = hi if rising else lo
    down = rising & (ext - s >= amp)
    up = (not rising) & (s - ext >= amp)
    minimum = 1.0 if up & (d < 0.0) else 0.0
    low = ext
    fall = down | ((d == 0.0) & (s0 - ext >= amp) & (not up))
    d = 1.0 if up else (-1.0 if fall else d)
    ext = s if down | up else ext
    return ext, d, minimum, low


@_inline
def _feature_step(
    pvx,
    pvy,
    ps,
    vx,
    vy,
    s,
    w,
    s0,
    tsign,
    nrev,
    sext,
    sdir,
    nmin,
    nstop,
    nsharp,
    sx,
    sy,
    path,
    bend,
    speed_amp,
    stop_speed,
):
    """The shape features after one more velocity sample (v, speed s; the previous one pv,
    ps; ``s0`` the first speed); ``w`` is 1 inside the whole field periods, else 0.

    The sign of the curvature is that of the cross product pv × v once the turn between the
    samples exceeds ``bend`` (|sin| of the turn, a dead band); a reversal is a change of that
    sign. Returns the new state in the order of the arguments from ``tsign``.
    """
    cross = pvx * vy - pvy * vx
    band = bend * ps * s
    up = cross > band
    dn = cross < -band
    nrev += 1.0 if (up & (tsign < 0.0)) | (dn & (tsign > 0.0)) else 0.0
    tsign = 1.0 if up else (-1.0 if dn else tsign)
    nsharp += 1.0 if pvx * vx + pvy * vy < 0.0 else 0.0
    sext, sdir, minimum, low = _minima(s, sext, sdir, s0, speed_amp)
    nmin += minimum
    nstop += minimum if low < stop_speed else 0.0
    sx += w * 0.5 * (pvx + vx)
    sy += w * 0.5 * (pvy + vy)
    path += w * 0.5 * (ps + s)
    return tsign, nrev, sext, sdir, nmin, nstop, nsharp, sx, sy, path


@_jit
def series_features(vx, vy, n_whole, interval, bend, speed_amp, stop_speed, out):
    """The streamed shape features of one sampled velocity series, as the kernels compute
    them for a simulated roller.

    Parameters
    ----------
    vx, vy : (S,) velocity samples [m/s] (or any unit, with the speeds below in it);
    n_whole : sample intervals inside the whole field periods (1..S-1);
    interval : sample interval [s];  bend : dead band of the curvature's sign, |sin| of the
    turn between samples;  speed_amp, stop_speed : speed-minimum amplitude and stop speed;
    out : (N_FEATURES,) output, :data:`FEATURE_COLUMNS`.
    """
    pvx, pvy = vx[0], vy[0]
    ps = math.sqrt(pvx * pvx + pvy * pvy)
    s0 = ps
    st = (0.0, 0.0, ps, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    for k in range(1, vx.shape[0]):
        s = math.sqrt(vx[k] * vx[k] + vy[k] * vy[k])
        w = 1.0 if k <= n_whole else 0.0
        st = _feature_step(
            pvx,
            pvy,
            ps,
            vx[k],
            vy[k],
            s,
            w,
            s0,
            st[0],
            st[1],
            st[2],
            st[3],
            st[4],
            st[5],
            st[6],
            st[7],
            st[8],
            st[9],
            bend,
            speed_amp,
            stop_speed,
        )
        pvx, pvy, ps = vx[k], vy[k], s
    _store_features(
        out, st[7] * interval, st[8] * interval, st[9] * interval, st[1], st[4], st[5], st[6]
    )


@_inline
def _store_features(out, sx, sy, path, nrev, nmin, nstop, nsharp):
    out[0] = sx
    out[1] = sy
    out[2] = path
    out[3] = nrev
    out[4] = nmin
    out[5] = nstop
    out[6] = nsharp


@_inline
def _rhs(mx, my, mz, ux, uy, v0, bx, by, c, g, mu_perp):
    vx = v0 * ux + g * mz * bx
    vy = v0 * uy + g * mz * by
    wx = -c * vy
    wy = c * vx
    wz = mu_perp * (mx * by - my * bx)
    return (wy * mz - wz * my, wz * mx - wx * mz, wx * my - wy * mx, -wz * uy, wz * ux, vx, vy)


@_inline
def _rk4_step(mx, my, mz, ux, uy, v0, b0, cw, sw, ch, sh, h, c, g, mu_perp, mnorm):
    """One RK4 step of size h from phase (cw, sw); returns the new state, phase and Δr."""
    cm = cw * ch - sw * sh  # field phase at t + h/2
    sm = sw * ch + cw * sh
    ce = cm * ch - sm * sh  # and at t + h
    se = sm * ch + cm * sh
    hh = 0.5 * h
    k1 = _rhs(mx, my, mz, ux, uy, v0, b0 * cw, -b0 * sw, c, g, mu_perp)
    k2 = _rhs(
        mx + hh * k1[0],
        my + hh * k1[1],
        mz + hh * k1[2],
        ux + hh * k1[3],
        uy + hh * k1[4],
        v0,
        b0 * cm,
        -b0 * sm,
        c,
        g,
        mu_perp,
    )
    k3 = _rhs(
        mx + hh * k2[0],
        my + hh * k2[1],
        mz + hh * k2[2],
        ux + hh * k2[3],
        uy + hh * k2[4],
        v0,
        b0 * cm,
        -b0 * sm,
        c,
        g,
        mu_perp,
    )
    k4 = _rhs(
        mx + h * k3[0],
        my + h * k3[1],
        mz + h * k3[2],
        ux + h * k3[3],
        uy + h * k3[4],
        v0,
        b0 * ce,
        -b0 * se,
        c,
        g,
        mu_perp,
    )
    s = h / 6.0
    nx = mx + s * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
    ny = my + s * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
    nz = mz + s * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
    qx = ux + s * (k1[3] + 2.0 * k2[3] + 2.0 * k3[3] + k4[3])
    qy = uy + s * (k1[4] + 2.0 * k2[4] + 2.0 * k3[4] + k4[4])
    dx = s * (k1[5] + 2.0 * k2[5] + 2.0 * k3[5] + k4[5])
    dy = s * (k1[6] + 2.0 * k2[6] + 2.0 * k3[6] + k4[6])
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    fm = mnorm / norm if norm > 0.0 else 1.0  # keeps ‖m‖; m = 0 stays 0
    fu = 1.0 / math.sqrt(qx * qx + qy * qy)
    return nx * fm, ny * fm, nz * fm, qx * fu, qy * fu, ce, se, dx, dy


@_inline
def _winding(pvx, pvy, vx, vy):
    """±1 when the short arc from the previous to this velocity crosses the negative x axis."""
    cross = pvx * vy - pvy * vx
    plus = (pvy >= 0.0) & (vy < 0.0) & (cross > 0.0)
    minus = (pvy < 0.0) & (vy >= 0.0) & (cross < 0.0)
    return (1.0 if plus else 0.0) - (1.0 if minus else 0.0)


@_jit
def _finish_labels(theta0, vx, vy, wind, n_samples, speed_sum, theta_out, speed_out, i):
    total = math.atan2(vy, vx) - theta0 + 2.0 * math.pi * wind
    theta_out[i] = math.degrees(total / (n_samples - 1))
    speed_out[i] = speed_sum / n_samples


@_inline
def _step(paper, mx, my, mz, ux, uy, v0, b0, cw, sw, ca, sa, h, c, g, mu_perp, mnorm):
    if paper:
        return _paper_step(mx, my, mz, ux, uy, v0, b0, cw, sw, ca, sa, h, c, g, mu_perp)
    return _rk4_step(mx, my, mz, ux, uy, v0, b0, cw, sw, ca, sa, h, c, g, mu_perp, mnorm)


@_jit
def labels(
    paper,
    m0,
    u0,
    v0,
    field,
    ca,
    sa,
    h,
    steps_per_sample,
    n_samples,
    c,
    g,
    mu_perp,
    theta_out,
    speed_out,
    n_whole,
    interval,
    bend,
    speed_amp,
    stop_speed,
    feat_out,
):
    """Label statistics of a chunk; the roller loop is call-free and vectorizes.

    Parameters
    ----------
    paper : bool
        Rotate–project (True) or RK4 (False).
    m0 : (n, 3) initial moments [A m²];  u0 : (n, 2) unit direction of v_e;
    v0, field : (n,) speed [m/s] and B0 [T];
    ca, sa : (n,) cos and sin of the field's rotation per half step (RK4) or step (paper);
    h : time step [s];  steps_per_sample, n_samples : label sampling;
    c [1/m], g [m/(s A m² T)], mu_perp [1/(N m s)] : model coefficients;
    theta_out, speed_out : (n,) outputs, mean turning angle [deg] and mean speed [m/s];
    n_whole : (n,) int, sample intervals inside the whole field periods;  interval : Δt_s [s];
    bend : (n,) the curvature's dead band of each roller, as in :func:`series_features`;
    speed_amp [m/s], stop_speed [m/s] : as in :func:`series_features`;
    feat_out : (n, N_FEATURES) output, :data:`FEATURE_COLUMNS`.
    """
    n = v0.shape[0]
    nu = np.uint64(n)  # unsigned index: no wraparound branch, so the loops vectorize
    mx = m0[:, 0].copy()
    my = m0[:, 1].copy()
    mz = m0[:, 2].copy()
    ux = u0[:, 0].copy()
    uy = u0[:, 1].copy()
    mnorm = np.sqrt(mx * mx + my * my + mz * mz)
    cw = np.ones(n)
    sw = np.zeros(n)
    gb = g * field
    pvx = v0 * ux + gb * mz
    pvy = v0 * uy
    theta0 = np.arctan2(pvy, pvx)
    speed = np.sqrt(pvx * pvx + pvy * pvy)
    wind = np.zeros(n)
    # The sample loop reads no argument array: LLVM knows the arrays allocated here apart, so
    # it vectorizes without run-time alias checks (an argument would need one per array).
    vs = v0.copy()
    whole = n_whole.astype(np.float64)
    band = bend.copy()
    ps = speed.copy()
    s0 = speed.copy()
    tsign = np.zeros(n)
    nrev = np.zeros(n)
    sext = speed.copy()
    sdir = np.zeros(n)
    nmin = np.zeros(n)
    nstop = np.zeros(n)
    nsharp = np.zeros(n)
    sx = np.zeros(n)
    sy = np.zeros(n)
    path = np.zeros(n)
    for k in range(1, n_samples):
        for _ in range(steps_per_sample - 1):
            for i in range(nu):
                r = _step(
                    paper,
                    mx[i],
                    my[i],
                    mz[i],
                    ux[i],
                    uy[i],
                    v0[i],
                    field[i],
                    cw[i],
                    sw[i],
                    ca[i],
                    sa[i],
                    h,
                    c,
                    g,
                    mu_perp,
                    mnorm[i],
                )
                mx[i] = r[0]
                my[i] = r[1]
                mz[i] = r[2]
                ux[i] = r[3]
                uy[i] = r[4]
                cw[i] = r[5]
                sw[i] = r[6]
        for i in range(nu):  # the sample's last step, fused with the sample (one pass)
            r = _step(
                paper,
                mx[i],
                my[i],
                mz[i],
                ux[i],
                uy[i],
                vs[i],
                field[i],
                cw[i],
                sw[i],
                ca[i],
                sa[i],
                h,
                c,
                g,
                mu_perp,
                mnorm[i],
            )
            mx[i] = r[0]
            my[i] = r[1]
            mz[i] = r[2]
            ux[i] = r[3]
            uy[i] = r[4]
            cw[i] = r[5]
            sw[i] = r[6]
            vx = vs[i] * r[3] + gb[i] * r[2] * r[5]
            vy = vs[i] * r[4] - gb[i] * r[2] * r[6]
            wind[i] += _winding(pvx[i], pvy[i], vx, vy)
            sp = math.sqrt(vx * vx + vy * vy)
            speed[i] += sp
            w = 1.0 if k <= whole[i] else 0.0
            r = _feature_step(
                pvx[i],
                pvy[i],
                ps[i],
                vx,
                vy,
                sp,
                w,
                s0[i],
                tsign[i],
                nrev[i],
                sext[i],
                sdir[i],
                nmin[i],
                nstop[i],
                nsharp[i],
                sx[i],
                sy[i],
                path[i],
                band[i],
                speed_amp,
                stop_speed,
            )
            tsign[i] = r[0]
            nrev[i] = r[1]
            sext[i] = r[2]
            sdir[i] = r[3]
            nmin[i] = r[4]
            nstop[i] = r[5]
            nsharp[i] = r[6]
            sx[i] = r[7]
            sy[i] = r[8]
            path[i] = r[9]
            pvx[i] = vx
            pvy[i] = vy
            ps[i] = sp
    for i in range(n):
        _finish_labels(
            theta0[i], pvx[i], pvy[i], wind[i], n_samples, speed[i], theta_out, speed_out, i
        )
        _store_features(
            feat_out[i],
            sx[i] * interval,
            sy[i] * interval,
            path[i] * interval,
            nrev[i],
            nmin[i],
            nstop[i],
            nsharp[i],
        )


@_jit
def prealign(paper, m, field, cw0, sw0, ca, sa, h, n_steps, c, g, mu_perp):
    """Relax a chunk's moments in place under the field alone (no electric field, v_e = 0).

    The same steps as :func:`labels` with v0 = 0: Ω = (μ_r T_m,x, μ_r T_m,y, μ_⊥ T_m,z),
    dm/dt = Ω × m, from the field phase (cw0, sw0) = (cos ωt0, sin ωt0) at the start t0 = -T.

    Parameters
    ----------
    paper : bool
    m : (n, 3) moments [A m²], overwritten by the moments at the end;
    field : (n,) B0 [T];  cw0, sw0 : (n,) the field's phase at the start;
    ca, sa : (n,) cos and sin of its rotation per half step (RK4) or step (paper);
    h : step [s];  n_steps : steps;  c, g, mu_perp : as in :func:`labels`.
    """
    n = m.shape[0]
    nu = np.uint64(n)
    mx = m[:, 0].copy()
    my = m[:, 1].copy()
    mz = m[:, 2].copy()
    ux = np.ones(n)
    uy = np.zeros(n)
    mnorm = np.sqrt(mx * mx + my * my + mz * mz)
    cw = cw0.copy()
    sw = sw0.copy()
    for _ in range(n_steps):
        for i in range(nu):
            r = _step(
                paper,
                mx[i],
                my[i],
                mz[i],
                ux[i],
                uy[i],
                0.0,
                field[i],
                cw[i],
                sw[i],
                ca[i],
                sa[i],
                h,
                c,
                g,
                mu_perp,
                mnorm[i],
            )
            mx[i] = r[0]
            my[i] = r[1]
            mz[i] = r[2]
            ux[i] = r[3]
            uy[i] = r[4]
            cw[i] = r[5]
            sw[i] = r[6]
    for i in range(n):
        m[i, 0] = mx[i]
        m[i, 1] = my[i]
        m[i, 2] = mz[i]


@_inline
def _record(traj, i, k, x, y, vx, vy, mx, my, mz, b0, cw, sw, omega):
    row = traj[i, k]
    row[0] = x
    row[1] = y
    row[2] = vx
    row[3] = vy
    row[4] = mx
    row[5] = my
    row[6] = mz
    row[7] = b0 * cw
    row[8] = -b0 * sw
    row[9] = -b0 * omega * sw
    row[10] = -b0 * omega * cw


@_jit
def record(
    paper,
    m0,
    u0,
    v0,
    field,
    omega,
    ca,
    sa,
    h,
    steps_per_sample,
    n_samples,
    record_every,
    c,
    g,
    mu_perp,
    theta_out,
    speed_out,
    traj,
    n_whole,
    interval,
    bend,
    speed_amp,
    stop_speed,
    feat_out,
):
    """As :func:`labels`, one roller at a time, also writing trajectories.

    ``omega`` : (n,) angular frequency ω [rad/s], for dB/dt; ``record_every`` : steps per row;

    ``traj`` : (n, n_steps // record_every + 1, 11) output rows (module docstring), SI units;
    positions start at 0 (integrated with the RK4 weights of the velocity, or by r += v dt);
    ``n_whole`` … ``feat_out`` : the shape features, as in :func:`labels`.
    """
    n = v0.shape[0]
    n_steps = (n_samples - 1) * steps_per_sample
    for i in range(n):
        mx, my, mz = m0[i, 0], m0[i, 1], m0[i, 2]
        ux, uy = u0[i, 0], u0[i, 1]
        mnorm = math.sqrt(mx * mx + my * my + mz * mz)
        cw, sw = 1.0, 0.0
        gb = g * field[i]
        x, y = 0.0, 0.0
        pvx = v0[i] * ux + gb * mz
        pvy = v0[i] * uy
        theta0 = math.atan2(pvy, pvx)
        speed = math.sqrt(pvx * pvx + pvy * pvy)
        wind = 0.0
        ps = speed
        s0 = speed
        st = (0.0, 0.0, ps, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        _record(traj, i, 0, x, y, pvx, pvy, mx, my, mz, field[i], cw, sw, omega[i])
        for step in range(1, n_steps + 1):
            mx, my, mz, ux, uy, cw, sw, dx, dy = _step(
                paper,
                mx,
                my,
                mz,
                ux,
                uy,
                v0[i],
                field[i],
                cw,
                sw,
                ca[i],
                sa[i],
                h,
                c,
                g,
                mu_perp,
                mnorm,
            )
            x += dx
            y += dy
            vx = v0[i] * ux + gb * mz * cw
            vy = v0[i] * uy - gb * mz * sw
            if step % steps_per_sample == 0:
                wind += _winding(pvx, pvy, vx, vy)
                sp = math.sqrt(vx * vx + vy * vy)
                speed += sp
                w = 1.0 if step // steps_per_sample <= n_whole[i] else 0.0
                st = _feature_step(
                    pvx,
                    pvy,
                    ps,
                    vx,
                    vy,
                    sp,
                    w,
                    s0,
                    st[0],
                    st[1],
                    st[2],
                    st[3],
                    st[4],
                    st[5],
                    st[6],
                    st[7],
                    st[8],
                    st[9],
                    bend[i],
                    speed_amp,
                    stop_speed,
                )
                pvx, pvy, ps = vx, vy, sp
            if step % record_every == 0:
                _record(
                    traj,
                    i,
                    step // record_every,
                    x,
                    y,
                    vx,
                    vy,
                    mx,
                    my,
                    mz,
                    field[i],
                    cw,
                    sw,
                    omega[i],
                )
        _finish_labels(theta0, pvx, pvy, wind, n_samples, speed, theta_out, speed_out, i)
        _store_features(
            feat_out[i],
            st[7] * interval,
            st[8] * interval,
            st[9] * interval,
            st[1],
            st[4],
            st[5],
            st[6],
        )


@_inline
def _rotate(x, y, z, kx, ky, kz, cos_a, sin_a):
    """Rodrigues rotation of (x, y, z) about the unit axis k by the angle a."""
    dot = kx * x + ky * y + kz * z
    one_c = 1.0 - cos_a
    return (
        x * cos_a + (ky * z - kz * y) * sin_a + kx * dot * one_c,
        y * cos_a + (kz * x - kx * z) * sin_a + ky * dot * one_c,
        z * cos_a + (kx * y - ky * x) * sin_a + kz * dot * one_c,
    )


@_inline
def _sincos_small(a):
    """cos a and sin a by Taylor polynomials: exact to rounding for |a| <= 0.5 (no libm call)."""
    a2 = a * a
    cos_a = 1.0 - a2 / 2.0 * (
        1.0
        - a2
        / 12.0
        * (
            1.0
            - a2
            / 30.0
            * (
                1.0
                - a2
                / 56.0
                * (1.0 - a2 / 90.0 * (1.0 - a2 / 132.0 * (1.0 - a2 / 182.0 * (1.0 - a2 / 240.0))))
            )
        )
    )
    sin_a = a * (
        1.0
        - a2
        / 6.0
        * (
            1.0
            - a2
            / 20.0
            * (
                1.0
                - a2
                / 42.0
                * (
                    1.0
                    - a2
                    / 72.0
                    * (
                        1.0
                        - a2 / 110.0 * (1.0 - a2 / 156.0 * (1.0 - a2 / 210.0 * (1.0 - a2 / 272.0)))
                    )
                )
            )
        )
    )
    return cos_a, sin_a


@_inline
def _paper_step(mx, my, mz, ux, uy, v0, b0, cw, sw, cs, ss, dt, c, g, mu_perp):
    """The paper's rotate–project update (Appendix B) from phase (cw, sw); returns as _rk4_step.

    Ω and v from the state at t; r += v dt; m and the polarization direction rotate about
    Ω/|Ω| by |Ω| dt; the polarization is projected in-plane and renormalized.
    """
    bx = b0 * cw
    by = -b0 * sw
    vx = v0 * ux + g * mz * bx
    vy = v0 * uy + g * mz * by
    wx = -c * vy
    wy = c * vx
    wz = mu_perp * (mx * by - my * bx)
    w = math.sqrt(wx * wx + wy * wy + wz * wz)
    inv = 1.0 / w if w > 0.0 else 0.0  # Ω = 0: k = 0 and a = 0, the identity
    kx, ky, kz = wx * inv, wy * inv, wz * inv
    cos_a, sin_a = _sincos_small(w * dt)
    nx, ny, nz = _rotate(mx, my, mz, kx, ky, kz, cos_a, sin_a)
    px, py, _ = _rotate(ux, uy, 0.0, kx, ky, kz, cos_a, sin_a)
    fu = 1.0 / math.sqrt(px * px + py * py)
    return nx, ny, nz, px * fu, py * fu, cw * cs - sw * ss, sw * cs + cw * ss, vx * dt, vy * dt


def rotation_per_step(v0, field, m0, c, g, mu, dt):
    """Upper bound of |Ω| dt of each roller over its whole motion [rad], shape (n,) (NumPy).

    |Ω| <= c |v| + μ⊥ |m| B0 with |v| <= v0 + g |m| B0; the moment keeps its norm and the
    field its magnitude, so the bound holds at every step. Overflow gives ``inf``.
    """
    with np.errstate(over="ignore", invalid="ignore"):
        mnorm = np.sqrt((m0 * m0).sum(axis=1))
        speed = v0 + g * mnorm * field
        return (c * speed + mu * mnorm * field) * dt
