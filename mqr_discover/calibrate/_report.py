"""Outputs of a calibration: ``calibration.json``, ``calibration.png``, the printed summary, and
:func:`load_calibration` to read a ``calibration.json`` back."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from reference_model import RollerParameters

from .._inputs import read_parameters
from ._check import CONVERGENCE_TOLERANCE
from ._objective import SYMBOLS
from ._profile import PROFILE_THRESHOLD, Profile
from ._run import CalibrationResult

_UNITS = {"mu_r": "1/(N m s)", "mu_perp": "1/(N m s)", "mu_t": "1/(N m s)", "field_T": "T"}


def _clean(value: Any) -> Any:
    """JSON-safe: arrays to lists, NaN and inf to None."""
    if isinstance(value, dict):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return _clean(value.tolist())
    if isinstance(value, np.generic):
        return _clean(value.item())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, Path):
        return str(value)
    return value


def _profile_json(p: Profile, names: tuple[str, ...]) -> dict[str, Any]:
    out: dict[str, Any] = {
        "name": p.name,
        "kind": p.kind,
        "t_ln": p.t,
        "objective": p.objective,
        "deviance": p.deviance,
        "x": [dict(zip(names, np.exp(x).tolist(), strict=True)) for x in p.x],
        "bounded": p.bounded,
    }
    if p.kind == "profile":
        out["values"] = np.exp(p.t).tolist()
        out["interval"] = np.exp(p.interval).tolist()
    else:
        out["interval_ln"] = p.interval
    return out


def result_json(result: CalibrationResult, *, command: str | None = None) -> dict[str, Any]:
    """The content of ``calibration.json``."""
    space, chk, best = result.space, result.check, result.best
    payload = {
        "parameters": dataclasses.asdict(result.parameters),
        "units": {"radius_m": "m", **_UNITS},
        "free": list(space.names),
        "bounds": {
            n: [lo, hi] for n, lo, hi in zip(space.names, space.lower, space.upper, strict=True)
        },
        "objective": {
            "deviance": result.final.deviance,
            "peak_penalty": result.final.penalty,
            "total": result.final.objective,
            "n_per_frequency": result.final_n_per_frequency,
            "search_total": best.objective,
            "search_n_per_frequency": result.settings.n_per_frequency,
            "n_groups": len(result.target.groups),
        },
        "fit": {
            "frequencies_hz": chk.frequencies_hz,
            "anomalous": result.final.fractions["anomalous"],
            "straight": result.final.fractions["straight"],
            "n_per_frequency": result.final_n_per_frequency,
            "seed": result.settings.seed,
        },
        "target": {
            "source": result.target.source,
            "rows": [dataclasses.asdict(r) for r in result.target.rows],
        },
        "identifiability": {
            "information": result.information,
            "directions": [dataclasses.asdict(d) for d in result.directions],
            "determined": [d.name for d in result.directions if d.determined],
            "undetermined": [d.name for d in result.undetermined],
        },
        "parameter_ranges": {
            n: {"range": result.parameter_range(j), "determined": result.determined(j)}
            for j, n in enumerate(space.names)
        },
        "confidence_set": {
            "threshold": PROFILE_THRESHOLD,
            "points": [
                dict(zip(space.names, np.exp(x).tolist(), strict=True))
                for x in result.confidence_set
            ],
        },
        "profiles": [_profile_json(p, space.names) for p in result.profiles],
        "slices": [_profile_json(s, space.names) for s in result.slices],
        "check": {
            **{k: v for k, v in dataclasses.asdict(chk).items() if k != "rows"},
            "rows": [
                {
                    **dataclasses.asdict(r.row),
                    "predicted": r.predicted,
                    "low": r.low,
                    "high": r.high,
                    "consistent": r.consistent,
                }
                for r in chk.rows
            ],
            "overall_anomalous": chk.overall_anomalous,
            "peak_frequency_hz": chk.peak_frequency_hz,
            "max_relative_change": chk.max_relative_change,
            "tolerance": CONVERGENCE_TOLERANCE,
            "converged": chk.converged,
        },
        "settings": dataclasses.asdict(result.settings),
        "wall_time_s": result.wall_time_s,
        "stage_times_s": dict(result.stage_times_s),
        "n_evaluations": result.n_evaluations,
        "n_rollers_simulated": result.n_rollers_simulated,
        "command": command,
    }
    return _clean(payload)  # type: ignore[no-any-return]


def write_json(result: CalibrationResult, path: Path, *, command: str | None = None) -> None:
    """Write ``calibration.json``."""
    path.write_text(json.dumps(result_json(result, command=command), indent=2) + "\n")


@dataclass(frozen=True)
class CalibrationRecord:
    """The headline of a ``calibration.json``, as :func:`load_calibration` reads it.

    Attributes
    ----------
    path : Path
    parameters : RollerParameters
        Calibrated parameters (SI).
    frequencies_hz : tuple of float
    anomalous, anomalous_fine : tuple of float
        Anomalous fraction per frequency on the check's fresh rollers, at dt and dt/k.
    overall_anomalous : float
    peak_frequency_hz : float
    converged : bool
    max_relative_change : float
    determined, undetermined : tuple of str
        Names of the parameter combinations the target does / does not pin down.
    wall_time_s : float
    """

    path: Path
    parameters: RollerParameters
    frequencies_hz: tuple[float, ...]
    anomalous: tuple[float, ...]
    anomalous_fine: tuple[float, ...]
    overall_anomalous: float
    peak_frequency_hz: float
    converged: bool
    max_relative_change: float
    determined: tuple[str, ...]
    undetermined: tuple[str, ...]
    wall_time_s: float


def load_calibration(path: str | os.PathLike[str]) -> CalibrationRecord:
    """Read a ``calibration.json`` (or the directory holding one).

    Raises
    ------
    ValueError
        For a missing or malformed file.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "calibration.json"
    params = read_parameters(path)
    try:
        payload = json.loads(path.read_text())
        chk, ident = payload["check"], payload["identifiability"]
        return CalibrationRecord(
            path=path,
            parameters=params,
            frequencies_hz=tuple(chk["frequencies_hz"]),
            anomalous=tuple(chk["anomalous"]),
            anomalous_fine=tuple(chk["anomalous_fine"]),
            overall_anomalous=float(chk["overall_anomalous"]),
            peak_frequency_hz=float(chk["peak_frequency_hz"]),
            converged=bool(chk["converged"]),
            max_relative_change=float(chk["max_relative_change"] or math.nan),
            determined=tuple(ident["determined"]),
            undetermined=tuple(ident["undetermined"]),
            wall_time_s=float(payload["wall_time_s"]),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path} is not a calibration.json: {exc}") from exc


