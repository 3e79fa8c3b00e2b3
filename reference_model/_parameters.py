"""Physical parameters and numerical settings of the reference model (SI units)."""

from __future__ import annotations

import dataclasses
import enum
import math
import sys
from dataclasses import dataclass
from typing import Literal

from ._errors import InputError
from ._schema import MT_PER_T

Scheme = Literal["rk4", "paper"]
"""Integration scheme: ``"rk4"`` (default, continuous ODE) or ``"paper"`` (rotate–project)."""

SCHEMES: tuple[Scheme, ...] = ("rk4", "paper")

#: Default time step of each scheme [s], chosen by the convergence study in
#: ``bench/convergence.py`` (README, "Choice of integrator").
DEFAULT_DT_S: dict[str, float] = {"rk4": 5e-3, "paper": 1e-4}

#: Field magnitude B0 of the paper [T], used where neither the rollers nor the parameters give one.
DEFAULT_FIELD_T = 11.2e-3
#: At most this many integration steps per label sample interval (dt >= 10 ns at 10 ms).
MAX_STEPS_PER_SAMPLE = 1_000_000
#: At most this many label sample intervals in a simulation (10^6 s at 10 ms).
MAX_SAMPLE_INTERVALS = 100_000_000

#: Default common value of the three mobilities [1/(N m s)] (not calibrated: see :class:`RollerParameters`).
DEFAULT_MOBILITY = 5e13


#: Plausible field magnitudes B0 of these experiments [T] (0.1 to 100 mT) and particle radii
#: [m] (0.1 to 100 µm): a parameter file's value outside them is a unit typed wrong
#: (:func:`unit_slip`).
PLAUSIBLE_FIELD_T = (1e-4, 0.1)
PLAUSIBLE_RADIUS_M = (1e-7, 1e-4)

#: The units a field or a radius is typed in by mistake, with their factor to SI.
_SLIPS: dict[str, tuple[tuple[str, float], ...]] = {
    "field_T": (("mT", 1e-3), ("gauss", 1e-4), ("uT", 1e-6)),
    "radius_m": (("um", 1e-6), ("mm", 1e-3), ("nm", 1e-9)),
}


def unit_slip(name: str, value: float) -> str | None:
    """Why ``value`` of ``field_T`` or ``radius_m`` is implausible, naming the likely slip of
    unit, or None when it lies in :data:`PLAUSIBLE_FIELD_T` / :data:`PLAUSIBLE_RADIUS_M`.

    >>> unit_slip("field_T", 11.2)
    'field_T 11.2 T is outside 0.0001 to 0.1 T: typed in mT? (11.2 mT is 0.0112 T)'
    """
    low, high = PLAUSIBLE_FIELD_T if name == "field_T" else PLAUSIBLE_RADIUS_M
    if low <= value <= high:
        return None
    unit = "T" if name == "field_T" else "m"
    text = f"{name} {value:g} {unit} is outside {low:g} to {high:g} {unit}"
    for slip, factor in _SLIPS[name]:
        if low <= value * factor <= high:
            return f"{text}: typed in {slip}? ({value:g} {slip} is {value * factor:g} {unit})"
    return text


def field_slip_mT(field_mT: float) -> str | None:
    """Why a field given in mT (an option) is implausible, naming the likely slip (gauss for
    mT, T for mT), or None within :data:`PLAUSIBLE_FIELD_T`.

    >>> field_slip_mT(112)
    '112 mT is outside the 0.1 to 100 mT of these experiments: typed in gauss? (112 G is 11.2 mT)'
    """
    low, high = (b * MT_PER_T for b in PLAUSIBLE_FIELD_T)
    if low <= field_mT <= high:
        return None
    text = f"{field_mT:g} mT is outside the {low:g} to {high:g} mT of these experiments"
    if field_mT > high and low <= field_mT / 10 <= high:
        return f"{text}: typed in gauss? ({field_mT:g} G is {field_mT / 10:g} mT)"
    if field_mT < low and low <= field_mT * MT_PER_T <= high:
        return f"{text}: typed in T? ({field_mT:g} T is {field_mT * MT_PER_T:g} mT)"
    return text


class Label(enum.IntEnum):
    """Motion class of a trajectory; the integer is the code stored in arrays."""

    REGULAR = 0
    """Clockwise turning, with the field (mean turning angle < -threshold)."""
    ANOMALOUS = 1
    """Counter-clockwise turning, against the field (mean turning angle > +threshold)."""
    STRAIGHT = 2
    """The absolute mean turning angle is at most the threshold."""

    @property
    def text(self) -> str:
        """Lower-case name used in files (``regular`` | ``anomalous`` | ``straight``)."""
        return self.name.lower()


