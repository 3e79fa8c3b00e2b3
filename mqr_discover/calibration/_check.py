"""Final check of a calibrated point: fresh initial conditions, and the same rollers at dt/k."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from reference_model import (
    CampaignDesign,
    InitialConditions,
    InputError,
    RollerParameters,
    simulate,
    stable_settings,
)

from .._stats import fraction_interval
from ._objective import (
    CRNObjective,
    FloatArray,
    deviance,
    effective_size,
    label_fractions,
)
from ._target import TargetRow

#: Largest relative change of a frequency's anomalous fraction between dt and dt/k that counts
#: as converged.
CONVERGENCE_TOLERANCE = 0.02


@dataclass(frozen=True)
class RowCheck:
    """One target row against the fresh simulation.

    Attributes
    ----------
    row : TargetRow
    predicted : float
        Fraction of the fresh simulated rollers with the label, pooled like the row.
    low, high : float
        95 % interval of the observed fraction if the model were true: the Wilson interval of
        the predicted fraction at the effective size of the observed and simulated rollers
        together (``mqr_discover.calibration._objective.effective_size``).
    consistent : bool
        The observed fraction lies in [low, high].
    """

    row: TargetRow
    predicted: float
    low: float
    high: float
    consistent: bool


@dataclass(frozen=True)
class CheckResult:
    """The calibrated point on rollers the search never saw, at the default dt and at dt/k.

    Attributes
    ----------
    seed : int
        Seed of the fresh initial conditions.
    n_per_frequency : int
    dt_s, fine_dt_s : float
        Default and refined time steps [s].
    frequencies_hz : ndarray, shape (F,)
    anomalous, anomalous_fine : ndarray, shape (F,)
        Anomalous fraction per frequency at dt and at the fine dt.
    straight, straight_fine : ndarray, shape (F,)
    relative_change : ndarray, shape (F,)
        abs(anomalous_fine - anomalous) / anomalous (nan where no roller is anomalous).
    label_changes : ndarray of int, shape (F,)
        Rollers whose label differs between the two time steps.
    deviance : float
        Binomial deviance of the target on the fresh rollers (default dt).
    rows : tuple of RowCheck
    """

    seed: int
    n_per_frequency: int
    dt_s: float
    fine_dt_s: float
    frequencies_hz: FloatArray
    anomalous: FloatArray
    anomalous_fine: FloatArray
    straight: FloatArray
    straight_fine: FloatArray
    relative_change: FloatArray
    label_changes: np.ndarray
    deviance: float
    rows: tuple[RowCheck, ...]

    @property
    def overall_anomalous(self) -> float:
        """Anomalous fraction over all the fresh rollers (default dt)."""
        return float(np.mean(self.anomalous))

    @property
    def peak_frequency_hz(self) -> float:
        """Frequency with the largest anomalous fraction [Hz]."""
        return float(self.frequencies_hz[int(np.argmax(self.anomalous))])

    @property
    def max_relative_change(self) -> float:
        """Largest relative change of a frequency's anomalous fraction between the time steps."""
        finite = self.relative_change[np.isfinite(self.relative_change)]
        return float(np.max(finite)) if finite.size else float("nan")

    @property
    def converged(self) -> bool:
        """Every frequency changes by less than :data:`CONVERGENCE_TOLERANCE`."""
        return bool(self.max_relative_change < CONVERGENCE_TOLERANCE)


def check(
    objective: CRNObjective,
    params: RollerParameters,
    *,
    seed: int,
    n_per_frequency: int,
    dt_factor: int = 4,
) -> CheckResult:
    """Simulate ``params`` on fresh rollers at the default dt and at dt / ``dt_factor``.

    ``seed`` must differ from the search's seed: the point is to see the calibrated fractions on
    initial conditions the search did not fit.
    """
    if seed == objective.seed:
        raise InputError("the check needs fresh initial conditions: use another seed")
    if dt_factor < 2:
        raise InputError("dt_factor must be >= 2")
    design: CampaignDesign = dataclasses.replace(objective.design, n_per_frequency=n_per_frequency)
    initial: InitialConditions = design.sample(seed)
    freqs = objective.frequencies_hz
    run = initial
    if "field_T" in objective.space.names:
        run = dataclasses.replace(initial, field_mT=np.full(len(initial), params.default_field_mT))
    settings = stable_settings(run, params, objective.settings)
    fine = dataclasses.replace(settings, dt_s=settings.dt / dt_factor)
    labels = []
    for s in (settings, fine):
        labels.append(simulate(run, params, s, n_threads=objective.n_threads).label)
        objective.n_rollers_simulated += len(run)
    coarse = label_fractions(labels[0], initial.frequency_hz, freqs)
    refined = label_fractions(labels[1], initial.frequency_hz, freqs)
    changed = labels[0] != labels[1]
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(
            coarse["anomalous"] > 0,
            np.abs(refined["anomalous"] - coarse["anomalous"]) / coarse["anomalous"],
            np.nan,
        )
    return CheckResult(
        seed=seed,
        n_per_frequency=n_per_frequency,
        dt_s=settings.dt,
        fine_dt_s=fine.dt,
        frequencies_hz=freqs,
        anomalous=coarse["anomalous"],
        anomalous_fine=refined["anomalous"],
        straight=coarse["straight"],
        straight_fine=refined["straight"],
        relative_change=rel,
        label_changes=np.array([int(changed[initial.frequency_hz == f].sum()) for f in freqs]),
        deviance=deviance(objective.target, freqs, coarse, n_per_frequency),
        rows=tuple(_row_check(r, freqs, coarse, n_per_frequency) for r in objective.target.rows),
    )


def _row_check(
    row: TargetRow, freqs: FloatArray, fractions: dict[str, FloatArray], n_per_frequency: int
) -> RowCheck:
    idx = [int(np.flatnonzero(np.isclose(freqs, f))[0]) for f in row.frequencies_hz]
    p = float(np.mean(fractions[row.statistic][idx]))
    n = effective_size(row.n_rollers, n_per_frequency * len(idx))
    low, high = (float(v) for v in fraction_interval(p * n, n))
    return RowCheck(row, p, low, high, bool(low <= row.fraction <= high))
