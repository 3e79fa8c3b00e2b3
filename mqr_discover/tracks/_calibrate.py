"""``calibrate_from_tracks``: the mobility ratios μ_⊥/μ_r and μ̃_t/μ_r (and each recording's
fitted field phase) from tracked rollers, fitted jointly with every particle's initial state,
from whatever mobilities the tracks were analysed with.

Tracks fix ratios only (:mod:`._joint`): μ_r is held at the value the tracks were analysed
with, and the calibrated ``parameters`` give the same trajectories as any other μ_r with the
moments rescaled.

**Rounds.** Over windows that double up to ``window_fraction`` of the tracks' fitting window
(continuation: short windows have wide basins), each round

1. fits the shared unknowns and every state by Levenberg–Marquardt, informed by the particles
   the model fits within ``inlier_factor`` × their noise;
2. fits again, from ``n_starts`` random starts at the new ratios, every particle that the
   model does not fit (not converged at the old ratios, or sitting in a wrong basin); a new
   state is kept where it fits better;

and the rounds go on until the ratios move by less than ``ratio_tolerance``, the phases by
less than :data:`PHASE_TOLERANCE_DEG` and the set of informing particles no longer changes —
in the last window; an earlier window, which only brings the fit near the next one's basins,
ends when a round moves the ratios by less than :data:`CONTINUATION_TOLERANCE` and the phases
by less than :data:`CONTINUATION_PHASE_DEG`.
When fewer than half the particles fit at the start — rounds from there would stay near the
mobilities the tracks were analysed with, held by the particles that fit there — a coarse
search over the ratios (``_Fitter.search_ratios``) first moves them to the grid point where a
sample of the longest particles, each fitted from random starts, fits best, and the first
window's rounds start from there.
Each round is reported; each particle's reason for being left out is recorded. After the last
window's rounds, each fitted phase is tried :data:`PHASE_SCAN_DEG` either side with its
recording's states re-fitted (a joint fit can hold a recording at a wrong phase that its
states compensate), and the rounds go on where a phase moved.

**Final fit and intervals.** At the full window, with one integration step per recording for
every evaluation, the particles whose χ² is below its :data:`FINAL_QUANTILE` quantile inform
the final fit. Each ratio's profile likelihood is walked outwards from the minimum on each
side; every profile point re-optimises the other shared unknowns and every particle's state
from its neighbour's solution (no particle jumps basin between points), and the walk is
repeated inwards from the far end, keeping the lower χ² at each point. The noise scale is
estimated from the data (``scale = max(1, χ²/dof)``); the interval is where the profile stays
within χ²₁(confidence) × scale of its minimum. A bootstrap over particles (of the linearised
normal equations at the minimum, so that a particle with a larger spread than its noise
says) is the check: an interval narrower than the bootstrap's is widened to it, and a
bootstrap more than :data:`BOOTSTRAP_WARNING` × wider is a warning. The profile and the
bootstrap both trust each particle's noise; a particle the model fits within its noise can
still pull the ratios its own way (a chaotic track, whose sensitivity to the ratios grows
exponentially, amplifies any small model error), and one or two such particles can carry most
of a ratio's information. The reported interval therefore also holds the robust (sandwich)
interval over particles with Student's t at the effective number of particles less one
(:func:`_robust`); fewer than :data:`MIN_EFFECTIVE_PARTICLES` is a warning. A profile point that fits
better than the minimum means the minimum was not found. By less than the threshold, the
profile is still a profile (each point re-optimised), measured from its own minimum, and the
estimate stays inside its interval; the other ratio's profile, measured from the higher χ²,
is only wider. By more, the final fit starts again from that point (:data:`MAX_RESTARTS`
times at most).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2 as chi2_dist
from scipy.stats import t as t_dist

from reference_model import InputError, RollerParameters

from ._calibrate_result import (
    CONFIDENCE,
    ParticleOutcome,
    RatioEstimate,
    Round,
    TracksCalibrationResult,
)
from ._infer import Fit, FitFailedError, fit_track, state_columns
from ._joint import (
    N_RATIOS,
    PROFILED_DIM,
    RATIO_NAMES,
    STATE_DIM,
    Blocks,
    Group,
    JointParticle,
    blocks,
    chi2_per_particle,
    linearise,
    lm,
    margin_steps,
    particles_of,
    ratio_params,
    shared_start,
    window_fractions,
)
from ._model import Drive
from ._parallel import map_particles
from ._recording import Recording, read_recordings
from ._settings import InferSettings, check_count, check_range
from ._streams import CALIBRATION_BOOTSTRAP, RATIO_SEARCH, RECALIBRATION, stream

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: The final fit's particles: χ² below this quantile of its distribution for their residuals.
FINAL_QUANTILE = 0.999
#: A round that moves no phase by more than this [deg] (and the ratios by less than the
#: tolerance, with the same informing particles) ends a window.
PHASE_TOLERANCE_DEG = 0.05
#: A round of a window before the last that moves no log ratio by more than this, and no
#: phase by more than this [deg], ends that window (the last window's rounds refine).
CONTINUATION_TOLERANCE = 0.01
CONTINUATION_PHASE_DEG = 0.5
#: A bootstrap interval this many times wider than the profile's is a warning.
BOOTSTRAP_WARNING = 1.5
#: Profile points each side of the minimum at most, and the Δχ² (× the threshold) that ends a
#: side's walk.
MAX_PROFILE_POINTS = 12
PROFILE_END = 2.0
#: Levenberg–Marquardt iterations at a profile point, and in a round.
PROFILE_ITERATIONS = 30
ROUND_ITERATIONS = 100
#: Offsets [deg] at which each fitted phase is tried after a window's rounds.
PHASE_SCAN_DEG = (-16.0, -8.0, -4.0, 4.0, 8.0, 16.0)
#: Times the final fit starts again from a profile point that fits better than its minimum.
MAX_RESTARTS = 2
#: Fewer informing particles than this fraction of all is a warning.
MIN_INFORMING_FRACTION = 0.5
#: Fewest particles that inform the shared unknowns.
MIN_INFORMING = 3
#: A ratio informed by fewer effective particles than this is a warning.
MIN_EFFECTIVE_PARTICLES = 2.0
#: A fitted phase with a larger standard error than this [deg] is a warning.
MAX_PHASE_ERROR_DEG = 10.0
#: The grid of the ratio search (μ_⊥/μ_r, μ̃_t/μ_r), the particles per recording it refits at
#: each point (the longest), and the cap of a particle's χ²/n in its cost.
SEARCH_PERP = (0.5, 1.0, 2.0, 4.0, 8.0)
SEARCH_T = (0.35, 0.5, 0.7, 1.0)
SEARCH_PARTICLES = 6
SEARCH_CAP = 9.0


@dataclass(frozen=True)
class TracksCalibrationSettings:
    """How the ratios are fitted.

    Attributes
    ----------
    inlier_factor : float — during the rounds, particles with rms <= this × noise inform the
        shared unknowns
    window_fraction : float — the ratios are fitted over this fraction of each particle's
        fitting window (default a half: 1.5 s of the default 3 s). Over longer windows the
        likelihood of the chaotic particles becomes rugged (a 0.3 % change of a ratio can
        throw a particle out of its basin)
    n_windows : int — continuation windows, doubling up to ``window_fraction``
    max_rounds : int — rounds per window at most
    ratio_tolerance : float — a round that moves no log ratio by more than this is stable
    n_starts : int — random starts when a particle is fitted again at new ratios
    fit_phases : bool — correct the field phase of every recording whose phase was fitted
        (``tracks --field-phase-deg auto``); given phases are held
    n_bootstrap : int — resamples of the particles for the interval check (0: none)
    max_particles : int — particles used at most (the longest first)
    seed : int — seeds the starts and the bootstrap
    max_seconds : float — time budget [s]: past it the fit stops where it is and says so
    n_workers : int or None — processes that fit particles again at once (None: the cores
        this process may use); the result does not depend on it
    ratio_search : bool — before the first window's rounds, search the ratios on a coarse grid
        when fewer than half the particles fit at the start (``_Fitter.search_ratios``)
    """

    inlier_factor: float = 1.5
    window_fraction: float = 0.5
    n_windows: int = 2
    max_rounds: int = 8
    ratio_tolerance: float = 1e-3
    n_starts: int = 64
    fit_phases: bool = True
    n_bootstrap: int = 400
    max_particles: int = 2000
    seed: int = 0
    max_seconds: float = 3600.0
    n_workers: int | None = None
    ratio_search: bool = True

    def __post_init__(self) -> None:
        if self.n_workers is not None:
            check_count(self.n_workers, 1, 1024, "n_workers", "--threads")
        check_range(self.window_fraction, 0.05, 1.0, "window_fraction", "window_fraction", "")
        check_range(self.inlier_factor, 1.0, 100.0, "inlier_factor", "inlier_factor", "")
        check_range(self.ratio_tolerance, 1e-8, 0.1, "ratio_tolerance", "ratio_tolerance", "")
        check_range(self.max_seconds, 1e-3, 1e6, "max_seconds", "max_seconds", "s")
        check_count(self.n_windows, 1, 6, "n_windows", "n_windows")
        check_count(self.max_rounds, 1, 50, "max_rounds", "max_rounds")
        check_count(self.n_starts, 1, 4096, "n_starts", "n_starts")
        check_count(self.n_bootstrap, 0, 100_000, "n_bootstrap", "n_bootstrap")
        check_count(self.max_particles, 1, 100_000, "max_particles", "max_particles")
        check_count(self.seed, 0, 2**63 - 1, "seed", "--seed")
        if not isinstance(self.fit_phases, bool):
            raise InputError(f"fit_phases must be True or False, got {self.fit_phases!r}")
        if not isinstance(self.ratio_search, bool):
            raise InputError(f"ratio_search must be True or False, got {self.ratio_search!r}")


@dataclass(frozen=True, eq=False)
class _Refit:
    """One particle to fit again from random starts at new ratios (picklable, for a worker)."""

    particle: JointParticle
    drive: Drive
    params: RollerParameters
    phase_deg: float
    n_starts: int
    seed: int
    round: int
    purpose: int = RECALIBRATION


#: A particle fitted again: one round of starts over two continuation stages, the best two
#: refined, within 30 s.
_REFIT = InferSettings(n_stages=2, max_rounds=1, n_refine=2, max_seconds=30.0)


def _refit_one(job: _Refit) -> FloatArray | None:
    """The state a particle's fit from random starts finds, or None."""
    p = job.particle
    try:
        fit = fit_track(
            p.data,
            p.index,
            p.span,
            _v_start(p, job.drive.frame_interval_s),
            p.v_bound_um_s,
            p.noise_um,
            job.drive,
            job.phase_deg,
            _REFIT,
            stream(job.seed, job.purpose, *p.key, job.round),
            params=job.params,
            n_starts=job.n_starts,
        )
    except FitFailedError:
        return None
    return fit.theta


