"""One moment law fitted jointly with every roller's hidden initial state (shooting on positions).

The shared unknowns are ``q = (ln μ̃_t/μ_r, c_spin, c_align, c_prec, c_zspin, δφ_1, …, δφ_G)``:
the rolling term through the log ratio (μ_r held: c_roll = 1/(a e^q0), g = a μ_r e^q0, rolling
without slip), the other coefficients in the units of :mod:`._terms`, and per recording whose
field phase was fitted a phase correction [deg]. A law is the set of its free terms; the others
are held at 0. Each particle has five state coordinates (m0 [pA m²], v_e(0) [µm/s], in the
track's frame, as ``tracks --infer`` writes them) and its start position profiled out.

A particle's residuals depend on its own state and on q only: Levenberg–Marquardt solves the
5 × 5 block of each particle and a Schur complement for the free shared unknowns, as the
``calibrate --tracks`` engine does (:mod:`mqr_discover.tracks._joint`). Residuals are weighted by
each particle's noise, so the cost is a χ².
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from reference_model import RollerParameters

from ..tracks._infer import SCALE, bounds
from ..tracks._joint import JointParticle, Linearised, blocks, damped_step
from ..tracks._model import MAX_DT_S, to_field_frame, turn
from ..tracks._recording import Recording
from ._terms import TERMS, law_positions, law_step, rotation_bound

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

STATE_DIM = 5
PROFILED_DIM = 2
#: Shared unknowns before the phase corrections: ln μ̃_t/μ_r and the four linear coefficients.
N_COEF = 5
#: Bounds of ln μ̃_t/μ_r.
LOG_RATIO_BOUND = math.log(64.0)
#: Forward-difference steps: the log ratio, a coefficient (relative to its natural scale),
#: a phase correction [deg].
Q_STEP = 1e-6
PHASE_STEP_DEG = 1e-4
#: Unit conversions from SI to the scaled units (µm, s, pA m², mT).
UM_PER_M = 1e6
MU_SCALE = 1e-15  # 1/(N m s) = 1/(s A m² T) -> 1/(s pA m² mT)


@dataclass(eq=False)
class Problem:
    """The recordings' particles and the conventions of the shared unknowns.

    Attributes
    ----------
    recordings : list of Recording
    particles : list of JointParticle — every particle in recording order
    owner : ndarray (P,) — each particle's recording
    radius_um : float — a [µm]
    mu_r : float — μ_r held [1/(s pA m² mT)]
    natural : ndarray (5,) — natural scale of each shared coefficient (finite differences)
    phase_free : tuple of int — recordings whose phase is corrected
    steps : list of float — RK4 step [s] of each recording, fixed for every law
    """

    recordings: list[Recording]
    particles: list[JointParticle]
    owner: NDArray[np.int64]
    radius_um: float
    mu_r: float
    natural: FloatArray
    phase_free: tuple[int, ...]
    steps: list[float]

    @classmethod
    def of(cls, recordings: list[Recording]) -> Problem:
        """The problem of recordings read by :func:`~mqr_discover.tracks._recording.read_recordings`."""
        particles = [p for r in recordings for p in r.particles]
        owner = np.array([g for g, r in enumerate(recordings) for _ in r.particles], np.int64)
        params = recordings[0].params
        mu_r = params.mu_r * MU_SCALE
        natural = np.array([1.0, mu_r, mu_r, mu_r * 10.0, 1.0])
        phase_free = tuple(g for g, r in enumerate(recordings) if r.phase_fitted)
        prob = cls(
            recordings, particles, owner, params.radius_m * UM_PER_M, mu_r, natural, phase_free, []
        )
        q = prob.start(params)
        margin = np.abs(prob.coefficients(q)[0]) * 1.5 + np.array(
            [0.0, 2.0 * mu_r, 2.0 * mu_r, 20.0 * mu_r, 2.0]
        )
        for r in recordings:
            thetas = np.array([p.theta for p in r.particles])
            m_norm = 2.0 * np.linalg.norm(thetas[:, :3], axis=1)
            v0 = 1.5 * np.hypot(thetas[:, 3], thetas[:, 4])
            bound = float(
                np.max(rotation_bound(m_norm, v0, margin, 2.0 * prob.g(q), r.drive.field_mT))
            )
            prob.steps.append(law_step(r.drive.frame_interval_s, MAX_DT_S, bound))
        return prob

    @property
    def n_shared(self) -> int:
        return N_COEF + len(self.recordings)

    def start(self, params: RollerParameters) -> FloatArray:
        """q of the paper's law at ``params`` with no phase correction."""
        q = np.zeros(self.n_shared)
        q[0] = math.log(params.mu_t / params.mu_r)
        q[1] = params.mu_perp * MU_SCALE
        return q

    def g(self, q: FloatArray) -> float:
        """a μ̃_t [µm/(s pA m² mT)] at q."""
        return self.radius_um * self.mu_r * math.exp(q[0])

    def coefficients(self, q: FloatArray) -> tuple[FloatArray, float]:
        """The law's coefficients (5,) in the order of ``TERMS`` (:mod:`~mqr_discover.law`), and g, at q."""
        coef = np.array([1.0 / (self.radius_um * math.exp(q[0])), q[1], q[2], q[3], q[4]])
        return coef, self.g(q)

    def free(self, law: Sequence[str]) -> tuple[int, ...]:
        """Free shared unknowns of a law (a set of terms besides rolling)."""
        terms = tuple(1 + TERMS[1:].index(t) for t in TERMS[1:] if t in law)
        return (0, *terms, *(N_COEF + g for g in self.phase_free))

    def simulate(
        self, g_index: int, thetas: FloatArray, phases: FloatArray, q: FloatArray, span: int
    ) -> FloatArray:
        """Positions (K, span, 2) [µm] of states (K, 5) of recording ``g_index`` from (0, 0)."""
        drive = self.recordings[g_index].drive
        coef, g = self.coefficients(q)
        ff = to_field_frame(thetas, phases)
        with np.errstate(all="ignore"):
            pos = law_positions(
                ff[:, 0:3],
                ff[:, 3:5],
                coef,
                g,
                frequency_hz=drive.frequency_hz,
                field_mT=drive.field_mT,
                dt_s=self.steps[g_index],
                frame_interval_s=drive.frame_interval_s,
                n_frames=span,
            )
            return turn(pos, -phases)

    def phases(self, idx: NDArray[np.int64], q: FloatArray) -> FloatArray:
        """Field phase [deg] at the first frame of particles ``idx``, corrections applied."""
        return np.array(
            [self.particles[i].phase_deg + float(q[N_COEF + self.owner[i]]) for i in idx]
        )


