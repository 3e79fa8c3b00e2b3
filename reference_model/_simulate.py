"""Batch simulation: chunking, threads, labels and the result objects."""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _kernels
from ._errors import InputError
from ._initial import FloatArray, InitialConditions, IntArray
from ._labels import classify
from ._modes import SPEED_AMPLITUDE_UM_S, STOP_SPEED_UM_S, classify_modes, dead_band
from ._parameters import (
    LABEL_NAMES,
    MAX_STEPS_PER_SAMPLE,
    RollerParameters,
    SimulationSettings,
    steps_per_sample,
)
from ._schema import MT_PER_T, TRAJECTORY_COLUMNS, UM_PER_M

#: Largest rotation bound |Ω| dt [rad] of a roller per RK4 step: beyond it labels change with
#: dt (measured by ``bench/rk4_guard.py``, docs/robustness.md); :func:`simulate` refuses more.
RK4_MAX_ROTATION = 1.0
#: The same for the rotate–project scheme (its Taylor sine and cosine need |Ω| dt <= 1).
PAPER_MAX_ROTATION = 1.0

#: Rollers per kernel call: a chunk's working set (≈ 20 arrays) stays in the L2 cache.
DEFAULT_CHUNK_SIZE = 2048


@dataclass(frozen=True, eq=False)
class Trajectories:
    """Time series of a subset of rollers (SI units).

    Attributes
    ----------
    roller_id : ndarray of int64, shape (K,)
    t_s : ndarray, shape (S,)
        Sample times [s], from 0 to T.
    data : ndarray, shape (K, S, 11)
        Per sample the columns of :data:`TRAJECTORY_COLUMNS`: position from the start [m],
        velocity [m/s], moment [A m²], field [T] and its time derivative [T/s].
    mean_turning_deg : ndarray, shape (K,), or None
        θ̄ of each roller as the recording kernel computed it [deg] (the same arithmetic as
        the ``mean_turning_deg`` of :class:`~reference_model.SimulationResult`, so equal to it bit for bit).
    mean_speed_m_s : ndarray, shape (K,), or None
        Mean speed over the label samples, as the recording kernel computed it [m/s].
    features : ndarray, shape (K, 7), or None
        The streamed shape features (:data:`~reference_model.FEATURE_COLUMNS`, SI), as the
        recording kernel computed them (equal to :class:`SimulationResult`'s bit for bit).
    """

    roller_id: IntArray
    t_s: FloatArray
    data: FloatArray
    mean_turning_deg: FloatArray | None = None
    mean_speed_m_s: FloatArray | None = None
    features: FloatArray | None = None

    def column(self, name: str) -> FloatArray:
        """One column of :data:`TRAJECTORY_COLUMNS`, shape (K, S)."""
        return self.data[:, :, TRAJECTORY_COLUMNS.index(name)]

    @property
    def position_m(self) -> FloatArray:
        """Position relative to the start, shape (K, S, 2) [m]."""
        return self.data[:, :, 0:2]

    @property
    def velocity_m_s(self) -> FloatArray:
        """Velocity, shape (K, S, 2) [m/s]."""
        return self.data[:, :, 2:4]

    @property
    def moment_Am2(self) -> FloatArray:
        """Magnetic moment, shape (K, S, 3) [A m²]."""
        return self.data[:, :, 4:7]

    @property
    def field_T(self) -> FloatArray:
        """Field, shape (K, S, 2) [T]."""
        return self.data[:, :, 7:9]

    @property
    def field_rate_T_s(self) -> FloatArray:
        """dB/dt, shape (K, S, 2) [T/s]."""
        return self.data[:, :, 9:11]


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """Per-roller outcome of :func:`simulate`, in the order of the initial conditions.

    Attributes
    ----------
    initial : InitialConditions
    mean_turning_deg : ndarray, shape (N,)
        Mean signed turning angle θ̄ between consecutive label samples [deg]; > 0 is CCW.
    label : ndarray of int8, shape (N,)
        :class:`~reference_model.Label` codes.
    mean_speed_m_s : ndarray, shape (N,)
        Mean speed over the label samples [m/s].
    trajectories : Trajectories or None
        Time series of the rollers asked for with ``keep``.
    m_on_Am2 : ndarray, shape (N, 3), or None
        The moment when the electric field comes on (t = 0) [A m²]: the drawn one relaxed by
        the pre-alignment (``SimulationSettings.prealign_s``); ``None`` without one, where it
        is ``initial.m0_Am2`` (see :attr:`moment_on_Am2`).
    features : ndarray, shape (N, 7), or None
        The shape features streamed over the label samples
        (:data:`~reference_model.FEATURE_COLUMNS`, SI; docs/modes.md).
    mode : ndarray of int8, shape (N,), or None
        Mode codes (:data:`~reference_model.MODE_NAMES`) that
        :func:`~reference_model.classify_modes` gives them.
    settings : SimulationSettings or None
        The settings simulated (the field periods of the features are f T).
    """

    initial: InitialConditions
    mean_turning_deg: FloatArray
    label: NDArray[np.int8]
    mean_speed_m_s: FloatArray
    trajectories: Trajectories | None
    m_on_Am2: FloatArray | None = None
    features: FloatArray | None = None
    mode: NDArray[np.int8] | None = None
    settings: SimulationSettings | None = None

    @property
    def moment_on_Am2(self) -> FloatArray:
        """The moment when the electric field comes on [A m²], shape (N, 3)."""
        return self.initial.m0_Am2 if self.m_on_Am2 is None else self.m_on_Am2

    @property
    def label_names(self) -> NDArray[np.str_]:
        """Labels as strings (``regular`` | ``anomalous`` | ``straight``), shape (N,)."""
        return np.asarray(LABEL_NAMES, dtype=object)[self.label]


