"""The calibration objective: a binomial deviance of the target's counts, evaluated on one fixed
set of initial conditions (common random numbers).

Every evaluation simulates the same rollers, so two nearby parameter sets differ only through the
physics, not through a new random draw: the objective is then smooth enough to optimise, and
differences between points are far more precise than each value.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.special import xlogy

from reference_model import (
    CampaignDesign,
    InitialConditions,
    Label,
    RollerParameters,
    SimulationSettings,
    simulate,
    stable_settings,
)

from ._target import Target

FloatArray = NDArray[np.float64]

#: Names of the parameters a calibration may fit, in this order.
PARAMETER_NAMES: tuple[str, ...] = ("mu_r", "mu_perp", "mu_t", "field_T")

#: "Significantly lower at other frequencies": each other frequency must lie below the peak by at
#: least this many standard errors of the difference (the 95 % two-sided z value).
PEAK_MARGIN_Z = 1.96

_LABEL = {"anomalous": Label.ANOMALOUS, "straight": Label.STRAIGHT}


@dataclass(frozen=True)
class ParameterSpace:
    """The free parameters, searched in log space, and the fixed rest.

    Attributes
    ----------
    names : tuple of str
        Free parameters (a subset of :data:`PARAMETER_NAMES`), SI units.
    lower, upper : tuple of float
        Bounds of each free parameter (SI: 1/(N m s) for mobilities, T for the field).
    base : RollerParameters
        Values of everything not free.
    """

    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    base: RollerParameters = field(default_factory=RollerParameters)

    def __post_init__(self) -> None:
        if not self.names:
            raise ValueError("nothing to fit: every parameter is fixed")
        unknown = [n for n in self.names if n not in PARAMETER_NAMES]
        if unknown or len(set(self.names)) != len(self.names):
            raise ValueError(f"free parameters must be distinct names of {PARAMETER_NAMES}")
        if not len(self.lower) == len(self.upper) == len(self.names):
            raise ValueError("one lower and one upper bound per free parameter")
        for name, lo, hi in zip(self.names, self.lower, self.upper, strict=True):
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise ValueError(f"bounds of {name} must satisfy 0 < low < high, got {lo}, {hi}")

    @property
    def dim(self) -> int:
        """Number of free parameters."""
        return len(self.names)

    @property
    def log_lower(self) -> FloatArray:
        """Natural-log lower bounds."""
        return np.log(np.asarray(self.lower))

    @property
    def log_upper(self) -> FloatArray:
        """Natural-log upper bounds."""
        return np.log(np.asarray(self.upper))

    def clip(self, x: FloatArray) -> FloatArray:
        """``x`` (natural logs of the free parameters) moved into the bounds."""
        return np.clip(np.asarray(x, np.float64), self.log_lower, self.log_upper)

    def from_unit(self, u: FloatArray) -> FloatArray:
        """Points of the unit cube, shape (..., dim), to log parameters."""
        return self.log_lower + np.asarray(u) * (self.log_upper - self.log_lower)

    def parameters(self, x: FloatArray) -> RollerParameters:
        """The full parameter set at log point ``x``."""
        values = dict(zip(self.names, np.exp(self.clip(x)).tolist(), strict=True))
        return self.base.replace(**values)


@dataclass(frozen=True)
class Evaluation:
    """Fractions of the simulated rollers at one parameter point.

    Attributes
    ----------
    x : ndarray, shape (dim,)
        Natural logs of the free parameters.
    fractions : dict of str to ndarray, shape (F,)
        Per statistic, the fraction of rollers with that label at each target frequency.
    deviance : float
        Binomial deviance of the target's groups (0 = a perfect fit).
    penalty : float
        Ordering penalty of the peak (0 when no other frequency has a larger fraction).
    """

    x: FloatArray
    fractions: dict[str, FloatArray]
    deviance: float
    penalty: float

    @property
    def objective(self) -> float:
        """What the search minimises: deviance + penalty."""
        return self.deviance + self.penalty


class CRNObjective:
    """Binomial deviance of a target on one fixed set of simulated rollers.

    Parameters
    ----------
    target : Target
    space : ParameterSpace
    design : CampaignDesign
        Rollers per frequency and initial-condition distributions; its frequencies are replaced by
        the target's.
    seed : int
        Seed of the one set of initial conditions used by every evaluation.
    settings : SimulationSettings
    n_threads : int, optional

    Notes
    -----
    For a group of ``n`` observed rollers of which ``c`` have the label, and a model fraction
    ``p`` estimated from ``N`` simulated rollers, the term is the binomial deviance
    ``2 [c ln(c / n p) + (n - c) ln((n - c) / n (1 - p))]`` with ``n`` and ``c`` scaled to the
    effective size ``1 / (1/n + 1/N)``: the simulated fraction is itself a binomial estimate, and
    this keeps the confidence regions honest about it. ``p`` is kept within ``0.5/N`` of 0 and 1.
    """

    def __init__(
        self,
        target: Target,
        space: ParameterSpace,
        design: CampaignDesign,
        seed: int,
        settings: SimulationSettings,
        n_threads: int | None = None,
    ) -> None:
        self.target = target
        self.space = space
        self.design = dataclasses.replace(design, frequencies_hz=target.frequencies_hz)
        self.seed = seed
        self.settings = settings
        self.n_threads = n_threads
        self.initial = self.design.sample(seed)
        self.n_evaluations = 0
        self.n_rollers_simulated = 0
        self.history: list[Evaluation] = []
        self._cache: dict[tuple[float, ...], Evaluation] = {}

    @property
    def frequencies_hz(self) -> FloatArray:
        """Simulated frequencies [Hz], shape (F,)."""
        return np.asarray(self.target.frequencies_hz)

    def fractions(
        self,
        params: RollerParameters,
        initial: InitialConditions | None = None,
        settings: SimulationSettings | None = None,
    ) -> dict[str, FloatArray]:
        """Per statistic, the fraction at each target frequency, shape (F,)."""
        initial = self.initial if initial is None else initial
        if "field_T" in self.space.names:
            initial = dataclasses.replace(
                initial, field_mT=np.full(len(initial), params.default_field_mT)
            )
        # Far from the defaults RK4 needs a smaller step: one step for the whole fixed set.
        run = stable_settings(initial, params, settings or self.settings)
        result = simulate(initial, params, run, n_threads=self.n_threads)
        self.n_rollers_simulated += len(initial)
        return label_fractions(result.label, initial.frequency_hz, self.frequencies_hz)

    def __call__(self, x: FloatArray) -> float:
        """The objective (deviance + penalty) at log point ``x``."""
        return self.evaluate(x).objective

    def evaluate(self, x: FloatArray) -> Evaluation:
        """Simulate (or recall) the point ``x`` and score it."""
        x = self.space.clip(x)
        key = tuple(np.round(x, 12).tolist())
        if key in self._cache:
            return self._cache[key]
        fractions = self.fractions(self.space.parameters(x))
        n_sim = self.design.n_per_frequency
        evaluation = Evaluation(
            x=x,
            fractions=fractions,
            deviance=deviance(self.target, self.frequencies_hz, fractions, n_sim),
            penalty=peak_penalty(self.target, self.frequencies_hz, fractions, n_sim),
        )
        self._cache[key] = evaluation
        self.history.append(evaluation)
        self.n_evaluations += 1
        return evaluation

    @property
    def best(self) -> Evaluation:
        """The evaluation with the lowest objective so far."""
        return min(self.history, key=lambda e: e.objective)


def label_fractions(
    labels: NDArray[np.int8], frequency_hz: FloatArray, frequencies: FloatArray
) -> dict[str, FloatArray]:
    """Fraction of each statistic's label at each frequency, shape (F,)."""
    out = {}
    for name, code in _LABEL.items():
        hit = labels == code
        out[name] = np.array([hit[frequency_hz == f].mean() for f in frequencies])
    return out


