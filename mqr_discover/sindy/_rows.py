"""Regression rows of SINDy: the weak form (test-function integrals, pysindy's
``WeakPDELibrary``) or the strong form (pysindy's differentiation), and the checks of the
trajectories they are built from."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pysindy.utils import AxesArray

from reference_model import InputError

from ._library import INPUTS, STATE, MonomialLibrary
from ._regression import expected_warnings
from ._settings import SindySettings

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

try:  # pysindy's own category (private module in pysindy 2.1)
    from pysindy.utils._axes import AxesWarning
except ImportError:  # pragma: no cover - a later pysindy
    AxesWarning = SyntaxWarning  # its base class in pysindy 2.1

#: pysindy's ``WeakPDELibrary`` labelling axes of a 1-D intermediate array.
WEAK_EXPECTED: tuple[tuple[type[Warning], str], ...] = (
    (AxesWarning, r"\d+ axes labeled for array with \d+ axes"),
)


def estimate_noise(x: Sequence[FloatArray]) -> FloatArray:
    """Noise of each column as a fraction of its standard deviation, from 4th differences.

    For white noise of variance σ², the 4th difference has variance 70 σ²; a smooth signal
    sampled finely contributes (ω Δt)^4 of its amplitude. The median absolute deviation keeps
    the estimate robust to fast transients.

    Parameters
    ----------
    x : sequence of ndarray, each (n_samples, n_vars)

    Returns
    -------
    ndarray, shape (n_vars,)
    """
    d4 = np.concatenate([np.diff(xi, n=4, axis=0) for xi in x if len(xi) > 4])
    sigma = 1.4826 * np.median(np.abs(d4), axis=0) / np.sqrt(70.0)
    std = np.concatenate(x).std(axis=0)
    return sigma / np.where(std > 0, std, 1.0)


def validate(
    z: Sequence[FloatArray], t: Sequence[FloatArray], st: SindySettings
) -> tuple[list[FloatArray], list[FloatArray]]:
    """The trajectories as float arrays, checked: shapes, finite values, even sampling."""
    if len(z) != len(t):
        raise InputError("z and t must hold the same number of trajectories")
    if len(z) < 2:
        raise InputError(f"SINDy needs at least 2 trajectories, got {len(z)}")
    need = max(st.savgol_window, st.fd_order + 1) + 2 * (st.savgol_window // 2 + 1) + 1
    zz, tt = [], []
    for k, (zi, ti) in enumerate(zip(z, t, strict=True)):
        zi = np.asarray(zi, dtype=np.float64)
        ti = np.asarray(ti, dtype=np.float64)
        if zi.ndim != 2 or zi.shape[1] != len(STATE) + len(INPUTS):
            raise InputError(f"trajectory {k}: shape must be (n, 9), got {zi.shape}")
        if ti.shape != (len(zi),):
            raise InputError(f"trajectory {k}: t must have one time per sample")
        if len(ti) < need:
            raise InputError(f"trajectory {k}: at least {need} samples are needed, got {len(ti)}")
        if not (np.all(np.isfinite(zi)) and np.all(np.isfinite(ti))):
            raise InputError(f"trajectory {k}: non-finite values")
        dt = np.diff(ti)
        if np.any(dt <= 0) or np.ptp(dt) > 1e-6 * dt.mean():
            raise InputError(f"trajectory {k}: sample times must be increasing and evenly spaced")
        zz.append(zi)
        tt.append(ti)
    return zz, tt


@dataclass(frozen=True)
class WeakWindow:
    """The test-function window used: half-width [s] and in samples, and whether it had to be
    shortened to fit the trajectories."""

    half_width_s: float
    samples_per_window: int
    shortened: bool


def weak_window(t: Sequence[FloatArray], st: SindySettings) -> WeakWindow:
    """Half-width of the windows: ``weak_half_width_s``, or ``weak_half_width_samples``
    sampling intervals; shortened to 45 % of the shortest trajectory if that is longer."""
    dt = min(float(ti[1] - ti[0]) for ti in t)
    span = min(float(ti[-1] - ti[0]) for ti in t)
    want = st.weak_half_width_s
    if want is None:
        want = st.weak_half_width_samples * dt
    shortened = not 2 * want < span
    half = 0.45 * span if shortened else want
    return WeakWindow(half, int(np.floor(2 * half / dt + 1e-9)) + 1, shortened)


def weak_rows(
    exponents: IntArray,
    z: list[FloatArray],
    t: list[FloatArray],
    st: SindySettings,
    window: WeakWindow,
    random_state: int | np.random.SeedSequence,
) -> tuple[list[FloatArray], list[FloatArray], list[tuple[FloatArray, FloatArray]]]:
    """Weak-form rows of each trajectory with pysindy's ``WeakPDELibrary``.

    Returns, per trajectory, the integrals of every monomial against the test functions
    (``weak_subdomains`` rows), the rates integrated by parts, ``-∫ φ' x dt``, and the
    library as matrices (:func:`weak_operators`, shared by trajectories of one grid). One library
    (one set of windows, drawn from numpy's global generator, seeded here and restored) serves
    every trajectory with the same time grid.
    """
    import pysindy as ps

    n_state = len(STATE)
    if isinstance(random_state, np.random.SeedSequence):
        seq = random_state
    else:
        seq = np.random.SeedSequence(int(random_state))
    # A child of the seed that does not touch the caller's SeedSequence (no spawn()).
    child = np.random.SeedSequence(seq.entropy, spawn_key=(*seq.spawn_key, 0x3EA6))
    seed_int = int(child.generate_state(1)[0] % 2**31)
    libs: dict[tuple[int, float], Any] = {}
    operators: dict[tuple[int, float], tuple[FloatArray, FloatArray]] = {}
    ops: list[tuple[FloatArray, FloatArray]] = []
    saved = np.random.get_state()  # noqa: NPY002  (pysindy draws from the global generator)
    thetas, rates = [], []
    try:
        np.random.seed(seed_int)  # noqa: NPY002
        for zi, ti in zip(z, t, strict=True):
            key = (len(ti), round(float(ti[1] - ti[0]), 12))
            x = AxesArray(zi, {"ax_sample": 0, "ax_coord": 1})
            with expected_warnings(WEAK_EXPECTED):
                if key not in libs:
                    libs[key] = ps.WeakPDELibrary(
                        function_library=MonomialLibrary(exponents),
                        spatiotemporal_grid=ti - ti[0],
                        K=st.weak_subdomains,
                        H_xt=window.half_width_s,
                        p=st.weak_p,
                    ).fit([x])
                lib = libs[key]
                thetas.append(np.asarray(lib.transform([x])[0]))
                rates.append(np.asarray(lib.convert_u_dot_integral(x[:, :n_state])))
                if key not in operators:
                    operators[key] = weak_operators(lib, len(ti))
                ops.append(operators[key])
    finally:
        np.random.set_state(saved)  # noqa: NPY002
    return thetas, rates, ops


def weak_operators(lib: Any, n_samples: int) -> tuple[FloatArray, FloatArray]:
    """The fitted ``WeakPDELibrary`` of one time grid as two matrices, shape (K, n_samples):
    ``W`` with ``W @ f`` the integrals of sampled functions ``f`` against the test functions
    (the library's rows), and ``D`` with ``D @ x`` the rates integrated by parts, ``-∫ φ' x dt``
    (the library is linear in the sampled values: both are exact)."""
    k = lib.K
    w = np.zeros((k, n_samples))
    d = np.zeros((k, n_samples))
    for i in range(k):
        (idx,) = lib.inds_k[i]
        w[i, idx] = np.asarray(lib.fullweights0[i])
        d[i, idx] = -np.asarray(lib.fulltweights[i])
    return w, d


def strong_rows(
    z: list[FloatArray], t: list[FloatArray], st: SindySettings, noise_estimate: FloatArray
) -> tuple[str, list[FloatArray], list[FloatArray]]:
    """Per trajectory the library inputs (smoothed states, inputs) and the derivatives, with
    the differentiation used (``auto`` resolved)."""
    import pysindy as ps

    n_state = len(STATE)
    method = st.differentiation
    if method == "auto":
        method = (
            "savgol" if float(noise_estimate.max()) > st.auto_noise_level else "finite_difference"
        )
    if method == "savgol":
        diff: Any = ps.SmoothedFiniteDifference(
            smoother_kws={"window_length": st.savgol_window, "polyorder": st.savgol_polyorder}
        )
        trim = st.savgol_window // 2 + 1
    else:
        diff = ps.FiniteDifference(order=st.fd_order)
        trim = st.fd_order // 2 + 1
    rows_x, rows_y = [], []
    for zi, ti in zip(z, t, strict=True):
        dx = np.asarray(diff(zi[:, :n_state], t=ti))  # no warning is expected here
        xs = np.asarray(getattr(diff, "smoothed_x_", zi[:, :n_state]))
        sl = slice(trim, len(ti) - trim)
        rows_x.append(np.hstack([xs[sl], zi[sl, n_state:]]))
        rows_y.append(dx[sl])
    return method, rows_x, rows_y