LABEL_NAMES: tuple[str, ...] = tuple(label.text for label in Label)


@dataclass(frozen=True)
class RollerParameters:
    """Particle and medium parameters of the MQR model (paper Eqs. 1–2, Appendix B).

    Attributes
    ----------
    radius_m : float
        Particle radius a [m]. The paper's Eq. 2 calls ``a`` the diameter, its Appendix B the
        radius; we use the radius of the 21.6 µm particles.
    field_T : float or None
        Magnitude B0 of the rotating field [T] that every roller must have, or ``None``
        (default): each roller's own field, ``InitialConditions.field_mT``, which is the one
        source of truth for the field. When set, :func:`~reference_model.simulate` refuses
        rollers with another field instead of silently ignoring this value, and initial
        conditions built without a field get this one.
    mu_r : float
        Rolling mobility μ_r (in-plane rotation) [1/(N m s)].
    mu_perp : float
        Sliding mobility μ_⊥ (rotation about z) [1/(N m s)].
    mu_t : float
        Tangential mobility μ̃_t [1/(N m s)].

    Notes
    -----
    The paper's Table S1 is not available. With the bulk Stokes value 1/(8πηa³) ≈ 2.3e16 every
    roller locks to the field (no anomalous roller at all), so the three mobilities default to a
    common calibrated value of 5e13, which gives ≈ 2.8 % anomalous rollers over the paper's
    campaign (paper: 3.2 %). ``bench/calibration.py`` reproduces that calibration.
    """

    radius_m: float = 10.8e-6
    field_T: float | None = None
    mu_r: float = DEFAULT_MOBILITY
    mu_perp: float = DEFAULT_MOBILITY
    mu_t: float = DEFAULT_MOBILITY

    def __post_init__(self) -> None:
        for name in ("radius_m", "mu_r", "mu_perp", "mu_t"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= sys.float_info.min):
                raise InputError(
                    f"{name} must be a positive finite number of at least "
                    f"{sys.float_info.min:.3g} (the smallest normal float), got {value!r}"
                )
        if self.field_T is not None and not (math.isfinite(self.field_T) and self.field_T >= 0):
            raise InputError(f"field_T must be a non-negative finite number, got {self.field_T!r}")
        g = self.radius_m * self.mu_t
        if not (math.isfinite(g) and g >= sys.float_info.min and math.isfinite(self.mu_r / g)):
            raise InputError(
                f"radius_m {self.radius_m!r} and the mobilities mu_r {self.mu_r!r}, mu_t "
                f"{self.mu_t!r} give a coupling c = mu_r / (a mu_t) or drift g = a mu_t that is "
                "not a finite positive number: give values of a physical size"
            )

    def replace(self, **changes: float | None) -> RollerParameters:
        """A copy with the given fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]

    @property
    def default_field_mT(self) -> float:
        """Field [mT] of rollers built without one: ``field_T`` if set, else the paper's B0."""
        return (DEFAULT_FIELD_T if self.field_T is None else self.field_T) * MT_PER_T

    @property
    def c(self) -> float:
        """Coupling c = μ_r / (a μ̃_t) of velocity to in-plane rotation [1/m]."""
        return self.mu_r / (self.radius_m * self.mu_t)

    @property
    def g(self) -> float:
        """Magnetic drift coefficient g = a μ̃_t [m/(s A m² T)]: v = v_e + g m_z (B_x, B_y)."""
        return self.radius_m * self.mu_t