def effective_size(n_observed: float, n_simulated: float) -> float:
    """``1 / (1/n + 1/N)``: the observed sample size that carries both binomial errors."""
    return 1.0 / (1.0 / n_observed + 1.0 / n_simulated)


def group_fraction(
    fractions: FloatArray, frequencies: FloatArray, group_hz: tuple[float, ...]
) -> float:
    """Mean of the per-frequency fractions over a group's frequencies."""
    idx = [int(np.flatnonzero(np.isclose(frequencies, f))[0]) for f in group_hz]
    return float(np.mean(fractions[idx]))


def deviance(
    target: Target,
    frequencies: FloatArray,
    fractions: dict[str, FloatArray],
    n_per_frequency: int,
) -> float:
    """Binomial deviance of the target's disjoint groups (see :class:`CRNObjective`)."""
    total = 0.0
    for g in target.groups:
        n_sim = n_per_frequency * len(g.frequencies_hz)
        n = effective_size(g.n_rollers, n_sim)
        c = g.count * n / g.n_rollers
        eps = 0.5 / n_sim
        p = min(
            max(group_fraction(fractions[g.statistic], frequencies, g.frequencies_hz), eps), 1 - eps
        )
        total += 2.0 * float(xlogy(c, c / (n * p)) + xlogy(n - c, (n - c) / (n * (1 - p))))
    return max(total, 0.0)  # >= 0 exactly; rounding can leave -1e-13


def peak_penalty(
    target: Target,
    frequencies: FloatArray,
    fractions: dict[str, FloatArray],
    n_per_frequency: int,
) -> float:
    """Sum over the other frequencies f of ``max(0, z_f + PEAK_MARGIN_Z)²``.

    ``z_f = (p_f - p_peak) / sqrt((p_f (1-p_f) + p_peak (1-p_peak)) / n)`` with ``n`` the effective
    size of one frequency (observed and simulated rollers). The penalty is 0 when every other
    frequency is significantly lower than the peak (z_f <= -:data:`PEAK_MARGIN_Z`), which is how
    the paper's "significantly lower at other frequencies" is read.
    """
    row = target.peak
    if row is None:
        return 0.0
    p = fractions[row.statistic]
    eps = 0.5 / n_per_frequency
    p = np.clip(p, eps, 1 - eps)
    k = int(np.flatnonzero(np.isclose(frequencies, row.frequencies_hz[0]))[0])
    n = effective_size(row.per_frequency, n_per_frequency)
    z = (p - p[k]) / np.sqrt((p * (1 - p) + p[k] * (1 - p[k])) / n)
    excess = np.maximum(z + PEAK_MARGIN_Z, 0.0)
    excess[k] = 0.0
    return float(np.sum(excess**2))
