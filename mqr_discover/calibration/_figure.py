"""``calibration.png``, drawn from the numbers of a calibration (pure functions of data)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from reference_model import PARAMETER_SYMBOLS, PARAMETER_UNITS

from .._stats import fraction_interval
from ._check import CheckResult
from ._objective import FloatArray
from ._profile import PROFILE_THRESHOLD, Direction, Profile
from ._target import TargetRow


@dataclass(frozen=True)
class CalibrationPlot:
    """What ``calibration.png`` shows.

    Attributes
    ----------
    names : tuple of str
        Free parameters.
    target_rows : tuple of TargetRow
    fit_anomalous : ndarray, shape (F,)
        Anomalous fraction per check frequency of the calibrated point on the fitted rollers.
    fit_n_per_frequency : int
    check : CheckResult
    profiles, slices : tuple of Profile
    directions : tuple of Direction
    best_objective : float
    final_x : ndarray, shape (dim,)
        The calibrated point [natural logs of the parameters].
    evaluated_x, accepted_x : ndarray, shape (E, dim)
        Every evaluated point, and those within the 95 % threshold [ln units].
    """

    names: tuple[str, ...]
    target_rows: tuple[TargetRow, ...]
    fit_anomalous: FloatArray
    fit_n_per_frequency: int
    check: CheckResult
    profiles: tuple[Profile, ...]
    slices: tuple[Profile, ...]
    directions: tuple[Direction, ...]
    best_objective: float
    final_x: FloatArray
    evaluated_x: FloatArray
    accepted_x: FloatArray


def plot_calibration(path: Path, data: CalibrationPlot) -> None:
    """``calibration.png``: the fit per frequency beside the target, the profiles, the slices
    and the pairs of parameters the target cannot tell apart."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    dim = len(data.names)
    fig = plt.figure(figsize=(4.0 * (dim + 1), 11.0), layout="constrained")
    grid = fig.add_gridspec(3, dim + 1)
    _plot_fit(fig.add_subplot(grid[0, :]), data)
    best = data.best_objective
    for j, p in enumerate(data.profiles):
        ax = fig.add_subplot(grid[1, j])
        name = data.names[j]
        ax.plot(
            np.exp(p.t),
            np.asarray(p.objective) - best,
            "o-",
            color="C0",
            label="deviance + peak penalty",
        )
        ax.plot(np.exp(p.t), np.asarray(p.deviance) - best, ":", color="C0", label="deviance alone")
        ax.axvline(float(np.exp(data.final_x[j])), color="C3", lw=0.8)
        ax.axhline(PROFILE_THRESHOLD, color="grey", ls="--", lw=0.8, label="95 % threshold")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        if j == 0:
            ax.legend(fontsize=7)
        ax.set_xlabel(f"{PARAMETER_SYMBOLS[name]} [{PARAMETER_UNITS[name]}]")
        ax.set_ylabel("Δ objective (profile)")
        ax.set_title(
            f"profile of {PARAMETER_SYMBOLS[name]}" + ("" if p.bounded else " (not bounded)")
        )
        ax.set_ylim(-1, max(5 * PROFILE_THRESHOLD, 1.1 * min(max(p.objective) - best, 200)))
    ax = fig.add_subplot(grid[1, dim])
    for k, (s, d) in enumerate(zip(data.slices, data.directions, strict=True)):
        label = f"{d.name} ({'determined' if d.determined else 'not determined'})"
        ax.plot(s.t, np.asarray(s.objective) - best, "o-", color=f"C{k}", label=label)
        ax.plot(
            s.t,
            np.asarray(s.deviance) - best,
            ":",
            color=f"C{k}",
            label="deviance alone" if k == 0 else None,
        )
    ax.axhline(PROFILE_THRESHOLD, color="grey", ls="--", lw=0.8)
    ax.set_ylim(-1, 10 * PROFILE_THRESHOLD)
    ax.set_xlabel("step t along the eigen-direction [ln units]")
    ax.set_ylabel("Δ objective (slice)")
    ax.set_title("slices along Fisher eigen-directions")
    ax.legend(fontsize=7)
    _plot_confidence_set(fig, grid, data)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_confidence_set(fig: Any, grid: Any, data: CalibrationPlot) -> None:
    """Pairs of parameters: every evaluated point (grey) and those within the threshold."""
    import matplotlib.ticker

    names = data.names
    pairs = [(a, b) for a in range(len(names)) for b in range(a + 1, len(names))]
    accepted = data.accepted_x
    for k, (a, b) in enumerate(pairs[: len(names) + 1]):
        ax = fig.add_subplot(grid[2, k])
        ax.scatter(
            np.exp(data.evaluated_x[:, a]),
            np.exp(data.evaluated_x[:, b]),
            s=4,
            color="0.8",
            label="evaluated",
        )
        ax.scatter(
            np.exp(accepted[:, a]),
            np.exp(accepted[:, b]),
            s=12,
            color="C3",
            label="within the 95 % threshold",
        )
        ax.plot(np.exp(data.final_x[a]), np.exp(data.final_x[b]), "k*", ms=10, label="calibrated")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel(f"{PARAMETER_SYMBOLS[names[a]]} [{PARAMETER_UNITS[names[a]]}]")
        ax.set_ylabel(f"{PARAMETER_SYMBOLS[names[b]]} [{PARAMETER_UNITS[names[b]]}]")
        ax.set_title("points the target cannot tell apart")
        if k == 0:
            ax.legend(fontsize=7)


def _plot_fit(ax: Any, data: CalibrationPlot) -> None:
    chk = data.check
    freqs = chk.frequencies_hz
    ax.plot(
        freqs,
        100 * data.fit_anomalous,
        "o-",
        color="C0",
        label=f"best fit, fitted rollers ({data.fit_n_per_frequency}/frequency)",
    )
    ax.plot(
        freqs,
        100 * chk.anomalous,
        "s-",
        color="C1",
        label=f"best fit, fresh rollers ({chk.n_per_frequency}/frequency), dt {chk.dt_s:g} s",
    )
    ax.plot(
        freqs,
        100 * chk.anomalous_fine,
        "x--",
        color="C2",
        label=f"fresh rollers, dt {chk.fine_dt_s:g} s",
    )
    for k, r in enumerate(data.target_rows):
        p = r.fraction
        low, high = (float(v) for v in fraction_interval(r.count, r.n_rollers))
        if len(r.frequencies_hz) == 1:
            ax.errorbar(
                r.frequencies_hz,
                [100 * p],
                yerr=[[100 * max(p - low, 0.0)], [100 * max(high - p, 0.0)]],
                fmt="D",
                color="k",
                capsize=4,
                label="target (95 % Wilson interval)" if k == 0 else None,
            )
        else:
            lo, hi = min(r.frequencies_hz), max(r.frequencies_hz)
            ax.fill_between([lo, hi], 100 * low, 100 * high, color="k", alpha=0.15)
            ax.hlines(
                100 * p,
                lo,
                hi,
                colors="k",
                linestyles=":",
                label=f"target pooled over {len(r.frequencies_hz)} frequencies",
            )
            pred = next(c.predicted for c in chk.rows if c.row is r)
            ax.hlines(100 * pred, lo, hi, colors="C1", linestyles=":", label="fit pooled (fresh)")
    ax.set_xlabel("field frequency [Hz]")
    ax.set_ylabel("anomalous rollers [%]")
    ax.set_title("anomalous fraction per frequency: calibrated model beside the target")
    ax.legend(fontsize=8)