@dataclass(frozen=True)
class SimulationSettings:
    """Numerical settings of one simulation.

    Attributes
    ----------
    scheme : {"rk4", "paper"}
        ``"rk4"``: classical fourth-order Runge–Kutta on the continuous ODE, renormalising ‖m‖
        and the unit direction of v_e after every step (default, converged at 5 ms).
        ``"paper"``: the publication's rotate–project update (first order; needs ≈ 0.1 ms).
    dt_s : float or None
        Time step [s]; ``None`` takes the scheme's default (:data:`DEFAULT_DT_S`).
    duration_s : float
        Simulated time T [s].
    sample_interval_s : float
        Interval Δt_s of the velocity samples that define the label [s]; a multiple of dt.
    label_threshold_deg : float
        A trajectory is straight if its absolute mean turning angle is at most this [deg].
    prealign_s : float
        Pre-alignment time T_pre [s]: the field turns for this long before the electric field
        is switched on, over t in [-T_pre, 0] (the field keeps its phase convention, so it
        points along +x at t = 0, when the electric field comes on). Meanwhile there is no
        Quincke rolling (v_e = 0) and the moment relaxes under the magnetic torque alone;
        the simulation then starts from that moment. 0 (default) switches both fields on
        together.
    """

    scheme: Scheme = "rk4"
    dt_s: float | None = None
    duration_s: float = 10.0
    sample_interval_s: float = 0.01
    label_threshold_deg: float = 0.01
    prealign_s: float = 0.0

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise InputError(f"scheme must be one of {', '.join(SCHEMES)}, got {self.scheme!r}")
        if self.dt_s is not None and not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise InputError(f"dt_s must be positive, got {self.dt_s!r}")
        if not (math.isfinite(self.duration_s) and self.duration_s > 0):
            raise InputError(f"duration_s must be positive, got {self.duration_s!r}")
        if not (math.isfinite(self.label_threshold_deg) and self.label_threshold_deg >= 0):
            raise InputError(
                f"label_threshold_deg must be a finite number >= 0 [deg], got "
                f"{self.label_threshold_deg!r}"
            )
        steps_per_sample(self.sample_interval_s, self.dt)
        n_intervals(self.duration_s, self.sample_interval_s)
        pre = self.prealign_s
        if (
            isinstance(pre, bool)
            or not isinstance(pre, int | float)
            or not (math.isfinite(pre) and pre >= 0)
        ):
            raise InputError(f"prealign_s must be a finite number >= 0 [s], got {pre!r}")
        if pre / self.dt > MAX_SAMPLE_INTERVALS:
            raise InputError(
                f"the pre-alignment {pre:g} s is {pre / self.dt:.3g} steps of {self.dt:g} s "
                f"(at most {MAX_SAMPLE_INTERVALS})"
            )

    @property
    def dt(self) -> float:
        """Time step in use [s]."""
        return DEFAULT_DT_S[self.scheme] if self.dt_s is None else self.dt_s

    @property
    def steps_per_sample(self) -> int:
        """Integration steps per label sample interval."""
        return steps_per_sample(self.sample_interval_s, self.dt)

    @property
    def prealign_steps(self) -> int:
        """Integration steps of the pre-alignment: the fewest of at most dt (0 without one)."""
        if self.prealign_s == 0:
            return 0
        return max(1, math.ceil(self.prealign_s / self.dt * (1.0 - 1e-12)))

    @property
    def n_samples(self) -> int:
        """Number of label samples, t = 0, Δt_s, …, T."""
        return n_intervals(self.duration_s, self.sample_interval_s) + 1


def _whole_ratio(numerator: float, denominator: float, what: str) -> int:
    ratio = numerator / denominator
    if not math.isfinite(ratio):  # a subnormal step (5e-324) makes the ratio overflow
        raise InputError(f"{what} (ratio {ratio:.6g})")
    k = round(ratio)
    if k < 1 or abs(ratio - k) > 1e-6 * max(1.0, ratio):
        raise InputError(f"{what} (ratio {ratio:.6g})")
    return int(k)


def steps_per_sample(interval_s: float, dt_s: float) -> int:
    """Number of steps of size ``dt_s`` in ``interval_s``; raises if not a whole number."""
    if not (math.isfinite(interval_s) and interval_s > 0):
        raise InputError(f"sample interval must be positive, got {interval_s!r}")
    ratio = interval_s / dt_s
    if ratio > MAX_STEPS_PER_SAMPLE + 0.5:  # also inf, from a subnormal step
        raise InputError(
            f"dt {dt_s:g} s is too small: {ratio:.3g} steps per {interval_s:g} s sample interval "
            f"(at most {MAX_STEPS_PER_SAMPLE})"
        )
    return _whole_ratio(
        interval_s, dt_s, f"the interval {interval_s:g} s must be a whole multiple of dt {dt_s:g} s"
    )


def n_intervals(duration_s: float, interval_s: float) -> int:
    """Number of sample intervals in ``duration_s``; raises if not a whole number."""
    ratio = duration_s / interval_s
    if ratio > MAX_SAMPLE_INTERVALS:
        raise InputError(
            f"the duration {duration_s:g} s is {ratio:.3g} sample intervals of {interval_s:g} s "
            f"(at most {MAX_SAMPLE_INTERVALS})"
        )
    return _whole_ratio(
        duration_s,
        interval_s,
        f"the duration {duration_s:g} s must be a whole multiple of the interval {interval_s:g} s",
    )