class _Clock:
    def __init__(self, seconds: float) -> None:
        self.end = time.monotonic() + seconds
        self.seconds = seconds

    def __call__(self) -> bool:
        return time.monotonic() > self.end


def _windowed(recordings: list[Recording], fraction: float) -> list[Group]:
    """Each recording's particles over ``fraction`` of their fitting window (states shared)."""
    return [
        Group(r.drive, [p.window(max(12, round(r.window_frames * fraction))) for p in r.particles])
        for r in recordings
    ]


def _write_back(recordings: list[Recording], groups: list[Group]) -> None:
    """The states fitted on windows, back into the recordings' particles (a fit rebinds a
    window particle's state)."""
    for r, g in zip(recordings, groups, strict=True):
        for full, part in zip(r.particles, g.particles, strict=True):
            full.theta = part.theta


def _v_start(p: JointParticle, dt: float) -> FloatArray:
    """Initial velocity from the first frames (a line through the first five positions)."""
    n = min(5, len(p.index))
    t = p.index[:n] * dt
    return np.array([np.polyfit(t, p.data[:n, k], 1)[0] for k in range(2)])


def _consistent(chi: FloatArray, n: FloatArray, factor: float) -> BoolArray:
    return chi <= factor**2 * n


def _informing(chi: FloatArray, n: FloatArray, factor: float) -> BoolArray:
    """The particles that inform the shared unknowns: those fitted within ``factor`` × their
    noise, or, when fewer than :data:`MIN_INFORMING` are, the best-fitting few."""
    informing = _consistent(chi, n, factor)
    if informing.sum() < MIN_INFORMING:
        informing = chi / n <= np.sort(chi / n)[min(len(chi), 2 * MIN_INFORMING) - 1]
    return informing


