"""The result of a calibration (:class:`CalibrationResult`): summary, ``calibration.json``
and ``calibration.png``."""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from reference_model import PARAMETER_UNITS, RollerParameters

from .._io import atomic_directory, to_jsonable, write_json
from ._check import CONVERGENCE_TOLERANCE, CheckResult
from ._figure import CalibrationPlot, plot_calibration
from ._objective import Evaluation, FloatArray, ParameterSpace
from ._profile import PROFILE_THRESHOLD, Direction, Profile
from ._report import freq_text, profile_json
from ._settings import CalibrationSettings
from ._target import Target

#: Files of a calibration directory.
CALIBRATION_FILE = "calibration.json"
FIGURE_FILE = "calibration.png"


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Everything ``calibrate`` found.

    Attributes
    ----------
    target : Target
    space : ParameterSpace
    settings : CalibrationSettings
    best : Evaluation
        The best point on the search's rollers (the profiles and directions refer to it).
    final : Evaluation
        The calibrated point: ``best`` refined on the larger polishing set (or ``best``).
    final_n_per_frequency : int
        Rollers per frequency behind ``final``.
    parameters : RollerParameters
        The calibrated parameters (SI).
    information : ndarray, shape (dim, dim)
        Fisher information at the best point [1/ln-unit²].
    directions : tuple of Direction
        Its eigen-directions, best determined first.
    profiles : tuple of Profile
        One per free parameter.
    slices : tuple of Profile
        One per eigen-direction.
    evaluated_x : ndarray, shape (E, dim)
        Every point simulated on the search's rollers [natural logs of the parameters].
    evaluated_objective : ndarray, shape (E,)
        Its objective.
    check : CheckResult
    wall_time_s : float
    stage_times_s : tuple of (str, float)
        Wall time of each stage [s].
    n_evaluations : int
        Parameter points simulated on the search's rollers.
    n_rollers_simulated : int
    command : str or None
        The command line that asked for it, recorded in ``calibration.json``.
    """

    target: Target
    space: ParameterSpace
    settings: CalibrationSettings
    best: Evaluation
    final: Evaluation
    final_n_per_frequency: int
    parameters: RollerParameters
    information: FloatArray
    directions: tuple[Direction, ...]
    profiles: tuple[Profile, ...]
    slices: tuple[Profile, ...]
    evaluated_x: FloatArray
    evaluated_objective: FloatArray
    check: CheckResult
    wall_time_s: float
    stage_times_s: tuple[tuple[str, float], ...]
    n_evaluations: int
    n_rollers_simulated: int
    command: str | None = None

    @property
    def confidence_set(self) -> FloatArray:
        """Evaluated points within the 95 % threshold of the best, shape (K, dim) [ln units].

        Together with the profiles this shows the ridge: the parameter sets the target cannot
        tell apart from the best one.
        """
        keep = self.evaluated_objective <= self.best.objective + PROFILE_THRESHOLD
        return self.evaluated_x[keep]

    def parameter_range(self, j: int) -> tuple[float, float]:
        """95 % range of free parameter ``j`` [SI]: its profile interval joined with the range of
        the confidence set."""
        xs = np.concatenate([self.confidence_set[:, j], self.profiles[j].interval])
        return (float(np.exp(np.nanmin(xs))), float(np.exp(np.nanmax(xs))))

    def determined(self, j: int) -> bool:
        """Free parameter ``j`` is pinned inside its bounds: its profile rises above the threshold
        on both sides and no accepted point reaches a bound."""
        lo, hi = self.parameter_range(j)
        width = (
            0.5
            * (self.space.log_upper[j] - self.space.log_lower[j])
            / (self.settings.profile_points - 1)
        )
        inside = (
            math.log(lo) > self.space.log_lower[j] + width
            and math.log(hi) < self.space.log_upper[j] - width
        )
        return bool(self.profiles[j].bounded and inside)

    @property
    def undetermined(self) -> tuple[Direction, ...]:
        """Directions the target does not pin down inside the bounds."""
        return tuple(d for d in self.directions if not d.determined)

    def summary(self) -> str:
        """The lines the command line prints."""
        space, chk = self.space, self.check
        lines = [
            f"calibration against {self.target.source}: {space.dim} free parameter(s), "
            f"{self.n_evaluations} evaluations (search on {self.settings.n_per_frequency} rollers "
            f"per frequency, polish on {self.final_n_per_frequency}), {self.wall_time_s:.1f} s",
            f"objective {self.final.objective:.3g} on {self.final_n_per_frequency} rollers per "
            f"frequency (binomial deviance {self.final.deviance:.3g} of "
            f"{len(self.target.groups)} group(s), peak penalty {self.final.penalty:.3g}); "
            f"{self.best.objective:.3g} on the search's rollers",
        ]
        lines.append(
            f"parameters (95 % range: profile joined with the {len(self.confidence_set)} evaluated "
            "points within the threshold):"
        )
        for j, name in enumerate(space.names):
            lo, hi = self.parameter_range(j)
            state = "determined" if self.determined(j) else "NOT determined (reaches the bounds)"
            lines.append(
                f"  {name:8s} = {math.exp(self.final.x[j]):.4g} {PARAMETER_UNITS[name]}   "
                f"[{lo:.3g}, {hi:.3g}] (x{hi / lo:.2g})  {state}"
            )
        lines.append(
            "identifiability (Fisher information at the best point, 95 % half-width in ln units):"
        )
        for d in self.directions:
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
        empty = [
            f"{f:g} Hz" for f, a in zip(chk.frequencies_hz, chk.anomalous, strict=True) if a == 0
        ]
        lines.append(
            "  anomalous rollers at every frequency"
            if not empty
            else f"  no anomalous roller at {', '.join(empty)} (of {chk.n_per_frequency})"
        )
        for c in chk.rows:
            lines.append(
                f"  target {c.row.statistic} {100 * c.row.fraction:.2f} % at "
                f"{freq_text(c.row.frequencies_hz)}: model {100 * c.predicted:.2f} % "
                f"(95 % [{100 * c.low:.2f}, {100 * c.high:.2f}]) -> "
                + ("consistent" if c.consistent else "INCONSISTENT")
            )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The content of ``calibration.json``: a top-level ``"parameters"`` object in SI (so
        that ``generate --parameters calibration.json`` simulates the calibrated model), the
        fit, the identifiability, the profiles and the check."""
        space, chk, best = self.space, self.check, self.best
        payload = {
            "parameters": dataclasses.asdict(self.parameters),
            "units": dict(PARAMETER_UNITS),
            "free": list(space.names),
            "bounds": {
                n: [lo, hi] for n, lo, hi in zip(space.names, space.lower, space.upper, strict=True)
            },
            "objective": {
                "deviance": self.final.deviance,
                "peak_penalty": self.final.penalty,
                "total": self.final.objective,
                "n_per_frequency": self.final_n_per_frequency,
                "search_total": best.objective,
                "search_n_per_frequency": self.settings.n_per_frequency,
                "n_groups": len(self.target.groups),
            },
            "fit": {
                "frequencies_hz": chk.frequencies_hz,
                "anomalous": self.final.fractions["anomalous"],
                "straight": self.final.fractions["straight"],
                "n_per_frequency": self.final_n_per_frequency,
                "seed": self.settings.seed,
            },
            "target": {
                "source": self.target.source,
                "rows": [dataclasses.asdict(r) for r in self.target.rows],
            },
            "identifiability": {
                "information": self.information,
                "directions": [dataclasses.asdict(d) for d in self.directions],
                "determined": [d.name for d in self.directions if d.determined],
                "undetermined": [d.name for d in self.undetermined],
            },
            "parameter_ranges": {
                n: {"range": self.parameter_range(j), "determined": self.determined(j)}
                for j, n in enumerate(space.names)
            },
            "confidence_set": {
                "threshold": PROFILE_THRESHOLD,
                "points": [
                    dict(zip(space.names, np.exp(x).tolist(), strict=True))
                    for x in self.confidence_set
                ],
            },
            "profiles": [profile_json(p, space.names) for p in self.profiles],
            "slices": [profile_json(s, space.names) for s in self.slices],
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
            "settings": dataclasses.asdict(self.settings),
            "wall_time_s": self.wall_time_s,
            "stage_times_s": dict(self.stage_times_s),
            "n_evaluations": self.n_evaluations,
            "n_rollers_simulated": self.n_rollers_simulated,
            "command": self.command,
        }
        return to_jsonable(payload)

    def plot_data(self) -> CalibrationPlot:
        """What ``calibration.png`` shows."""
        return CalibrationPlot(
            names=self.space.names,
            target_rows=self.target.rows,
            fit_anomalous=self.final.fractions["anomalous"],
            fit_n_per_frequency=self.final_n_per_frequency,
            check=self.check,
            profiles=self.profiles,
            slices=self.slices,
            directions=self.directions,
            best_objective=self.best.objective,
            final_x=self.final.x,
            evaluated_x=self.evaluated_x,
            accepted_x=self.confidence_set,
        )

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``calibration.json`` and ``calibration.png`` into the directory ``out``
        atomically; ``force`` replaces an output this tool wrote, never an input."""
        with atomic_directory(out, force=force) as staging:
            write_json(staging / CALIBRATION_FILE, self.to_dict())
            plot_calibration(staging / FIGURE_FILE, self.plot_data())
        return Path(out)