def _weighted(p: JointParticle, model: FloatArray, span: int) -> FloatArray:
    """Residuals (K, 2n) over the noise of model positions (K, ≥span, 2), start profiled out."""
    keep = p.index < span
    with np.errstate(invalid="ignore", over="ignore"):
        diff = p.data[keep][None] - model[:, p.index[keep]]
        diff -= diff.mean(axis=1, keepdims=True)
        out = diff.reshape(diff.shape[0], -1) / p.noise_um
    out[~np.isfinite(out).all(axis=1)] = np.inf
    return out


class Evaluator:
    """Residuals and Jacobians of the particles ``use`` over ``span`` frames (window)."""

    def __init__(self, problem: Problem, use: BoolArray, fraction: float) -> None:
        self.problem = problem
        self.use = use
        self.spans = [
            max(8, round(max(p.span for p in r.particles) * fraction)) for r in problem.recordings
        ]
        self.groups = [
            np.flatnonzero(use & (problem.owner == g)).astype(np.int64)
            for g in range(len(problem.recordings))
        ]

    def n_residuals(self) -> FloatArray:
        prob = self.problem
        return np.array(
            [
                2.0 * np.sum(prob.particles[i].index < self.spans[g])
                for g, idx in enumerate(self.groups)
                for i in idx
            ]
        )

    def order(self) -> NDArray[np.int64]:
        """Particle indices in the order of the residual lists."""
        return np.concatenate(self.groups) if self.groups else np.zeros(0, np.int64)

    def residuals(self, q: FloatArray, thetas: FloatArray) -> list[FloatArray]:
        prob = self.problem
        out: list[FloatArray] = []
        for g, idx in enumerate(self.groups):
            if not len(idx):
                continue
            model = prob.simulate(g, thetas[idx], prob.phases(idx, q), q, self.spans[g])
            out.extend(
                _weighted(prob.particles[i], model[k : k + 1], self.spans[g])[0]
                for k, i in enumerate(idx)
            )
        return out

    def chi2(self, q: FloatArray, thetas: FloatArray) -> FloatArray:
        """χ² of each particle, in :meth:`order`."""
        return np.array([float(np.sum(r * r)) for r in self.residuals(q, thetas)])

    def linearise(self, q: FloatArray, thetas: FloatArray, free: tuple[int, ...]) -> Linearised:
        prob = self.problem
        rs, as_, bs = [], [], []
        for g, idx in enumerate(self.groups):
            k = len(idx)
            if not k:
                continue
            th = thetas[idx]
            ph = prob.phases(idx, q)
            span = self.spans[g]
            h = 1e-6 * np.maximum(np.abs(th), SCALE[:STATE_DIM])
            batch = np.concatenate(
                [th[:, None, :], th[:, None, :] + h[:, :, None] * np.eye(STATE_DIM)[None]], axis=1
            ).reshape(-1, STATE_DIM)
            model = prob.simulate(g, batch, np.repeat(ph, STATE_DIM + 1), q, span)
            model = model.reshape(k, STATE_DIM + 1, span, 2)
            shifted: list[tuple[FloatArray | None, float]] = []
            for j in free:
                if j < N_COEF:
                    d = Q_STEP * (1.0 if j == 0 else float(prob.natural[j]))
                    dq = np.array(q, dtype=np.float64)
                    dq[j] += d
                    shifted.append((prob.simulate(g, th, ph, dq, span), d))
                elif j == N_COEF + g:
                    shifted.append(
                        (prob.simulate(g, th, ph + PHASE_STEP_DEG, q, span), PHASE_STEP_DEG)
                    )
                else:
                    shifted.append((None, 1.0))
            for n, i in enumerate(idx):
                p = prob.particles[i]
                r6 = _weighted(p, model[n], span)
                r0 = r6[0]
                rs.append(r0)
                as_.append(((r6[1:] - r0) / h[n][:, None]).T)
                cols = [
                    np.zeros_like(r0)
                    if s is None
                    else (_weighted(p, s[n : n + 1], span)[0] - r0) / d
                    for s, d in shifted
                ]
                bs.append(np.column_stack(cols) if cols else np.zeros((len(r0), 0)))
        return Linearised(rs, as_, bs)


