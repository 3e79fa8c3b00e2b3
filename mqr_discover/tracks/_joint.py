"""The shared unknowns of tracked rollers fitted jointly with every particle's initial state.

The model has an exact symmetry: (m0, μ_r, μ_⊥, μ̃_t) → (m0/k, k μ_r, k μ_⊥, k μ̃_t) leaves every
trajectory unchanged (c = μ_r/(a μ̃_t), g m_z = a μ̃_t m_z and μ_⊥ m × B are invariant), so tracks
determine μ_⊥/μ_r and μ̃_t/μ_r and not the scale, which a convention fixes (μ_r held).

The shared unknowns are ``q = (ln μ_⊥/μ_r, ln μ̃_t/μ_r, δφ_1, …, δφ_G)``: the two log ratios and,
per recording (group), a correction δφ [deg] to the field phase its particles were analysed
with (a recording's phase is common to its particles; a fitted one carries the error of the
mobilities it was fitted with). Each particle has five state coordinates. A particle's residuals
depend on its own state and on q only, so a Levenberg–Marquardt step solves the per-particle
5 × 5 blocks and a Schur complement for the free shared unknowns (as in bundle adjustment). The
residuals are weighted by each particle's noise, so the cost is a χ²; only the ``inliers``
inform q, the other particles' states follow it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from reference_model import RollerParameters

from ._infer import MOMENT_BOUND_PAM2, SCALE, bounds
from ._model import Drive, fit_step, positions

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: The free ratios, in the order of q.
RATIO_NAMES = ("mu_perp/mu_r", "mu_t/mu_r")
#: Shared unknowns that are ratios (the first of q); the others are phase corrections [deg].
N_RATIOS = 2
#: Step of the forward differences in a log ratio, and in a phase correction [deg].
Q_STEP = 1e-5
PHASE_STEP_DEG = 1e-4
#: Bounds of each ratio while fitting.
RATIO_BOUNDS = (1.0 / 64.0, 64.0)
#: Coordinates of a particle's state, and its start position profiled out with it.
STATE_DIM = 5
PROFILED_DIM = 2


@dataclass(eq=False)
class JointParticle:
    """One particle of the joint fit.

    Attributes
    ----------
    key : tuple — (recording index, particle id)
    data : ndarray (n, 2) — measured positions in the fitting window [µm]
    index : ndarray (n,) — their frames from the first
    span : int — frames of the window (gaps included)
    noise_um : float
    phase_deg : float — field phase at the first frame the particle was analysed with [deg]
        (the recording's correction δφ is added to it)
    theta : ndarray (5,) — state in the track's frame (updated by the fit)
    v_bound_um_s : float — bound of v_e's components [µm/s]
    """

    key: tuple[int, int]
    data: FloatArray
    index: IntArray
    span: int
    noise_um: float
    phase_deg: float
    theta: FloatArray
    v_bound_um_s: float

    def window(self, span: int) -> JointParticle:
        """The same particle over its first ``span`` frames (its state shared, not copied)."""
        keep = self.index < span
        return JointParticle(
            self.key,
            self.data[keep],
            self.index[keep],
            min(span, self.span),
            self.noise_um,
            self.phase_deg,
            self.theta,
            self.v_bound_um_s,
        )

    @property
    def n_residuals(self) -> int:
        """Residuals of the particle (two per position)."""
        return int(self.data.size)


@dataclass(eq=False)
class Group:
    """Particles recorded with one field, frame interval and phase."""

    drive: Drive
    particles: list[JointParticle] = field(default_factory=list)


def window_fractions(window_fraction: float, n_windows: int) -> list[float]:
    """Fractions of the fitting window of the continuation windows: ``n_windows``, doubling up
    to ``window_fraction`` (short windows have wide basins)."""
    return [window_fraction * 2.0 ** -(n_windows - 1 - k) for k in range(n_windows)]


def ratio_params(base: RollerParameters, q: FloatArray) -> RollerParameters:
    """``base`` with μ_⊥ = e^q0 μ_r and μ̃_t = e^q1 μ_r (μ_r held)."""
    return base.replace(
        mu_perp=base.mu_r * float(np.exp(q[0])), mu_t=base.mu_r * float(np.exp(q[1]))
    )


def shared_start(base: RollerParameters, n_groups: int) -> FloatArray:
    """q at ``base``'s ratios with no phase correction."""
    return np.concatenate(
        (np.log([base.mu_perp / base.mu_r, base.mu_t / base.mu_r]), np.zeros(n_groups))
    )


def _weighted(p: JointParticle, model: FloatArray) -> FloatArray:
    """Residuals (K, 2n) of model positions (K, span, 2), start profiled out, over the noise."""
    with np.errstate(invalid="ignore", over="ignore"):  # a candidate that diverged: inf
        diff = p.data[None] - model[:, p.index]
        diff -= diff.mean(axis=1, keepdims=True)
        out = diff.reshape(diff.shape[0], -1) / p.noise_um
    out[~np.isfinite(out).all(axis=1)] = np.inf
    return out


def group_step(group: Group, params: RollerParameters) -> float:
    """One integration step [s] for every candidate of a group inside its bounds, at these
    parameters: the fit's differences in the states and the ratios never mix two steps."""
    v_bound = max(p.v_bound_um_s for p in group.particles)
    return fit_step(group.drive, params, MOMENT_BOUND_PAM2, v_bound)


def margin_steps(groups: list[Group], base: RollerParameters, q: FloatArray) -> list[float]:
    """Per group, a step a little below the stable one at ratios ``q`` (mobilities 20 % up), so
    that nearby ratios share it."""
    p = ratio_params(base, q)
    margin = p.replace(mu_perp=p.mu_perp * 1.2, mu_r=p.mu_r * 1.2)
    return [group_step(g, margin) for g in groups]


def _simulate(
    group: Group, thetas: FloatArray, phases: FloatArray, params: RollerParameters, dt_s: float
) -> FloatArray:
    span = max(p.span for p in group.particles)
    try:
        with np.errstate(all="ignore"):
            return positions(thetas, span, group.drive, phases, params, dt_s)
    except ValueError:  # a candidate the simulator refuses: evaluate one at a time
        out = np.full((len(thetas), span, 2), np.inf)
        for i in range(len(thetas)):
            try:
                with np.errstate(all="ignore"):
                    out[i] = positions(
                        thetas[i : i + 1], span, group.drive, phases[i : i + 1], params, dt_s
                    )[0]
            except ValueError:
                continue
        return out


def _phases(group: Group, q: FloatArray, g: int) -> FloatArray:
    return np.array([p.phase_deg for p in group.particles]) + float(q[N_RATIOS + g])


@dataclass(frozen=True, eq=False)
class Linearised:
    """Residuals and Jacobians of every particle at one point.

    Attributes
    ----------
    r : list of ndarray (2n,) — weighted residuals
    a : list of ndarray (2n, 5) — their derivatives in the particle's state
    b : list of ndarray (2n, len(free)) — in the free shared unknowns
    """

    r: list[FloatArray]
    a: list[FloatArray]
    b: list[FloatArray]


def residuals(
    groups: list[Group], base: RollerParameters, q: FloatArray, steps: list[float] | None = None
) -> list[FloatArray]:
    """Weighted residuals of every particle (group order, then particle order), at one step
    per group (``steps``, default :func:`group_step` at these ratios)."""
    params = ratio_params(base, q)
    steps = steps or [group_step(g, params) for g in groups]
    out: list[FloatArray] = []
    for gi, (g, dt_s) in enumerate(zip(groups, steps, strict=True)):
        thetas = np.array([p.theta for p in g.particles])
        model = _simulate(g, thetas, _phases(g, q, gi), params, dt_s)
        out.extend(_weighted(p, model[i : i + 1])[0] for i, p in enumerate(g.particles))
    return out


def linearise(
    groups: list[Group],
    base: RollerParameters,
    q: FloatArray,
    free: tuple[int, ...],
    steps: list[float],
) -> Linearised:
    """Residuals and forward-difference Jacobians in the states and the free shared unknowns,
    at one integration step per group."""
    params = ratio_params(base, q)
    rs, as_, bs = [], [], []
    for gi, (g, dt_s) in enumerate(zip(groups, steps, strict=True)):
        k = len(g.particles)
        thetas = np.array([p.theta for p in g.particles])
        phases = _phases(g, q, gi)
        h = 1e-6 * np.maximum(np.abs(thetas), SCALE[:STATE_DIM])
        batch = np.concatenate(
            [thetas[:, None, :], thetas[:, None, :] + h[:, :, None] * np.eye(STATE_DIM)[None]],
            axis=1,
        )
        model = _simulate(g, batch.reshape(-1, STATE_DIM), np.repeat(phases, 6), params, dt_s)
        model = model.reshape(k, 6, -1, 2)
        shifted: list[tuple[FloatArray | None, float]] = []
        for j in free:
            if j < N_RATIOS:
                dq = np.array(q, dtype=np.float64)
                dq[j] += Q_STEP
                shifted.append((_simulate(g, thetas, phases, ratio_params(base, dq), dt_s), Q_STEP))
            elif j == N_RATIOS + gi:
                shifted.append(
                    (_simulate(g, thetas, phases + PHASE_STEP_DEG, params, dt_s), PHASE_STEP_DEG)
                )
            else:  # another recording's phase
                shifted.append((None, 1.0))
        for i, p in enumerate(g.particles):
            r6 = _weighted(p, model[i])
            r0 = r6[0]
            rs.append(r0)
            as_.append(((r6[1:] - r0) / h[i][:, None]).T)
            cols = [
                np.zeros_like(r0) if s is None else (_weighted(p, s[i : i + 1])[0] - r0) / d
                for s, d in shifted
            ]
            bs.append(np.column_stack(cols) if cols else np.zeros((len(r0), 0)))
    return Linearised(rs, as_, bs)


def particles_of(groups: list[Group]) -> list[JointParticle]:
    """Every particle, in group order."""
    return [p for g in groups for p in g.particles]


def chi2_per_particle(
    groups: list[Group], base: RollerParameters, q: FloatArray, steps: list[float] | None = None
) -> FloatArray:
    """χ² of each particle."""
    return np.array([float(np.sum(r * r)) for r in residuals(groups, base, q, steps)])


@dataclass(frozen=True, eq=False)
class Blocks:
    """Per particle, the normal equations' blocks at one point, damped by λ (Levenberg–
    Marquardt: λ times each block's diagonal added to it; λ = 0 is Gauss–Newton).

    Attributes
    ----------
    h : list of ndarray (5, 5) or None — AᵀA, damped (None where the residuals or their
        derivatives are not finite: such a particle neither moves nor informs)
    g : list of ndarray (5,) or None — Aᵀr
    c : list of ndarray (5, nf) or None — AᵀB
    s : ndarray (K, nf, nf) — each particle's Schur term BᵀB (damped) − Cᵀ H⁻¹ C
    t : ndarray (K, nf) — each particle's reduced gradient Bᵀr − Cᵀ H⁻¹ Aᵀr
    """

    h: list[FloatArray | None]
    g: list[FloatArray | None]
    c: list[FloatArray | None]
    s: FloatArray
    t: FloatArray


def blocks(lin: Linearised, lam: float = 0.0) -> Blocks:
    """The per-particle Schur terms of a linearisation, damped by ``lam``: summed over a set
    of particles (or weighted, for a bootstrap) they give that set's normal equations in the
    shared unknowns."""
    nf = lin.b[0].shape[1] if lin.b else 0
    hs: list[FloatArray | None] = []
    gs: list[FloatArray | None] = []
    cs: list[FloatArray | None] = []
    s = np.zeros((len(lin.r), nf, nf))
    t = np.zeros((len(lin.r), nf))
    for i, (a, b, r) in enumerate(zip(lin.a, lin.b, lin.r, strict=True)):
        if not (np.all(np.isfinite(a)) and np.all(np.isfinite(r)) and np.all(np.isfinite(b))):
            hs.append(None)
            gs.append(None)
            cs.append(None)
            continue
        h = a.T @ a
        h = h + lam * np.diag(np.diag(h)) + 1e-12 * np.eye(STATE_DIM)
        g = a.T @ r
        c = a.T @ b
        hinv_c = np.linalg.solve(h, c)
        bb = b.T @ b
        s[i] = bb + lam * np.diag(np.diag(bb)) - c.T @ hinv_c
        t[i] = b.T @ r - hinv_c.T @ g
        hs.append(h)
        gs.append(g)
        cs.append(c)
    return Blocks(hs, gs, cs, s, t)


def damped_step(
    lin: Linearised, lam: float, informs: BoolArray | None = None
) -> tuple[FloatArray, list[FloatArray | None]]:
    """One Levenberg–Marquardt step of the free shared unknowns and of every state.

    Parameters
    ----------
    lin : Linearised
        The residuals and Jacobians at the current point.
    lam : float
        The damping λ.
    informs : ndarray of bool (K,), optional
        The particles whose Schur terms set the shared step (default: all); every particle's
        state then follows it.

    Returns
    -------
    dq : ndarray (nf,) — the step of the free shared unknowns (to be added)
    dtheta : list of ndarray (5,) or None — per particle, the step of its state (to be
        subtracted; None where its residuals are not finite)
    """
    bl = blocks(lin, lam)
    nf = bl.s.shape[1]
    use = slice(None) if informs is None else np.asarray(informs, dtype=bool)
    s, t = bl.s[use].sum(axis=0), bl.t[use].sum(axis=0)
    dq = np.zeros(nf)
    if nf:
        dq = -np.linalg.solve(s + 1e-12 * max(1.0, float(np.trace(s))) * np.eye(nf), t)
    dtheta: list[FloatArray | None] = [
        None
        if h is None or g is None or c is None
        else np.asarray(np.linalg.solve(h, g + c @ dq), dtype=np.float64)
        for h, g, c in zip(bl.h, bl.g, bl.c, strict=True)
    ]
    return dq, dtheta


def _keep_better_states(
    groups: list[Group],
    base: RollerParameters,
    q: FloatArray,
    steps: list[float],
    old: list[FloatArray],
    trial_chi: FloatArray,
    which: BoolArray,
) -> FloatArray:
    """At the trial shared unknowns ``q``, the old state of each particle in ``which`` where it
    fits better than the stepped one (set on the particle); returns every particle's χ² with
    the states kept.

    The step is one for all particles, but a particle whose linearisation fails (a chaotic
    track) can be thrown out of its basin by its own part of it: accepted on the sum, such a
    step would trade that particle for the others; rejected, it would hold the others back."""
    chi = np.array(trial_chi, dtype=np.float64)
    params = ratio_params(base, q)
    start = 0
    for gi, (g, dt_s) in enumerate(zip(groups, steps, strict=True)):
        local = [i for i in range(len(g.particles)) if which[start + i]]
        if local:
            members = [g.particles[i] for i in local]
            thetas = np.array([old[start + i] for i in local])
            model = _simulate(
                Group(g.drive, members), thetas, _phases(g, q, gi)[local], params, dt_s
            )
            for row, (i, p) in enumerate(zip(local, members, strict=True)):
                r = _weighted(p, model[row : row + 1])[0]
                c = float(np.sum(r * r))
                if c < chi[start + i]:
                    chi[start + i] = c
                    p.theta = old[start + i].copy()
        start += len(g.particles)
    return chi


def lm(
    groups: list[Group],
    base: RollerParameters,
    q: FloatArray,
    free: tuple[int, ...],
    inliers: BoolArray,
    *,
    max_iter: int = 40,
    tol: float = 1e-3,
    deadline: Callable[[], bool] | None = None,
    steps: list[float] | None = None,
) -> tuple[FloatArray, float, int]:
    """Levenberg–Marquardt on the free shared unknowns and every state, the shared unknowns
    informed by the ``inliers`` only (outliers' states follow q but do not move it). Every
    particle whose χ² a step raises keeps its old state where that fits it better at the new q
    (``_keep_better_states``).

    ``tol`` is the smallest improvement of χ² (absolute) that continues; ``steps`` fixes the
    integration step of each group for the whole run (else it follows the ratios).

    Returns
    -------
    q : ndarray — the shared unknowns at the end
    chi2 : float — χ² of the inliers there
    n_iter : int
    """
    q = np.array(q, dtype=np.float64)
    particles = particles_of(groups)
    lower, upper = [], []
    for p in particles:
        lo, hi = bounds(p.v_bound_um_s, False)
        lower.append(lo)
        upper.append(hi)
    q_lo = np.full(len(q), -np.inf)
    q_hi = np.full(len(q), np.inf)
    q_lo[:N_RATIOS], q_hi[:N_RATIOS] = np.log(RATIO_BOUNDS[0]), np.log(RATIO_BOUNDS[1])
    lam = 1e-3
    fixed = steps is not None
    steps = list(steps) if steps is not None else margin_steps(groups, base, q)
    lin = linearise(groups, base, q, free, steps)
    chi = np.array([float(np.sum(r * r)) for r in lin.r])
    current = float(np.sum(chi[inliers]))
    n_iter = 0
    for n_iter in range(1, max_iter + 1):  # noqa: B007
        if deadline is not None and deadline():
            break
        step, dtheta = damped_step(lin, lam, inliers)
        dq = np.zeros(len(q))
        dq[list(free)] = step
        trial_q = np.clip(q + dq, q_lo, q_hi)
        old = [p.theta.copy() for p in particles]
        for i, p in enumerate(particles):
            d = dtheta[i]
            if d is not None:
                p.theta = np.clip(p.theta - d, lower[i], upper[i])
        trial_chi = chi2_per_particle(groups, base, trial_q, steps)
        trial_chi = _keep_better_states(
            groups, base, trial_q, steps, old, trial_chi, ~(trial_chi <= chi)
        )
        trial = float(np.sum(trial_chi[inliers]))
        if np.isfinite(trial) and trial < current:
            improvement = current - trial
            q, current = trial_q, trial
            lam = max(lam / 3.0, 1e-9)
            new_steps = steps if fixed else margin_steps(groups, base, q)
            if new_steps != steps:
                steps = new_steps
                current = float(np.sum(chi2_per_particle(groups, base, q, steps)[inliers]))
            lin = linearise(groups, base, q, free, steps)
            chi = np.array([float(np.sum(r * r)) for r in lin.r])
            if improvement < tol:
                break
        else:
            for p, theta in zip(particles, old, strict=True):
                p.theta = theta
            lam *= 4.0
            if lam > 1e8:
                break
    return q, current, n_iter