def plot_calibration(result: CalibrationResult, path: Path) -> None:
    """``calibration.png``: the fit per frequency beside the target, and the profiles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    dim = result.space.dim
    fig = plt.figure(figsize=(4.0 * (dim + 1), 11.0), layout="constrained")
    grid = fig.add_gridspec(3, dim + 1)
    _plot_fit(fig.add_subplot(grid[0, :]), result)
    best = result.best.objective
    for j, p in enumerate(result.profiles):
        ax = fig.add_subplot(grid[1, j])
        name = result.space.names[j]
        ax.plot(
            np.exp(p.t),
            np.asarray(p.objective) - best,
            "o-",
            color="C0",
            label="deviance + peak penalty",
        )
        ax.plot(np.exp(p.t), np.asarray(p.deviance) - best, ":", color="C0", label="deviance alone")
        ax.axvline(float(np.exp(result.final.x[j])), color="C3", lw=0.8)
        ax.axhline(PROFILE_THRESHOLD, color="grey", ls="--", lw=0.8, label="95 % threshold")
        ax.set_xscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        if j == 0:
            ax.legend(fontsize=7)
        ax.set_xlabel(f"{SYMBOLS[name]} [{_UNITS[name]}]")
        ax.set_ylabel("Δ objective (profile)")
        ax.set_title(f"profile of {SYMBOLS[name]}" + ("" if p.bounded else " (not bounded)"))
        ax.set_ylim(-1, max(5 * PROFILE_THRESHOLD, 1.1 * min(max(p.objective) - best, 200)))
    ax = fig.add_subplot(grid[1, dim])
    for k, (s, d) in enumerate(zip(result.slices, result.directions, strict=True)):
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
    _plot_confidence_set(fig, grid, result)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_confidence_set(fig: Any, grid: Any, result: CalibrationResult) -> None:
    """Pairs of parameters: every evaluated point (grey) and those within the threshold."""
    import matplotlib.ticker

    names = result.space.names
    pairs = [(a, b) for a in range(len(names)) for b in range(a + 1, len(names))]
    accepted = result.confidence_set
    for k, (a, b) in enumerate(pairs[: len(names) + 1]):
        ax = fig.add_subplot(grid[2, k])
        ax.scatter(
            np.exp(result.evaluated_x[:, a]),
            np.exp(result.evaluated_x[:, b]),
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
        ax.plot(
            np.exp(result.final.x[a]), np.exp(result.final.x[b]), "k*", ms=10, label="calibrated"
        )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel(f"{SYMBOLS[names[a]]} [{_UNITS[names[a]]}]")
        ax.set_ylabel(f"{SYMBOLS[names[b]]} [{_UNITS[names[b]]}]")
        ax.set_title("points the target cannot tell apart")
        if k == 0:
            ax.legend(fontsize=7)


def _plot_fit(ax: Any, result: CalibrationResult) -> None:
    chk = result.check
    freqs = chk.frequencies_hz
    ax.plot(
        freqs,
        100 * result.final.fractions["anomalous"],
        "o-",
        color="C0",
        label=f"best fit, fitted rollers ({result.final_n_per_frequency}/frequency)",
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
    for k, r in enumerate(result.target.rows):
        p = r.fraction
        err = 196 * math.sqrt(max(p * (1 - p), 0.25 / r.n_rollers) / r.n_rollers)
        if len(r.frequencies_hz) == 1:
            ax.errorbar(
                r.frequencies_hz,
                [100 * p],
                yerr=[err],
                fmt="D",
                color="k",
                capsize=4,
                label="target (95 % binomial)" if k == 0 else None,
            )
        else:
            lo, hi = min(r.frequencies_hz), max(r.frequencies_hz)
            ax.fill_between([lo, hi], 100 * p - err, 100 * p + err, color="k", alpha=0.15)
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


def format_summary(result: CalibrationResult) -> str:
    """The printed summary of a calibration."""
    space, chk = result.space, result.check
    lines = [
        f"calibration against {result.target.source}: {space.dim} free parameter(s), "
        f"{result.n_evaluations} evaluations (search on {result.settings.n_per_frequency} rollers "
        f"per frequency, polish on {result.final_n_per_frequency}), {result.wall_time_s:.1f} s",
        f"objective {result.final.objective:.3g} on {result.final_n_per_frequency} rollers per "
        f"frequency (binomial deviance {result.final.deviance:.3g} of "
        f"{len(result.target.groups)} group(s), peak penalty {result.final.penalty:.3g}); "
        f"{result.best.objective:.3g} on the search's rollers",
    ]
    lines.append(
        f"parameters (95 % range: profile joined with the {len(result.confidence_set)} evaluated "
        "points within the threshold):"
    )
    for j, name in enumerate(space.names):
        lo, hi = result.parameter_range(j)
        state = "determined" if result.determined(j) else "NOT determined (reaches the bounds)"
        lines.append(
            f"  {name:8s} = {math.exp(result.final.x[j]):.4g} {_UNITS[name]}   "
            f"[{lo:.3g}, {hi:.3g}] (x{hi / lo:.2g})  {state}"
        )
    lines.append(
        "identifiability (Fisher information at the best point, 95 % half-width in ln units):"
    )
    for d in result.directions:
        state = "determined    " if d.determined else "NOT determined"
        lines.append(
            f"  {state} {d.name:28s} ±{d.half_width:.3g} (box ±{d.box_half_width:.3g}); "
            f"nearest simple combination {d.nearest} (cos {d.nearest_cos:.2f})"
        )
    lines.append(
        f"check on fresh rollers (seed {chk.seed}, {chk.n_per_frequency}/frequency), "
        f"anomalous % at dt {chk.dt_s:g} s | dt {chk.fine_dt_s:g} s | relative change | label changes:"
    )
    for f, a, b, r, n in zip(
        chk.frequencies_hz,
        chk.anomalous,
        chk.anomalous_fine,
        chk.relative_change,
        chk.label_changes,
        strict=True,
    ):
        rel = "   -" if not math.isfinite(r) else f"{100 * r:5.2f} %"
        lines.append(f"  {f:5g} Hz  {100 * a:6.2f}  {100 * b:6.2f}  {rel}  {n}")
    lines.append(
        f"  overall {100 * chk.overall_anomalous:.2f} %, peak at {chk.peak_frequency_hz:g} Hz; "
        f"largest relative change {100 * chk.max_relative_change:.2f} % "
        f"({'converged' if chk.converged else 'NOT converged'} at the {100 * CONVERGENCE_TOLERANCE:g} % tolerance)"
    )
    empty = [f"{f:g} Hz" for f, a in zip(chk.frequencies_hz, chk.anomalous, strict=True) if a == 0]
    lines.append(
        "  anomalous rollers at every frequency"
        if not empty
        else f"  no anomalous roller at {', '.join(empty)} (of {chk.n_per_frequency})"
    )
    for c in chk.rows:
        lines.append(
            f"  target {c.row.statistic} {100 * c.row.fraction:.2f} % at "
            f"{_freq_text(c.row.frequencies_hz)}: model {100 * c.predicted:.2f} % "
            f"(95 % [{100 * c.low:.2f}, {100 * c.high:.2f}]) -> "
            + ("consistent" if c.consistent else "INCONSISTENT")
        )
    return "\n".join(lines)


def _freq_text(freqs: tuple[float, ...]) -> str:
    return f"{freqs[0]:g} Hz" if len(freqs) == 1 else f"{len(freqs)} frequencies pooled"