@dataclass(frozen=True, eq=False)
class Solution:
    """One law fitted.

    Attributes
    ----------
    law : tuple of str — its terms besides rolling
    q : ndarray — shared unknowns
    thetas : ndarray (P, 5) — every particle's state (those not fitted as they were)
    free : tuple of int — free shared unknowns
    chi2_each : ndarray (P,) — χ² of each particle fitted (nan for the others)
    chi2 : float — their sum
    n : int — residuals
    dof : int — n − 7 × particles − free shared unknowns
    cov : ndarray (nf, nf) — covariance of the free shared unknowns (unscaled: (JᵀJ)⁻¹ with
        the states marginalised)
    n_iter : int
    """

    law: tuple[str, ...]
    q: FloatArray
    thetas: FloatArray
    free: tuple[int, ...]
    chi2_each: FloatArray
    chi2: float
    n: int
    dof: int
    cov: FloatArray
    n_iter: int

    @property
    def chi2_per_dof(self) -> float:
        return self.chi2 / max(self.dof, 1)

    @property
    def scale(self) -> float:
        """max(1, χ²/dof): the noise scale the intervals and tests carry."""
        return max(1.0, self.chi2_per_dof)

    def standard_error(self, j: int) -> float:
        """Standard error of shared unknown ``j`` (noise scale included); nan if not free."""
        if j not in self.free:
            return math.nan
        k = self.free.index(j)
        return math.sqrt(max(float(self.cov[k, k]), 0.0) * self.scale)