def default_threads() -> int:
    """Cores available to this process."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def simulate(
    initial: InitialConditions,
    params: RollerParameters | None = None,
    settings: SimulationSettings | None = None,
    *,
    keep: ArrayLike | None = None,
    trajectory_interval_s: float | None = None,
    n_threads: int | None = None,
    chunk_size: int = DEFAULT_CHUNK_SIZE,
    progress: Callable[[int], object] | None = None,
) -> SimulationResult:
    """Simulate independent rollers in a clockwise rotating field and label their motion.

    Parameters
    ----------
    initial : InitialConditions
        N rollers; each has its own frequency and field magnitude.
    params : RollerParameters, optional
        Model parameters (defaults: docs/model.md).
    settings : SimulationSettings, optional
        Scheme, dt, duration and label sampling.
    keep : array_like of int, optional
        Roller ids whose trajectories are returned.
    trajectory_interval_s : float, optional
        Interval of the kept trajectories [s], a multiple of dt; defaults to the label interval.
    n_threads : int, optional
        Worker threads (default: all cores). Results do not depend on it.
    chunk_size : int
        Rollers per kernel call. Results do not depend on it.
    progress : callable, optional
        Called with the number of rollers finished after each chunk.

    Returns
    -------
    SimulationResult
    """
    params = params or RollerParameters()
    settings = settings or SimulationSettings()
    check_field(initial, params)
    if chunk_size < 1:
        raise InputError("chunk_size must be >= 1")
    n_threads = default_threads() if n_threads is None else n_threads
    if n_threads < 1:
        raise InputError("n_threads must be >= 1")
    n = len(initial)
    h = settings.dt
    sps = settings.steps_per_sample
    n_samples = settings.n_samples

    paper = settings.scheme == "paper"
    m0, u0, v0, field, omega, ca, sa = _prepare(initial, params, settings)
    theta = np.empty(n)
    speed = np.empty(n)
    features = np.empty((n, _kernels.N_FEATURES))
    n_whole = whole_period_intervals(initial.frequency_hz, settings)
    interval, speed_amp, stop_speed = _shape_arguments(settings)
    bend = dead_band(initial.frequency_hz, interval)
    coeffs = (params.c, params.g, params.mu_perp)
    pre = settings.prealign_steps
    if pre:
        m0 = m0.copy()  # becomes the moment at t = 0, chunk by chunk
        cw0, sw0, pca, psa, pre_h = _prealign_inputs(omega, settings)

    def run(sl: slice) -> int:
        if pre:
            _kernels.prealign(
                paper,
                m0[sl],
                field[sl],
                cw0[sl],
                sw0[sl],
                pca[sl],
                psa[sl],
                pre_h,
                pre,
                *coeffs,
            )
        _kernels.labels(
            paper,
            m0[sl],
            u0[sl],
            v0[sl],
            field[sl],
            ca[sl],
            sa[sl],
            h,
            sps,
            n_samples,
            *coeffs,
            theta[sl],
            speed[sl],
            n_whole[sl],
            interval,
            bend[sl],
            speed_amp,
            stop_speed,
            features[sl],
        )
        return sl.stop - sl.start

    slices = [slice(i, min(i + chunk_size, n)) for i in range(0, n, chunk_size)]
    with ThreadPoolExecutor(max_workers=max(1, min(n_threads, len(slices)))) as pool:
        try:
            for future in as_completed([pool.submit(run, sl) for sl in slices]):
                done = future.result()
                if progress is not None:
                    progress(done)
        except BaseException:  # Ctrl-C, SIGTERM: drop the queued chunks, do not wait for
            pool.shutdown(wait=False, cancel_futures=True)  # the running ones to return
            raise

    _check_finite(initial, theta, speed)
    label = classify(theta, settings.label_threshold_deg)
    mode = classify_modes(
        features, theta, label, initial.frequency_hz, settings.duration_s, n_samples - 1
    )
    trajectories = None
    if keep is not None:
        idx = _positions(initial.roller_id, np.asarray(keep, np.int64).reshape(-1))
        trajectories = simulate_trajectories(
            initial.take(idx), params, settings, trajectory_interval_s=trajectory_interval_s
        )
    return SimulationResult(
        initial=initial,
        mean_turning_deg=theta,
        label=label,
        mean_speed_m_s=speed,
        trajectories=trajectories,
        m_on_Am2=m0 if pre else None,
        features=features,
        mode=mode,
        settings=settings,
    )


def whole_period_intervals(frequency_hz: ArrayLike, settings: SimulationSettings) -> IntArray:
    """Label sample intervals inside the whole field periods of each roller, shape (N,).

    The largest whole number of periods 1/f in the duration, in sample intervals (rounded);
    all of them where the duration holds no whole period (or f = 0).
    """
    f = np.asarray(frequency_hz, dtype=np.float64)
    total = settings.n_samples - 1
    with np.errstate(divide="ignore", invalid="ignore"):
        periods = np.floor(f * settings.duration_s * (1.0 + 1e-12))
        whole = np.rint(periods / f / settings.sample_interval_s)
    whole = np.where((periods >= 1) & np.isfinite(whole), whole, total)
    return np.clip(whole, 1, total).astype(np.int64)


def _shape_arguments(settings: SimulationSettings) -> tuple[float, float, float]:
    """The kernels' shape-feature constants in SI: Δt_s [s], the speed-minimum amplitude and
    the stop speed [m/s]."""
    return (
        settings.sample_interval_s,
        SPEED_AMPLITUDE_UM_S / UM_PER_M,
        STOP_SPEED_UM_S / UM_PER_M,
    )


def _prealign_inputs(
    omega: FloatArray, settings: SimulationSettings
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float]:
    """The pre-alignment's kernel inputs: the field's phase (cos, sin) at t = -T_pre, the
    cos and sin of its rotation per kernel sub-step, and the step h = T_pre / n [s]."""
    t = settings.prealign_s
    h = t / settings.prealign_steps
    phase = omega * (h if settings.scheme == "paper" else 0.5 * h)
    # B(t) = B0 (cos ωt, -sin ωt) at t = -T_pre: (cos ωt, sin ωt) = (cos ωT, -sin ωT)
    return np.cos(omega * t), -np.sin(omega * t), np.cos(phase), np.sin(phase), h


def prealign(
    initial: InitialConditions,
    params: RollerParameters | None = None,
    settings: SimulationSettings | None = None,
) -> FloatArray:
    """The moments when the electric field comes on, after ``settings.prealign_s`` of the
    field alone (:class:`SimulationSettings`), shape (N, 3) [A m²].

    Over t in [-T_pre, 0] there is no Quincke rolling (v_e = 0): Ω = (μ_r T_m,x, μ_r T_m,y,
    μ_⊥ T_m,z) with T_m = m × B and dm/dt = Ω × m, integrated with the scheme of ``settings``
    in the fewest equal steps of at most dt. For μ_r = μ_⊥ = μ this is dm/dt = μ (m × B) × m,
    a relaxation of m towards the turning field on the time scale 1 / (μ ‖m‖ B0). The same
    arithmetic as :func:`simulate`, so its ``m_on_Am2`` equals this bit for bit.
    """
    params = params or RollerParameters()
    settings = settings or SimulationSettings()
    check_field(initial, params)
    m0, _, _, field, omega, _, _ = _prepare(initial, params, settings)
    m = m0.copy()
    if settings.prealign_steps:
        cw, sw, ca, sa, h = _prealign_inputs(omega, settings)
        _kernels.prealign(
            settings.scheme == "paper",
            m,
            field,
            cw,
            sw,
            ca,
            sa,
            h,
            settings.prealign_steps,
            params.c,
            params.g,
            params.mu_perp,
        )
    return m


def check_field(initial: InitialConditions, params: RollerParameters) -> None:
    """Refuse rollers whose field differs from ``params.field_T`` when that is set.

    Each roller's field is ``initial.field_mT``; a field in the parameters is a claim about
    the rollers, checked here rather than silently ignored.
    """
    if params.field_T is None or len(initial) == 0:
        return
    wanted = params.field_T * MT_PER_T
    other = initial.field_mT[~np.isclose(initial.field_mT, wanted, rtol=1e-12, atol=0.0)]
    if len(other):
        raise InputError(
            f"params.field_T is {wanted:g} mT but {len(other)} roller(s) have another field "
            f"(e.g. {other[0]:g} mT); the field of each roller is InitialConditions.field_mT "
            "(leave field_T as None to use them)"
        )


def _check_finite(initial: InitialConditions, theta: FloatArray, speed: FloatArray) -> None:
    """A roller whose result is not finite is an error, never a label."""
    bad = ~(np.isfinite(theta) & np.isfinite(speed))
    if bad.any():
        ids = initial.roller_id[bad][:5].tolist()
        raise InputError(
            f"the simulation of {int(bad.sum())} roller(s), e.g. {ids}, gave non-finite values "
            "(initial values or parameters out of range)"
        )


def _positions(roller_id: IntArray, wanted: IntArray) -> IntArray:
    """Positions of the ``wanted`` ids in ``roller_id``; raises on unknown ids."""
    where = {rid: i for i, rid in enumerate(roller_id.tolist())}
    missing = [rid for rid in wanted.tolist() if rid not in where]
    if missing:
        raise InputError(f"keep names unknown roller ids, e.g. {missing[:5]}")
    return np.array([where[rid] for rid in wanted.tolist()], dtype=np.int64)


def _prepare(
    initial: InitialConditions, params: RollerParameters, settings: SimulationSettings
) -> tuple[FloatArray, ...]:
    """Kernel inputs in SI: m0, u0 = (cos ψ, sin ψ), v0, B0, ω and the cos and sin of the
    field's rotation per kernel sub-step (ω dt / 2 for RK4, ω dt for rotate–project).

    Element-wise, so a roller's inputs do not depend on the batch it is in.
    """
    psi = np.radians(initial.psi_deg)
    u0 = np.column_stack((np.cos(psi), np.sin(psi)))
    omega = 2.0 * np.pi * initial.frequency_hz
    m0 = np.ascontiguousarray(initial.m0_Am2)
    v0 = initial.v0_um_s / UM_PER_M
    field = initial.field_mT / MT_PER_T
    dt = settings.dt
    check_step(initial, params, settings)
    phase = omega * (dt if settings.scheme == "paper" else 0.5 * dt)
    return m0, u0, v0, field, omega, np.cos(phase), np.sin(phase)


def rotation_per_step(
    initial: InitialConditions, params: RollerParameters, dt: float
) -> FloatArray:
    """Upper bound of what turns in one step [rad], shape (N,): each roller's rotation
    |Ω| dt, or the field's own ω dt where that is larger (a field that turns by more than the
    step can resolve is as wrong as a roller that does).

    ``inf`` where m0, v0, the field or its frequency are so large that the rate overflows.
    """
    roller = _kernels.rotation_per_step(
        initial.v0_um_s / UM_PER_M,
        initial.field_mT / MT_PER_T,
        initial.m0_Am2,
        params.c,
        params.g,
        params.mu_perp,
        dt,
    )
    with np.errstate(over="ignore"):
        field = 2.0 * np.pi * initial.frequency_hz * dt
    return np.maximum(roller, field)


def check_step(
    initial: InitialConditions,
    params: RollerParameters,
    settings: SimulationSettings,
    *,
    name: str | None = None,
) -> None:
    """Refuse a step that turns some roller by more than the scheme's bound
    (``RK4_MAX_ROTATION``, ``PAPER_MAX_ROTATION``), naming the largest step that
    would do, or rollers whose rotation rate is not even finite. :func:`simulate` calls it;
    call it first to check a campaign before simulating (``name`` replaces "roller N" in the
    message).

    Raises
    ------
    ValueError
        With the reason and the step to use.
    """
    dt = settings.dt
    rotation = rotation_per_step(initial, params, dt)
    if not np.all(np.isfinite(rotation)):
        ids = initial.roller_id[~np.isfinite(rotation)][:5].tolist()
        raise InputError(
            f"roller(s) {ids}: m0, v0 or the field are too large to simulate "
            "(the rotation rate is not a finite number)"
        )
    worst = float(np.max(rotation, initial=0.0))
    limit = _limit(settings)
    if worst <= limit:
        return
    interval = settings.sample_interval_s
    k = _steps_needed(worst, dt, limit, interval)
    where = name or f"roller {initial.roller_id[int(np.argmax(rotation))]}"
    if k > MAX_STEPS_PER_SAMPLE:
        raise InputError(
            f"{where} turns at up to {worst / dt:.3g} rad/s, too fast to simulate: check m0, "
            "v0, the field, its frequency and the mobilities"
        )
    raise InputError(
        f"dt {dt:g} s is too large for the {settings.scheme} scheme with these parameters: "
        f"{where} may turn by {worst:.3g} rad per step (at most {limit:g}, beyond which "
        f"labels depend on dt); use dt {interval / k:.7g} s (= {interval:g} s / {k}) or smaller"
    )


def _limit(settings: SimulationSettings) -> float:
    return PAPER_MAX_ROTATION if settings.scheme == "paper" else RK4_MAX_ROTATION


def _steps_needed(worst: float, dt: float, limit: float, interval: float) -> int:
    """Steps per sample interval so that a rotation of ``worst`` at ``dt`` becomes <= limit."""
    return max(1, math.ceil(interval / (dt * limit / worst) * (1.0 + 1e-12)))


def largest_stable_dt(
    initial: InitialConditions, params: RollerParameters, settings: SimulationSettings
) -> float:
    """The largest step <= ``settings.dt`` that divides the label interval and that
    :func:`check_step` accepts for these rollers [s] (for sweeps far from the default
    parameters: ``SimulationSettings(dt_s=largest_stable_dt(...))``).

    Raises
    ------
    ValueError
        For rollers that turn too fast to simulate at all.
    """
    interval = settings.sample_interval_s
    rotation = rotation_per_step(initial, params, interval)
    worst = float(np.max(rotation, initial=0.0))
    k = max(settings.steps_per_sample, _steps_needed(worst, interval, _limit(settings), interval))
    dt = interval / k
    check_step(initial, params, dataclasses.replace(settings, dt_s=dt))
    return dt


def stable_settings(
    initial: InitialConditions, params: RollerParameters, settings: SimulationSettings
) -> SimulationSettings:
    """``settings`` with the step reduced, where needed, to :func:`largest_stable_dt` for
    these rollers: for callers that simulate parameters far from the defaults (calibration,
    shooting fits). The step depends on all of ``initial``, so call it once per set of rollers
    that must share a step, never per chunk.
    """
    dt = largest_stable_dt(initial, params, settings)
    return settings if dt == settings.dt else dataclasses.replace(settings, dt_s=dt)


def simulate_trajectories(
    initial: InitialConditions,
    params: RollerParameters | None = None,
    settings: SimulationSettings | None = None,
    *,
    trajectory_interval_s: float | None = None,
) -> Trajectories:
    """Full time series of (a few) rollers, with the same arithmetic as :func:`simulate`.

    Parameters
    ----------
    initial : InitialConditions
        The rollers to record (one at a time: meant for tens to thousands of rollers).
    params, settings :
        As in :func:`simulate`.
    trajectory_interval_s : float, optional
        Interval of the rows [s], a multiple of dt; defaults to the label interval.

    Returns
    -------
    Trajectories
        Positions start at (0, 0).
    """
    params = params or RollerParameters()
    settings = settings or SimulationSettings()
    check_field(initial, params)
    h = settings.dt
    sps = settings.steps_per_sample
    n_samples = settings.n_samples
    record_every = steps_per_sample(trajectory_interval_s or settings.sample_interval_s, h)
    n_steps = (n_samples - 1) * sps
    if n_steps % record_every:
        raise InputError("the duration must be a whole multiple of the trajectory interval")
    n_rows = n_steps // record_every + 1
    k = len(initial)
    m0, u0, v0, field, omega, ca, sa = _prepare(initial, params, settings)
    if settings.prealign_steps:
        m0 = prealign(initial, params, settings)
    traj = np.empty((k, n_rows, _kernels.N_TRAJECTORY_COLUMNS))
    theta = np.empty(k)
    speed = np.empty(k)
    features = np.empty((k, _kernels.N_FEATURES))
    n_whole = whole_period_intervals(initial.frequency_hz, settings)
    interval, speed_amp, stop_speed = _shape_arguments(settings)
    _kernels.record(
        settings.scheme == "paper",
        m0,
        u0,
        v0,
        field,
        omega,
        ca,
        sa,
        h,
        sps,
        n_samples,
        record_every,
        params.c,
        params.g,
        params.mu_perp,
        theta,
        speed,
        traj,
        n_whole,
        interval,
        dead_band(initial.frequency_hz, interval),
        speed_amp,
        stop_speed,
        features,
    )
    t_s = np.arange(n_rows, dtype=np.float64) * (record_every * h)
    return Trajectories(
        roller_id=initial.roller_id.copy(),
        t_s=t_s,
        data=traj,
        mean_turning_deg=theta,
        mean_speed_m_s=speed,
        features=features,
    )
