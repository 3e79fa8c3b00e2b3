"""What the data can check about themselves before a fit: each check refuses, in one line that
names the roller and the column, input that would otherwise be fitted silently and wrongly.

- every roller of ``trajectories.parquet`` has a row in ``rollers.parquet``;
- ``t_s`` evenly spaced, at the manifest's interval, and in seconds (the B columns must turn
  at ``frequency_hz`` per second of ``t_s``);
- ``Bx_mT, By_mT`` are the documented field B0 (cos 2πft, −sin 2πft) with the roller's
  ``field_mT`` and ``frequency_hz``;
- ``dBx_mT_s, dBy_mT_s`` integrate to the change of B between samples;
- ‖m‖ is conserved along each trajectory and agrees with ``m0_norm_Am2``;
- moments and speeds are of the size of the design's ranges (within a factor 10 or 100);
- no state variable is constant along every trajectory, and no trajectory has a constant
  state (the model turns every moment and velocity: a constant signal identifies nothing).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import InputError, rotating_field

FloatArray = NDArray[np.float64]

#: Relative tolerance on the field's magnitude and on its frequency.
FIELD_RTOL = 1e-2
#: Largest deviation of B from the documented rotating field, as a fraction of B0.
PHASE_RTOL = 2e-2
#: Tolerance on the ratio of the integrated dB/dt to the change of B, on top of the
#: trapezoid rule's own bias for a rotating field at that sampling.
RATE_RTOL = 0.05
#: Largest drift of ‖m‖ along a trajectory (fraction), on top of 5 standard errors of noise.
NORM_DRIFT = 0.05
#: Largest mismatch of ‖m‖ with ``m0_norm_Am2`` (fraction).
NORM_RTOL = 0.1
#: A signal whose range along a trajectory is at most this fraction of its largest magnitude
#: is constant (rounding of a written constant, not motion).
CONSTANT_RTOL = 1e-9
#: The state columns, in the order of the fit's variables.
STATE_COLUMNS = ("vx_um_s", "vy_um_s", "mx_Am2", "my_Am2", "mz_Am2")
#: Factors by which moments (10) and speeds (100) may leave the design's ranges.
MOMENT_FACTOR = 10.0
SPEED_FACTOR = 100.0


# values beyond float64 (a tampered column of 1e300) become inf and fail a check with its message
@np.errstate(over="ignore", invalid="ignore")
def check_fittable(
    frame: pd.DataFrame,
    rollers: pd.DataFrame,
    *,
    where: str,
    interval_s: float | None,
    moment_range_Am2: tuple[float, float],
    speed_range_um_s: tuple[float, float],
) -> None:
    """Refuse trajectories the fit would get silently wrong (see the module docstring).

    Parameters
    ----------
    frame : DataFrame
        ``trajectories.parquet`` (file units), sorted by roller and time.
    rollers : DataFrame
        ``rollers.parquet``.
    where : str
        The dataset, for messages.
    interval_s : float or None
        The manifest's ``trajectory_interval_s``.
    moment_range_Am2, speed_range_um_s : tuple of float
        The design's ranges.

    Raises
    ------
    InputError
        One line naming the roller and the column.
    """
    table = rollers.set_index("roller_id")
    missing = sorted(set(frame["roller_id"].astype(int)) - set(table.index.astype(int)))
    if missing:
        raise InputError(
            f"{where}/trajectories.parquet: roller {missing[0]} has no row in rollers.parquet "
            f"({len(missing)} such roller(s)); every trajectory needs its roller's frequency_hz "
            "and field_mT"
        )
    constant = np.ones(len(STATE_COLUMNS), dtype=bool)
    for rid, g in frame.groupby("roller_id", sort=True):
        row = table.loc[rid]
        constant &= _constant_columns(int(rid), g, where)
        _check_one(
            int(rid),
            g,
            float(row["frequency_hz"]),
            float(row["field_mT"]),
            float(row["m0_norm_Am2"]),
            where=where,
            interval_s=interval_s,
            moment_range=moment_range_Am2,
            speed_range=speed_range_um_s,
        )
    _refuse_constant(frame, constant, where)


def _constant_columns(rid: int, g: pd.DataFrame, where: str) -> NDArray[np.bool_]:
    """Which state columns are constant along this trajectory; refuses one whose whole state
    is."""
    x = g[list(STATE_COLUMNS)].to_numpy(dtype=np.float64)
    span = np.ptp(x, axis=0) if len(x) else np.zeros(len(STATE_COLUMNS))
    size = np.max(np.abs(x), axis=0) if len(x) else np.zeros(len(STATE_COLUMNS))
    constant: NDArray[np.bool_] = span <= CONSTANT_RTOL * size
    if len(x) >= 3 and constant.all():
        raise InputError(
            f"{where}/trajectories.parquet: roller {rid}: vx_um_s ... mz_Am2 are all constant "
            f"over its {len(x)} samples; the equations cannot be identified from a state that "
            "does not move (the model turns every moving roller's moment)"
        )
    return constant


def _refuse_constant(frame: pd.DataFrame, constant: NDArray[np.bool_], where: str) -> None:
    if not constant.any():
        return
    names = [c for c, k in zip(STATE_COLUMNS, constant, strict=True) if k]
    first = frame.iloc[0]
    values = ", ".join(f"{c} = {float(first[c]):.6g}" for c in names)
    raise InputError(
        f"{where}/trajectories.parquet: {', '.join(names)} constant along every trajectory "
        f"(roller {int(first['roller_id'])}: {values}); the equations cannot be identified "
        "from a signal that does not change (the model turns every moving roller's velocity "
        "and moment)"
    )


def _check_one(
    rid: int,
    g: pd.DataFrame,
    f_hz: float,
    b0_mT: float,
    m0_norm: float,
    *,
    where: str,
    interval_s: float | None,
    moment_range: tuple[float, float],
    speed_range: tuple[float, float],
) -> None:
    src = f"{where}/trajectories.parquet: roller {rid}"
    t = g["t_s"].to_numpy(dtype=np.float64)
    if len(t) < 3:
        raise InputError(f"{src}: {len(t)} samples; a trajectory needs at least 3")
    dt = np.diff(t)
    if not (np.all(np.isfinite(t)) and np.all(dt > 0)) or np.ptp(dt) > 1e-6 * dt.mean():
        raise InputError(f"{src}: t_s must be finite, increasing and evenly spaced")
    step = float(dt.mean())
    b = g[["Bx_mT", "By_mT"]].to_numpy(dtype=np.float64)
    db = g[["dBx_mT_s", "dBy_mT_s"]].to_numpy(dtype=np.float64)
    m = g[["mx_Am2", "my_Am2", "mz_Am2"]].to_numpy(dtype=np.float64)
    v = g[["vx_um_s", "vy_um_s"]].to_numpy(dtype=np.float64)
    for name, arr in (("B", b), ("dB", db), ("m", m), ("v", v)):
        if not np.all(np.isfinite(arr)):
            raise InputError(f"{src}: non-finite values in the {name} columns")
    _check_time_and_field(src, t, step, b, f_hz, b0_mT, interval_s)
    _check_rate(src, step, b, db, f_hz)
    _check_moment(src, m, m0_norm, moment_range)
    speed = float(np.median(np.linalg.norm(v, axis=1)))
    lo, hi = speed_range
    if not lo / SPEED_FACTOR <= speed <= hi * SPEED_FACTOR:
        raise InputError(
            f"{src}: median |v| = {speed:.3g} in vx_um_s, vy_um_s is outside "
            f"{lo / SPEED_FACTOR:g}-{hi * SPEED_FACTOR:g} (the design's speeds "
            f"{lo:g}-{hi:g} um/s, x/÷ {SPEED_FACTOR:g}); are the velocities in um/s?"
        )


def _check_time_and_field(
    src: str,
    t: FloatArray,
    step: float,
    b: FloatArray,
    f_hz: float,
    b0_mT: float,
    interval_s: float | None,
) -> None:
    magnitude = float(np.median(np.linalg.norm(b, axis=1)))
    if abs(magnitude - b0_mT) > FIELD_RTOL * b0_mT:
        raise InputError(
            f"{src}: Bx_mT, By_mT have magnitude {magnitude:.4g} mT but rollers.parquet says "
            f"field_mT {b0_mT:g}"
        )
    if interval_s is not None and abs(step - interval_s) > 1e-6 * interval_s:
        hint = "; is t_s in milliseconds?" if abs(step / interval_s - 1e3) < 1 else ""
        raise InputError(
            f"{src}: t_s advances by {step:.6g} per sample but the manifest's "
            f"trajectory_interval_s is {interval_s:g} s{hint}"
        )
    if magnitude == 0:
        return
    # The field turns clockwise: its angle falls by 2π f per second of t_s.
    angle = np.unwrap(np.arctan2(b[:, 1], b[:, 0]))
    rate = -float(np.polyfit(t - t[0], angle, 1)[0]) / (2 * np.pi)
    if abs(rate - f_hz) > FIELD_RTOL * max(f_hz, 0.05):
        hint = "; is t_s in milliseconds?" if f_hz > 0 and abs(rate / f_hz - 1e-3) < 1e-4 else ""
        aliased = 0.5 / step
        alias = f" (sampled at {1 / step:.3g} Hz, so above {aliased:.3g} Hz the rotation aliases)"
        raise InputError(
            f"{src}: Bx_mT, By_mT turn at {rate:.4g} Hz per second of t_s but rollers.parquet "
            f"says frequency_hz {f_hz:g}{hint if hint else (alias if f_hz > aliased else '')}"
        )
    expected, _ = rotating_field(t, f_hz, b0_mT)
    worst = float(np.max(np.linalg.norm(b - expected, axis=1))) / b0_mT
    if worst > PHASE_RTOL:
        raise InputError(
            f"{src}: Bx_mT, By_mT differ from B0 (cos 2 pi f t, -sin 2 pi f t) by up to "
            f"{100 * worst:.3g} % of B0: the field must point along +x at t_s = 0"
        )


def _check_rate(src: str, step: float, b: FloatArray, db: FloatArray, f_hz: float) -> None:
    change = np.diff(b, axis=0)
    trapezoid = 0.5 * step * (db[1:] + db[:-1])
    denom = float(np.sum(trapezoid**2))
    if denom == 0 and float(np.sum(change**2)) == 0:
        return  # a static field with zero rate
    if denom == 0:
        raise InputError(f"{src}: dBx_mT_s, dBy_mT_s are zero but Bx_mT, By_mT change")
    ratio = float(np.sum(change * trapezoid)) / denom
    # For B turning at ω the trapezoid rule gives the change times (x/2)/tan(x/2), x = ω Δt.
    x = 2 * np.pi * f_hz * step
    bias = (np.tan(x / 2) / (x / 2) - 1.0) if 0 < x < np.pi else 0.0
    if not (x < np.pi and abs(ratio - 1.0) <= RATE_RTOL + bias):
        hint = ""
        for factor, text in (
            (2 * np.pi, "2 pi"),
            (1 / (2 * np.pi), "1/(2 pi)"),
            (1e3, "1000"),
            (1e-3, "1/1000"),
        ):
            if abs(ratio * factor - 1.0) < 0.1:
                hint = f" (off by a factor {text}?)"
        raise InputError(
            f"{src}: dBx_mT_s, dBy_mT_s integrate to {ratio:.4g} times the change of "
            f"Bx_mT, By_mT between samples{hint}; they must be dB/dt in mT/s"
        )


def _check_moment(
    src: str, m: FloatArray, m0_norm: float, moment_range: tuple[float, float]
) -> None:
    norm = np.linalg.norm(m, axis=1)
    size = float(np.median(norm))
    lo, hi = moment_range
    if not lo / MOMENT_FACTOR <= size <= hi * MOMENT_FACTOR:
        raise InputError(
            f"{src}: |m| = {size:.3g} in mx_Am2, my_Am2, mz_Am2 is outside "
            f"{lo / MOMENT_FACTOR:.3g}-{hi * MOMENT_FACTOR:.3g} (the design's moments "
            f"{lo:g}-{hi:g} A m^2, x/÷ {MOMENT_FACTOR:g}); are the moments in A m^2 "
            "(not pA m^2)?"
        )
    quarter = max(len(norm) // 4, 1)
    first, last = norm[:quarter], norm[-quarter:]
    noise = 1.4826 * float(np.median(np.abs(np.diff(norm)))) / np.sqrt(2.0)
    se = 1.25 * noise * np.sqrt(2.0 / quarter)  # of the difference of two medians
    drift = abs(float(np.median(last) - np.median(first)))
    if drift > NORM_DRIFT * size + 5 * se:
        raise InputError(
            f"{src}: |m| (mx_Am2, my_Am2, mz_Am2) changes by {100 * drift / size:.3g} % along "
            "the trajectory; the model conserves it: check that the three columns share one "
            "unit and one frame"
        )
    if m0_norm > 0 and abs(size - m0_norm) > NORM_RTOL * m0_norm:
        raise InputError(
            f"{src}: |m| = {size:.4g} A m^2 in mx_Am2, my_Am2, mz_Am2 but rollers.parquet says "
            f"m0_norm_Am2 {m0_norm:.4g}"
        )