def _bounds(problem: Problem, free: tuple[int, ...]) -> tuple[FloatArray, FloatArray, FloatArray]:
    lo_s = np.array([bounds(p.v_bound_um_s, False)[0] for p in problem.particles])
    hi_s = -lo_s
    q_lo = np.full(problem.n_shared, -np.inf)
    q_hi = np.full(problem.n_shared, np.inf)
    q_lo[0], q_hi[0] = -LOG_RATIO_BOUND, LOG_RATIO_BOUND
    return lo_s, hi_s, np.stack((q_lo, q_hi))


def fit_law(
    ev: Evaluator,
    law: tuple[str, ...],
    q0: FloatArray,
    thetas0: FloatArray,
    *,
    max_iter: int,
    deadline: Callable[[], bool] | None = None,
    shared: bool = True,
    hold: tuple[int, ...] = (),
) -> Solution:
    """Levenberg–Marquardt on the law's free shared unknowns and the states of ``ev.use``
    (module docstring), from ``q0`` (coefficients not in the law set to 0) and ``thetas0``;
    with ``shared=False`` the shared unknowns are held and only the states move, and the
    shared unknowns in ``hold`` stay at their value in ``q0`` (a likelihood profile)."""
    prob = ev.problem
    in_law = prob.free(law) if shared else ()
    free = tuple(j for j in in_law if j not in hold)
    q = np.array(q0, dtype=np.float64)
    for j in range(1, N_COEF):
        if shared and j not in in_law:
            q[j] = 0.0
    thetas = np.array(thetas0, dtype=np.float64)
    idx = ev.order()
    lo_s, hi_s, q_lim = _bounds(prob, free)
    fl = list(free)
    lam = 1e-3
    lin = ev.linearise(q, thetas, free)
    chi = np.array([float(np.sum(r * r)) for r in lin.r])
    current = float(np.sum(chi))
    n_iter = 0
    for n_iter in range(1, max_iter + 1):  # noqa: B007
        if deadline is not None and deadline():
            break
        step, dtheta = damped_step(lin, lam)
        dq = np.zeros(len(q))
        dq[fl] = step
        trial_q = np.clip(q + dq, q_lim[0], q_lim[1])
        trial_th = thetas.copy()
        for n, i in enumerate(idx):
            d = dtheta[n]
            if d is not None:
                trial_th[i] = np.clip(thetas[i] - d, lo_s[i], hi_s[i])
        trial = float(np.sum(ev.chi2(trial_q, trial_th)))
        if np.isfinite(trial) and trial < current:
            improvement = current - trial
            q, thetas, current = trial_q, trial_th, trial
            lam = max(lam / 3.0, 1e-9)
            lin = ev.linearise(q, thetas, free)
            if improvement < max(1e-3, 1e-5 * current):
                break
        else:
            lam *= 4.0
            if lam > 1e8:
                break
    return _solution(ev, law, q, thetas, free, lin, n_iter)


def _solution(
    ev: Evaluator,
    law: tuple[str, ...],
    q: FloatArray,
    thetas: FloatArray,
    free: tuple[int, ...],
    lin: Linearised,
    n_iter: int,
) -> Solution:
    """The solution with the shared unknowns' covariance from the Schur complement at λ = 0."""
    nf = len(free)
    s = blocks(lin).s.sum(axis=0) if lin.r else np.zeros((nf, nf))
    chi_list = np.array([float(np.sum(r * r)) for r in lin.r])
    each = np.full(len(ev.problem.particles), np.nan)
    each[ev.order()] = chi_list
    n = int(np.sum(ev.n_residuals()))
    dof = n - (STATE_DIM + PROFILED_DIM) * len(chi_list) - nf
    return Solution(
        law,
        q.copy(),
        thetas.copy(),
        free,
        each,
        float(np.sum(chi_list)),
        n,
        dof,
        np.asarray(np.linalg.pinv(s), dtype=np.float64),
        n_iter,
    )


class Clock:
    """True once ``seconds`` have passed."""

    def __init__(self, seconds: float) -> None:
        self.end = time.monotonic() + seconds

    def __call__(self) -> bool:
        return time.monotonic() > self.end