class _Fitter:
    """The state of a calibration: recordings, shared unknowns and what happened."""

    def __init__(
        self,
        recordings: list[Recording],
        settings: TracksCalibrationSettings,
        say: Callable[[str], object],
    ) -> None:
        self.recordings = recordings
        self.settings = settings
        self.say = say
        self.base = recordings[0].params.replace(field_T=None)
        self.q = shared_start(self.base, len(recordings))
        self.free = tuple(range(N_RATIOS)) + tuple(
            N_RATIOS + g for g, r in enumerate(recordings) if r.phase_fitted and settings.fit_phases
        )
        self.clock = _Clock(settings.max_seconds)
        self.rounds: list[Round] = []
        self.refitted_at: dict[tuple[int, int], FloatArray] = {}
        self.stopped: str | None = None

    def _check_clock(self) -> bool:
        if self.clock() and self.stopped is None:
            self.stopped = (
                f"time budget of {self.settings.max_seconds:g} s exceeded; the result is where "
                "the fit had got to"
            )
        return self.stopped is not None

    def _refit(self, groups: list[Group], bad: list[int]) -> int:
        """Fit the ``bad`` particles again from random starts at the current ratios; keep a new
        state where it fits better. A particle already fitted again at (nearly) these shared
        unknowns is not fitted again."""
        params = ratio_params(self.base, self.q)
        flat = particles_of(groups)
        owner = [gi for gi, g in enumerate(groups) for _ in g.particles]
        jobs: list[tuple[int, _Refit]] = []
        for i in bad:
            p, gi = flat[i], owner[i]
            last = self.refitted_at.get(p.key)
            if last is not None and np.max(np.abs(last - self.q)) < self.settings.ratio_tolerance:
                continue
            self.refitted_at[p.key] = self.q.copy()
            drive = groups[gi].drive
            jobs.append(
                (
                    i,
                    _Refit(
                        p,
                        drive,
                        params,
                        p.phase_deg + float(self.q[N_RATIOS + gi]),
                        self.settings.n_starts,
                        self.settings.seed,
                        len(self.rounds),
                    ),
                )
            )
        thetas = map_particles(
            _refit_one, [job for _, job in jobs], workers=self.settings.n_workers
        )
        improved = 0
        for (i, _), theta in zip(jobs, thetas, strict=True):
            if theta is None:
                continue
            p, gi = flat[i], owner[i]
            one = [Group(groups[gi].drive, [p])]
            before = float(chi2_per_particle(one, self.base, self._one(gi))[0])
            old = p.theta.copy()
            p.theta[:] = theta
            if float(chi2_per_particle(one, self.base, self._one(gi))[0]) < before:
                improved += 1
            else:
                p.theta[:] = old
        return improved

    def _one(self, gi: int) -> FloatArray:
        """q for a single group made of group ``gi``'s particle."""
        return np.concatenate((self.q[:N_RATIOS], self.q[N_RATIOS + gi : N_RATIOS + gi + 1]))

    def mostly_unfitted(self, fraction: float) -> bool:
        """Whether fewer than :data:`MIN_INFORMING_FRACTION` of the particles fit within their
        noise at the current shared unknowns, over ``fraction`` of their windows."""
        groups = _windowed(self.recordings, fraction)
        n = np.array([p.n_residuals for p in particles_of(groups)], dtype=np.float64)
        chi = chi2_per_particle(groups, self.base, self.q)
        fit = _consistent(chi, n, self.settings.inlier_factor)
        return bool(fit.sum() < MIN_INFORMING_FRACTION * len(n))

    def search_ratios(self, fraction: float) -> bool:
        """A coarse search over the ratios when most particles do not fit at the start (rounds
        would hold near the mobilities the tracks were analysed with, where the particles that
        fit there keep them): at each point of :data:`SEARCH_PERP` × :data:`SEARCH_T`, and at
        the current ratios, the :data:`SEARCH_PARTICLES` longest particles of each recording
        are fitted from random starts, and the point whose particles fit best (the sum of
        their χ²/n, each capped at :data:`SEARCH_CAP`) is where the rounds start again.
        Returns whether the ratios moved."""
        groups = _windowed(self.recordings, fraction)
        flat = particles_of(groups)
        owner = [gi for gi, g in enumerate(groups) for _ in g.particles]
        sample = [
            i
            for gi in range(len(groups))
            for i in sorted(
                (i for i, o in enumerate(owner) if o == gi), key=lambda i: -len(flat[i].index)
            )[:SEARCH_PARTICLES]
        ]
        points = [(float(self.q[0]), float(self.q[1]))] + [
            (math.log(a), math.log(b)) for a in SEARCH_PERP for b in SEARCH_T
        ]
        jobs, where = [], []
        for k, (lp, lt) in enumerate(points):
            q = self.q.copy()
            q[0], q[1] = lp, lt
            params = ratio_params(self.base, q)
            for i in sample:
                p, gi = flat[i], owner[i]
                jobs.append(
                    _Refit(
                        p,
                        groups[gi].drive,
                        params,
                        p.phase_deg + float(q[N_RATIOS + gi]),
                        max(1, self.settings.n_starts // 2),
                        self.settings.seed,
                        k,
                        RATIO_SEARCH,
                    )
                )
                where.append((k, i, gi))
        thetas = map_particles(_refit_one, jobs, workers=self.settings.n_workers)
        cost = np.zeros(len(points))
        states: dict[tuple[int, int], FloatArray] = {}
        for (k, i, gi), theta in zip(where, thetas, strict=True):
            p = flat[i]
            if theta is None:
                cost[k] += SEARCH_CAP
                continue
            old = p.theta.copy()
            p.theta[:] = theta
            q = self.q.copy()
            q[0], q[1] = points[k]
            one = np.concatenate((q[:N_RATIOS], q[N_RATIOS + gi : N_RATIOS + gi + 1]))
            chi = float(chi2_per_particle([Group(groups[gi].drive, [p])], self.base, one)[0])
            p.theta[:] = old
            cost[k] += min(chi / p.n_residuals, SEARCH_CAP) if np.isfinite(chi) else SEARCH_CAP
            states[(k, i)] = theta
        best = int(np.argmin(cost))
        self.say(
            f"ratio search over {len(points) - 1} points with {len(sample)} particles: best "
            f"mu_perp/mu_r {math.exp(points[best][0]):.4g}, mu_t/mu_r "
            f"{math.exp(points[best][1]):.4g} (cost {cost[best]:.4g}; at the current ratios "
            f"{cost[0]:.4g})"
        )
        if best == 0 or not cost[best] < cost[0]:
            return False
        self.q[0], self.q[1] = points[best]
        for i in sample:
            theta = states.get((best, i))
            if theta is not None:
                flat[i].theta[:] = theta
        _write_back(self.recordings, groups)
        return True

    def rounds_at(self, stage: int, fraction: float, n_stages: int) -> None:
        """The rounds of one continuation window (module docstring)."""
        groups = _windowed(self.recordings, fraction)
        n = np.array([p.n_residuals for p in particles_of(groups)], dtype=np.float64)
        factor = self.settings.inlier_factor
        previous: BoolArray | None = None
        for k in range(self.settings.max_rounds):
            chi = chi2_per_particle(groups, self.base, self.q)
            informing = _informing(chi, n, factor)
            before = self.q.copy()
            self.q, _, n_iter = lm(
                groups,
                self.base,
                self.q,
                self.free,
                informing,
                max_iter=ROUND_ITERATIONS,
                deadline=self.clock,
            )
            chi = chi2_per_particle(groups, self.base, self.q)
            bad = np.flatnonzero(~_consistent(chi, n, factor)).tolist()
            improved = 0 if self._check_clock() else self._refit(groups, bad)
            after = _consistent(chi2_per_particle(groups, self.base, self.q), n, factor)
            move = np.abs(self.q - before)
            self.rounds.append(
                Round(
                    window=stage + 1,
                    fraction=fraction,
                    round=k + 1,
                    ratios=[float(np.exp(v)) for v in self.q[:N_RATIOS]],
                    phase_corrections_deg=[float(v) for v in self.q[N_RATIOS:]],
                    n_informing=int(informing.sum()),
                    n_consistent=int(after.sum()),
                    n_particles=len(n),
                    n_refitted=len(bad),
                    n_improved=improved,
                    lm_steps=n_iter,
                )
            )
            self.say(self.rounds[-1].line(n_stages))
            if stage == n_stages - 1:
                stable = (
                    np.max(move[:N_RATIOS]) < self.settings.ratio_tolerance
                    and (len(move) == N_RATIOS or np.max(move[N_RATIOS:]) < PHASE_TOLERANCE_DEG)
                    and previous is not None
                    and np.array_equal(previous, after)
                )
            else:  # a continuation window only brings the fit near the next one's basins
                stable = np.max(move[:N_RATIOS]) < max(
                    self.settings.ratio_tolerance, CONTINUATION_TOLERANCE
                ) and (len(move) == N_RATIOS or np.max(move[N_RATIOS:]) < CONTINUATION_PHASE_DEG)
            if stable or self._check_clock():
                break
            previous = after
        _write_back(self.recordings, groups)

    def _phase_cost(
        self, g: Group, start: list[FloatArray], j: int, n: FloatArray, offset: float
    ) -> tuple[float, list[FloatArray]]:
        """Robust cost of a recording (``g``, shared unknown ``j``) at its phase + ``offset``,
        its states re-fitted from ``start``; and those states."""
        for p, theta in zip(g.particles, start, strict=True):
            p.theta = theta.copy()
        q1 = np.concatenate((self.q[:N_RATIOS], [self.q[j] + offset]))
        lm([g], self.base, q1, (), np.ones(len(n), bool), max_iter=20)
        chi = chi2_per_particle([g], self.base, q1)
        capped = np.minimum(chi, self.settings.inlier_factor**2 * n)
        return float(np.sum(capped)), [p.theta.copy() for p in g.particles]

    def scan_phases(self, fraction: float) -> bool:
        """Try each fitted phase a few degrees either side (:data:`PHASE_SCAN_DEG`), its
        recording's states re-fitted there: the joint fit can hold a recording at a wrong
        phase whose states compensate it. A phase moves where the recording's robust cost
        (each particle's χ², capped at the inlier bound) is lower; returns whether one moved."""
        groups = _windowed(self.recordings, fraction)
        moved = False
        for gi, g in enumerate(groups):
            j = N_RATIOS + gi
            if j not in self.free or self._check_clock():
                continue
            n = np.array([p.n_residuals for p in g.particles], dtype=np.float64)
            start = [p.theta.copy() for p in g.particles]

            best, best_states = self._phase_cost(g, start, j, n, 0.0)
            best_offset = 0.0
            for offset in PHASE_SCAN_DEG:
                value, states = self._phase_cost(g, start, j, n, offset)
                if value < best - 1.0:
                    best, best_states, best_offset = value, states, offset
            for p, theta in zip(g.particles, best_states, strict=True):
                p.theta = theta
            if best_offset:
                self.q[j] += best_offset
                moved = True
                self.say(
                    f"phase of {self.recordings[gi].path} moved by {best_offset:+g} deg (its "
                    "particles fit better there); the rounds go on"
                )
        _write_back(self.recordings, groups)
        return moved


class _Profile:
    """The profile likelihood of one shared unknown on a fixed set of particles and steps."""

    def __init__(
        self,
        groups: list[Group],
        base: RollerParameters,
        free: tuple[int, ...],
        inliers: BoolArray,
        steps: list[float],
        clock: Callable[[], bool],
    ) -> None:
        self.groups, self.base, self.free = groups, base, free
        self.inliers, self.steps, self.clock = inliers, steps, clock
        self.particles = particles_of(groups)
        #: (χ², q, states) of a profile point that fits better than the minimum, if any
        self.better: tuple[float, FloatArray, list[FloatArray]] | None = None
        self.tolerance = 0.0

    def _note(self, chi: float, q: FloatArray, best: float) -> None:
        if chi < best - self.tolerance and (self.better is None or chi < self.better[0]):
            self.better = (chi, q.copy(), self.states())

    def states(self) -> list[FloatArray]:
        return [p.theta.copy() for p in self.particles]

    def restore(self, states: list[FloatArray]) -> None:
        for p, theta in zip(self.particles, states, strict=True):
            p.theta = theta.copy()

    def point(self, q: FloatArray, j: int) -> tuple[float, FloatArray]:
        """χ² minimised over the other free unknowns and every state, from the current states,
        with q[j] held."""
        others = tuple(i for i in self.free if i != j)
        q, chi, _ = lm(
            self.groups,
            self.base,
            q,
            others,
            self.inliers,
            max_iter=PROFILE_ITERATIONS,
            deadline=self.clock,
            steps=self.steps,
        )
        return chi, q

    def walk(
        self, q_best: FloatArray, best: float, j: int, spacing: float, threshold: float
    ) -> tuple[list[float], list[float], bool]:
        """Profile points of unknown ``j`` each side of the minimum: values (ln ratio), Δχ²,
        and whether the interval reaches the end of the walk (unbounded)."""
        centre = self.states()
        values, deltas, reached = [float(q_best[j])], [0.0], True
        for sign in (-1.0, 1.0):
            self.restore(centre)
            side: list[tuple[float, float, list[FloatArray], FloatArray]] = []
            q = q_best.copy()
            step = spacing
            for _ in range(MAX_PROFILE_POINTS):
                if self.clock():
                    break
                target = q.copy()
                target[j] = (side[-1][0] if side else q_best[j]) + sign * step
                chi, q = self.point(target, j)
                self._note(chi, q, best)
                side.append((float(q[j]), chi, self.states(), q.copy()))
                delta = chi - best
                if delta > PROFILE_END * threshold:
                    break
                if delta < 0.25 * threshold:  # a flat profile: longer steps
                    step *= 2.0
            else:
                reached = reached and side[-1][1] - best > threshold
            if side and side[-1][1] - best <= threshold:
                reached = False
            # back inwards from the far end: a point keeps the lower χ² of the two walks
            chis = [s[1] for s in side]
            for k in range(len(side) - 2, -1, -1):
                if self.clock():
                    break
                q = side[k + 1][3].copy()
                q[j] = side[k][0]
                chi, q = self.point(q, j)
                self._note(chi, q, best)
                chis[k] = min(chis[k], chi)
            values.extend(s[0] for s in side)
            deltas.extend(c - best for c in chis)
        self.restore(centre)
        order = np.argsort(values)
        return (
            [values[i] for i in order],
            [deltas[i] for i in order],
            not reached,
        )


@dataclass(frozen=True, eq=False)
class _Final:
    """The final fit: shared unknowns, informing particles, χ², covariance, bootstrap."""

    q: FloatArray
    chi2: float
    inliers: BoolArray
    dof: int
    scale: float
    threshold: float
    cov: FloatArray
    blocks: Blocks
    boot: FloatArray | None
    free: tuple[int, ...]
    robust: FloatArray
    n_effective: FloatArray


def _robust(bl: Blocks, inliers: BoolArray, scale: float) -> tuple[FloatArray, FloatArray]:
    """The sandwich variance of each ratio over the informing particles, and each ratio's
    effective number of particles.

    With uᵢ = S⁻¹ tᵢ (S the summed Schur terms, tᵢ a particle's gradient in the shared
    unknowns with its state eliminated), the variance is n/(n-1) Σ (uᵢ - ū)², at least the
    curvature's ``scale`` × S⁻¹: a particle that the model fits no better than its noise but
    that pulls the ratios its own way (a chaotic track, an unmodelled motion) widens it.
    The shares wᵢ = (S⁻¹ Sᵢ S⁻¹)_jj of the information give n_eff = (Σ wᵢ)² / Σ wᵢ², the
    degrees of freedom (n_eff - 1) of the variance: a ratio that rests on a few particles
    gets Student's t of few degrees.
    """
    idx = np.flatnonzero(inliers)
    s_inv = np.linalg.pinv(bl.s[idx].sum(axis=0))
    u = bl.t[idx] @ s_inv  # s_inv is symmetric
    u -= u.mean(axis=0)
    n = len(idx)
    sandwich = n / max(n - 1, 1) * np.einsum("ki,ki->i", u, u)
    var = np.maximum(sandwich[:N_RATIOS], scale * np.diag(s_inv)[:N_RATIOS])
    share = np.einsum("ij,kjl,li->ki", s_inv, bl.s[idx], s_inv)[:, :N_RATIOS]
    n_eff = share.sum(axis=0) ** 2 / np.maximum(np.sum(share**2, axis=0), 1e-300)
    return var, n_eff


def _final_fit(
    groups: list[Group],
    base: RollerParameters,
    q: FloatArray,
    fitter: _Fitter,
    steps: list[float],
    say: Callable[[str], object],
) -> _Final:
    """The particles whose χ² is below its :data:`FINAL_QUANTILE` quantile inform the final
    fit (a particle fitted in a wrong basin biases the ratios); the noise scale, the shared
    unknowns' covariance and the bootstrap at its minimum."""
    settings = fitter.settings
    flat = particles_of(groups)
    n = np.array([p.n_residuals for p in flat], dtype=np.float64)
    chi = chi2_per_particle(groups, base, q, steps)
    informing = _informing(chi, n, settings.inlier_factor)
    q, _, _ = lm(
        groups,
        base,
        q,
        fitter.free,
        informing,
        max_iter=ROUND_ITERATIONS,
        deadline=fitter.clock,
        steps=steps,
    )
    chi = chi2_per_particle(groups, base, q, steps)
    dof_each = np.maximum(n - STATE_DIM - PROFILED_DIM, 1)
    inliers = chi <= chi2_dist.ppf(FINAL_QUANTILE, dof_each)
    if inliers.sum() < MIN_INFORMING:
        raise InputError(
            f"only {int(inliers.sum())} particle(s) of {len(flat)} are fitted within their noise "
            "at the best ratios: the model does not reproduce these tracks (check each "
            "recording's --frequency-hz, --field-mT, --frame-interval-s, --pixel-size-um and "
            "--y-axis)"
        )
    q, best, _ = lm(
        groups,
        base,
        q,
        fitter.free,
        inliers,
        max_iter=ROUND_ITERATIONS,
        deadline=fitter.clock,
        steps=steps,
    )
    dof = int(np.sum(n[inliers]) - (STATE_DIM + PROFILED_DIM) * inliers.sum() - len(fitter.free))
    scale = max(1.0, best / max(dof, 1))
    say(f"final fit: {int(inliers.sum())} particles, chi2/dof {best / max(dof, 1):.4g}")
    bl = blocks(linearise(groups, base, q, fitter.free, steps))
    info = np.einsum("k,kij->ij", inliers.astype(float), bl.s)
    boot = None
    if settings.n_bootstrap:
        rng = stream(settings.seed, CALIBRATION_BOOTSTRAP)
        boot = _bootstrap(bl.s, bl.t, inliers, settings.n_bootstrap, rng) + q[list(fitter.free)]
    cov = np.linalg.pinv(info) * scale
    robust, n_eff = _robust(bl, inliers, scale)
    return _Final(
        q,
        best,
        inliers,
        dof,
        scale,
        float(chi2_dist.ppf(CONFIDENCE, 1)) * scale,
        0.5 * (cov + cov.T),
        bl,
        boot,
        fitter.free,
        robust,
        n_eff,
    )


def _intervals(
    profile: _Profile, final: _Final, say: Callable[[str], object]
) -> tuple[list[RatioEstimate], list[str]]:
    """Each ratio's profile interval, widened to the bootstrap's where that is wider."""
    estimates, warnings = [], []
    q, boot, threshold = final.q, final.boot, final.threshold
    for j in range(N_RATIOS):
        sd = math.sqrt(max(final.cov[j, j], 1e-16))
        say(f"profile of {RATIO_NAMES[j]} (standard error {100 * sd:.3g} %)")
        values, deltas, unbounded = profile.walk(q, final.chi2, j, 0.5 * sd, threshold)
        v, d = np.array(values), np.array(deltas)
        d = d - float(d.min())  # a point below the minimum: the profile's own minimum is the best
        low, high = _crossings(v, d, threshold)
        n_eff = float(final.n_effective[j])
        half = float(t_dist.ppf((1 + CONFIDENCE) / 2, max(n_eff - 1.0, 1.0))) * math.sqrt(
            float(final.robust[j])
        )
        r_low, r_high = q[j] - half, q[j] + half
        if n_eff < MIN_EFFECTIVE_PARTICLES:
            warnings.append(
                f"{RATIO_NAMES[j]} rests on {n_eff:.2g} effective particle(s) (one or two tracks "
                "carry most of its information): its interval is wide; add longer tracks or more "
                "particles"
            )
        b_low = b_high = math.nan
        if boot is not None:
            b_low, b_high = np.quantile(boot[:, j], [(1 - CONFIDENCE) / 2, (1 + CONFIDENCE) / 2])
            if (b_high - b_low) > BOOTSTRAP_WARNING * (high - low):
                warnings.append(
                    f"{RATIO_NAMES[j]}: the bootstrap over particles gives an interval "
                    f"{(b_high - b_low) / (high - low):.3g} x wider than the profile's: the "
                    "particles scatter more than their noise says (a model error or noise "
                    "misjudged); the wider interval is reported"
                )
        estimates.append(
            RatioEstimate(
                name=RATIO_NAMES[j],
                value=float(np.exp(q[j])),
                low=float(np.exp(np.nanmin([low, b_low, r_low]))),
                high=float(np.exp(np.nanmax([high, b_high, r_high]))),
                profile_low=float(np.exp(low)),
                profile_high=float(np.exp(high)),
                bootstrap_low=float(np.exp(b_low)),
                bootstrap_high=float(np.exp(b_high)),
                robust_low=float(np.exp(r_low)),
                robust_high=float(np.exp(r_high)),
                effective_particles=n_eff,
                standard_error=sd,
                profile_values=[float(np.exp(x)) for x in v],
                profile_delta_chi2=[float(x) for x in d],
                bounded=unbounded,
            )
        )
        if unbounded:
            warnings.append(
                f"{RATIO_NAMES[j]}: the profile stays below the threshold at the end of its "
                "walk: the interval is wider than reported (the tracks hardly constrain it)"
            )
    return estimates, warnings


def _crossings(values: FloatArray, deltas: FloatArray, threshold: float) -> tuple[float, float]:
    """Where the profile first rises above ``threshold`` on each side of its minimum (linear
    interpolation); the profile's end where it does not."""
    i0 = int(np.argmin(deltas))
    low, high = float(values[0]), float(values[-1])
    for i in range(i0, 0, -1):
        if deltas[i - 1] > threshold >= deltas[i]:
            frac = (threshold - deltas[i]) / (deltas[i - 1] - deltas[i])
            low = float(values[i] + frac * (values[i - 1] - values[i]))
            break
    for i in range(i0, len(values) - 1):
        if deltas[i + 1] > threshold >= deltas[i]:
            frac = (threshold - deltas[i]) / (deltas[i + 1] - deltas[i])
            high = float(values[i] + frac * (values[i + 1] - values[i]))
            break
    return low, high


def _bootstrap(
    lin_blocks: FloatArray, t: FloatArray, inliers: BoolArray, n: int, rng: np.random.Generator
) -> FloatArray:
    """Shared unknowns (n, nf) re-estimated on resamples of the informing particles: one
    Gauss–Newton step of the resample's normal equations from the minimum."""
    idx = np.flatnonzero(inliers)
    out = np.empty((n, lin_blocks.shape[1]))
    for b in range(n):
        w = np.bincount(rng.integers(0, len(idx), len(idx)), minlength=len(idx)).astype(float)
        s = np.einsum("k,kij->ij", w, lin_blocks[idx])
        out[b] = -np.linalg.lstsq(s, w @ t[idx], rcond=None)[0]
    return out


def converge(
    recordings: list[Recording],
    settings: TracksCalibrationSettings,
    say: Callable[[str], object],
) -> _Fitter:
    """The ratio search (when most particles do not fit) and the rounds over the continuation
    windows: the shared unknowns and every state, from the mobilities the tracks were analysed
    with. The recordings' particles carry the states fitted; the returned fitter's ``q`` the
    log ratios and phase corrections."""
    fitter = _Fitter(recordings, settings, say)
    fractions = window_fractions(settings.window_fraction, settings.n_windows)
    for stage, fraction in enumerate(fractions):
        if fitter._check_clock():
            break
        if stage == 0 and settings.ratio_search and fitter.mostly_unfitted(fraction):
            fitter.search_ratios(fraction)
        fitter.rounds_at(stage, fraction, len(fractions))
        if stage == len(fractions) - 1 and fitter.scan_phases(fraction):
            fitter.rounds_at(stage, fraction, len(fractions))
    return fitter


def calibrate_from_tracks(
    tracks: Sequence[str | os.PathLike[str]],
    settings: TracksCalibrationSettings | None = None,
    *,
    progress: Callable[[str], object] | None = None,
    command: str | None = None,
) -> TracksCalibrationResult:
    """Fit μ_⊥/μ_r and μ̃_t/μ_r (and each fitted field phase) to tracked rollers, from the
    mobilities they were analysed with (module docstring).

    Parameters
    ----------
    tracks : sequence of path
        ``tracks --infer`` output directories (each with its frequency, field and orientation),
        analysed with the same radius and μ_r.
    settings : TracksCalibrationSettings, optional
    progress : callable, optional
        Called with a line per round and stage.
    command : str, optional
        The command line, recorded.

    Returns
    -------
    TracksCalibrationResult

    Raises
    ------
    InputError
        For a directory that is not a ``tracks --infer`` output, one recording given twice,
        or recordings analysed with different radii or μ_r.
    """
    start_time = time.perf_counter()
    settings = settings or TracksCalibrationSettings()
    say = progress or (lambda _m: None)
    recordings = read_recordings(list(tracks))
    outcomes: dict[tuple[int, int], str] = {}
    every = particles_of([Group(r.drive, r.particles) for r in recordings])
    if len(every) > settings.max_particles:
        keep = {p.key for p in sorted(every, key=lambda p: -len(p.index))[: settings.max_particles]}
        for r in recordings:
            for p in r.particles:
                if p.key not in keep:
                    outcomes[p.key] = f"beyond max_particles {settings.max_particles}"
            r.particles = [p for p in r.particles if p.key in keep]
    fitter = converge(recordings, settings, say)
    base = fitter.base
    groups = _windowed(recordings, settings.window_fraction)
    # one integration step per recording for the final fit and every profile point, so that
    # their χ² compare
    steps = margin_steps(groups, base, fitter.q)
    q = fitter.q
    for attempt in range(MAX_RESTARTS + 1):
        final = _final_fit(groups, base, q, fitter, steps, say)
        profile = _Profile(groups, base, fitter.free, final.inliers, steps, fitter.clock)
        # a better point within the threshold leaves the intervals valid (the other one
        # wider): only a minimum missed by more is worth a new final fit and profile
        profile.tolerance = max(1.0, final.threshold)
        estimates, warnings = _intervals(profile, final, say)
        if profile.better is None or attempt == MAX_RESTARTS or fitter._check_clock():
            break
        chi_better, q, states = profile.better
        profile.restore(states)
        say(
            f"a profile point fits better than the minimum (chi2 {chi_better:.7g} < "
            f"{final.chi2:.7g}): the final fit starts again from there"
        )
    q, best, inliers, boot, cov_shared = final.q, final.chi2, final.inliers, final.boot, final.cov
    dof, scale, bl = final.dof, final.scale, final.blocks
    threshold = final.threshold
    # the reported intervals (or the bootstrap, which also covers the phases) wider than the
    # curvature says: the covariance the states and phases carry is widened by as much (the
    # correlations kept)
    z = float(chi2_dist.ppf(CONFIDENCE, 1)) ** 0.5
    widen = [
        (math.log(e.high / e.low) / (2.0 * z)) ** 2 / max(cov_shared[j, j], 1e-300)
        for j, e in enumerate(estimates)
    ]
    if boot is not None:
        spread = np.var(boot, axis=0, ddof=1)
        widen.extend(spread / np.maximum(np.diag(cov_shared), 1e-300))
    cov_shared = cov_shared * max(1.0, float(np.max(widen)))
    phases = _phase_estimates(recordings, fitter, q, cov_shared)
    outcomes_final = _outcomes(groups, base, q, steps, inliers, bl, cov_shared, outcomes)
    for ph in phases:
        err = ph["phase_err_deg"]
        if ph["phase_source"] == "fitted" and not (
            isinstance(err, float) and err <= MAX_PHASE_ERROR_DEG
        ):
            warnings.append(
                f"the field phase of {ph['path']} is hardly constrained "
                f"({ph['phase_deg']:.4g} +/- {ph['phase_err_deg']:.2g} deg): its particles may "
                "sit in wrong basins; give --field-phase-deg to tracks where the phase is known, "
                "or record longer"
            )
    n_all = len(particles_of(groups))
    if int(inliers.sum()) < MIN_INFORMING_FRACTION * n_all:
        warnings.append(
            f"only {int(inliers.sum())} of {n_all} particles are fitted within their noise at the "
            "calibrated ratios: the ratios rest on a few particles and the fit may sit in a wrong "
            "basin; check each recording's phase (calibration.png, 'phases'), give "
            "--field-phase-deg where it is known, or add longer tracks"
        )
    if fitter.stopped:
        warnings.append(fitter.stopped)
    return TracksCalibrationResult(
        parameters=ratio_params(base, q),
        start=base,
        ratios=estimates,
        phases=phases,
        chi2=best,
        dof=dof,
        scale=scale,
        threshold=threshold,
        rounds=fitter.rounds,
        particles=outcomes_final,
        n_particles=len(particles_of(groups)) + len(outcomes),
        n_inliers=int(inliers.sum()),
        sources=[r.path for r in recordings],
        settings=settings,
        warnings=warnings,
        wall_time_s=time.perf_counter() - start_time,
        command=command,
        shared_names=[_shared_name(i, recordings) for i in fitter.free],
        shared_covariance=cov_shared.tolist(),
    )


def _shared_name(i: int, recordings: list[Recording]) -> str:
    if i < N_RATIOS:
        return f"ln {RATIO_NAMES[i]}"
    return f"phase correction [deg] of {recordings[i - N_RATIOS].path}"


def _phase_estimates(
    recordings: list[Recording], fitter: _Fitter, q: FloatArray, cov: FloatArray
) -> list[dict[str, object]]:
    out = []
    for g, r in enumerate(recordings):
        j = N_RATIOS + g
        err = 0.0
        if j in fitter.free:
            k = fitter.free.index(j)
            err = math.sqrt(max(cov[k, k], 0.0))
        out.append(
            {
                "path": r.path,
                "frequency_hz": r.drive.frequency_hz,
                "field_mT": r.drive.field_mT,
                "phase_source": "fitted" if r.phase_fitted else "given",
                "y_axis": r.y_axis,
                "table_digest": r.table_digest,
                "tracks_phase_deg": r.phase_deg,
                "phase_deg": float((r.phase_deg + q[j]) % 360.0),
                "phase_err_deg": err,
                "n_particles": len(r.particles),
            }
        )
    return out


def _outcomes(
    groups: list[Group],
    base: RollerParameters,
    q: FloatArray,
    steps: list[float],
    inliers: BoolArray,
    bl: Blocks,
    cov_shared: FloatArray,
    dropped: dict[tuple[int, int], str],
) -> list[ParticleOutcome]:
    """Each particle's fit, its state with standard errors that include the shared unknowns'
    uncertainty, and why it was left out.

    A state's covariance is the block of the inverse joint normal matrix,
    s_i² H⁻¹ + H⁻¹ C Σ_q Cᵀ H⁻¹ (H = AᵀA and C = AᵀB of the particle, Σ_q the shared
    unknowns' covariance, s_i² = max(1, its χ²/dof)).
    """
    chi = chi2_per_particle(groups, base, q, steps)
    owner = [gi for gi, g in enumerate(groups) for _ in g.particles]
    out = []
    for i, p in enumerate(particles_of(groups)):
        dof = max(p.n_residuals - STATE_DIM - PROFILED_DIM, 1)
        h, c = bl.h[i], bl.c[i]
        columns: dict[str, float] = {}
        if h is not None and c is not None:
            h_inv = np.linalg.inv(h)
            cov = h_inv * max(1.0, chi[i] / dof) + h_inv @ c @ cov_shared @ c.T @ h_inv
            phase = p.phase_deg + float(q[N_RATIOS + owner[i]])
            columns = state_columns(
                Fit(p.theta.copy(), phase, cov, 0.0, 0.0, len(p.index), 0, "ok")
            )
        reason = None
        if not np.isfinite(chi[i]):
            reason = "the model cannot be evaluated at its state"
        elif not inliers[i]:
            reason = (
                f"chi2/dof {chi[i] / dof:.3g} at the best ratios, above the "
                f"{100 * FINAL_QUANTILE:g} % quantile of its distribution: the model does not "
                "fit it within its noise (a wrong basin, a broken track or another motion)"
            )
        out.append(
            ParticleOutcome(
                recording=p.key[0],
                particle=p.key[1],
                chi2=float(chi[i]),
                n=p.n_residuals,
                chi2_per_dof=float(chi[i] / dof),
                informs=bool(inliers[i]),
                reason=reason,
                state=columns,
            )
        )
    for (rec, particle), reason in dropped.items():
        out.append(ParticleOutcome(rec, particle, math.nan, 0, math.nan, False, reason, {}))
    return out
