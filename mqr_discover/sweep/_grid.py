"""The sweep grid: a small TOML file read into frozen dataclasses, validated with clear errors.

Sizes are checked from the axes' lengths before any value or point is built
(:data:`~mqr_discover.sweep.MAX_POINTS`, :data:`~mqr_discover.sweep.MAX_ROLLERS_PER_POINT`),
and building and validating a grid take time proportional to its number of points.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from reference_model import (
    MT_PER_T,
    ORIENTATIONS,
    SCHEMES,
    UM_PER_M,
    CampaignDesign,
    InputError,
    RollerParameters,
    SimulationSettings,
)

from .._io import read_toml
from ._settings import AXES, MAX_POINTS, MAX_ROLLERS_PER_POINT, MAX_SWEEP_ROLLERS, RANGE_AXES

#: Top-level keys of a grid file besides ``[axes]``, ``[fixed]`` and ``[figure]``.
SETTINGS_KEYS = (
    "rollers_per_point",
    "seed",
    "scheme",
    "duration_s",
    "radius_um",
    "log_uniform_moment",
    "orientation",
)

#: Version of the point numbering and of the fingerprint; a sweep written under another one
#: is not resumed.
FORMAT = 2

#: The field of points whose grid sets none [mT] (the model's default).
DEFAULT_FIELD_MT = RollerParameters().default_field_mT

AxisValue = float | tuple[float, float]


@dataclass(frozen=True)
class Axis:
    """One swept parameter.

    Attributes
    ----------
    name : str
        One of :data:`AXES`.
    values : tuple
        Its values, in grid order: numbers in the axis' unit, or ``(low, high)`` ranges.
    """

    name: str
    values: tuple[AxisValue, ...]


@dataclass(frozen=True)
class Point:
    """One grid point.

    Attributes
    ----------
    point_id : int
        Position in the grid: the axes in :data:`AXES` order, the last varying fastest.
    values : tuple of (str, value) pairs
        Every parameter of :data:`AXES` that the point sets: swept and fixed alike, and the
        field (the model's default if the grid sets none), in :data:`AXES` order.
    block : int
        Index of the point's (field, frequency) pair, field-major: it keys the random draw.
    """

    point_id: int
    values: tuple[tuple[str, AxisValue], ...]
    block: int

    def get(self, name: str) -> AxisValue | None:
        """The point's value of parameter ``name``, or ``None`` if neither swept nor fixed."""
        return dict(self.values).get(name)

    def describe(self) -> str:
        """``point 3 (frequency_hz=1.5, field_mT=11.2, mobility=4e+13)``, for messages."""
        parts = ", ".join(f"{name}={_show(value)}" for name, value in self.values)
        return f"point {self.point_id} ({parts})"


@dataclass(frozen=True)
class SweepGrid:
    """A parameter sweep: axes, fixed values and the campaign at each point.

    Attributes
    ----------
    axes : tuple of Axis
        Swept parameters, in file order; the grid is their Cartesian product.
    fixed : tuple of (str, value) pairs
        Parameters of :data:`AXES` held at one value (``[fixed]`` table).
    rollers_per_point : int
        Rollers simulated at each point, at most :data:`~mqr_discover.sweep.MAX_ROLLERS_PER_POINT`.
    seed : int
        Seed of the random initial conditions.
    scheme : {"rk4", "paper"}
        Integration scheme.
    duration_s : float
        Simulated time T [s].
    radius_um : float
        Particle radius a [µm].
    log_uniform_moment : bool
        Draw ‖m0‖ log-uniformly instead of uniformly.
    orientation : str
        How the moment's direction is drawn: ``sphere`` (uniform on the sphere) or ``angles``
        (azimuth and elevation uniform in angle); :class:`~reference_model.CampaignDesign`.
    figure_axes : tuple of str
        The one or two axes of the phase diagram (x, then y).

    Raises
    ------
    InputError
        A value out of range or a grid too large (checked from the axes' lengths first).
    """

    axes: tuple[Axis, ...]
    fixed: tuple[tuple[str, AxisValue], ...] = ()
    rollers_per_point: int = CampaignDesign.n_per_frequency
    seed: int = 0
    scheme: str = SimulationSettings.scheme
    duration_s: float = SimulationSettings.duration_s
    radius_um: float = RollerParameters.radius_m * UM_PER_M
    log_uniform_moment: bool = CampaignDesign.log_uniform_moment
    orientation: str = CampaignDesign.orientation
    figure_axes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values of each axis, in ``axes`` (file) order."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def n_points(self) -> int:
        """Number of grid points."""
        return math.prod(self.shape)

    @property
    def n_rollers(self) -> int:
        """Rollers in the whole sweep."""
        return self.n_points * self.rollers_per_point

    @property
    def numbering(self) -> tuple[Axis, ...]:
        """The axes in the order that numbers the points (:data:`AXES` order)."""
        rank = {name: i for i, name in enumerate(AXES)}
        return tuple(sorted(self.axes, key=lambda a: rank[a.name]))

    def values_of(self, name: str) -> tuple[AxisValue, ...]:
        """The values ``name`` takes in the grid: its axis, its fixed value, or ``()``."""
        for axis in self.axes:
            if axis.name == name:
                return axis.values
        fixed = dict(self.fixed)
        return (fixed[name],) if name in fixed else ()

    def points(self) -> list[Point]:
        """Every grid point, in ``point_id`` order (time and memory linear in the points)."""
        fields = self.values_of("field_mT") or (DEFAULT_FIELD_MT,)
        freqs = self.values_of("frequency_hz")
        field_index = {value: i for i, value in enumerate(fields)}
        freq_index = {value: i for i, value in enumerate(freqs)}
        order = self.numbering
        names = [a.name for a in order]
        fixed = dict(self.fixed)
        out = []
        for pid, combo in enumerate(itertools.product(*(a.values for a in order))):
            values = dict(fixed)
            values.update(zip(names, combo, strict=True))
            values.setdefault("field_mT", fields[0])
            block = (
                field_index[values["field_mT"]] * len(freqs) + freq_index[values["frequency_hz"]]
            )
            ordered = tuple((name, values[name]) for name in AXES if name in values)
            out.append(Point(point_id=pid, values=ordered, block=block))
        return out

    def design(self, point: Point) -> CampaignDesign:
        """The random design whose block ``point.block`` is the point's rollers.

        Its frequencies and fields are the grid's, so the block index (field-major) is the
        one ``generate`` uses for the same frequencies and fields: the point's rollers are the
        rollers ``generate`` draws for that (field, frequency) with the same seed.
        """
        speed = point.get("speed_range_um_s") or CampaignDesign.speed_range_um_s
        moment = point.get("moment_range_Am2") or CampaignDesign.moment_range_Am2
        return CampaignDesign(
            frequencies_hz=tuple(float(f) for f in self.values_of("frequency_hz")),  # type: ignore[arg-type]
            fields_mT=tuple(float(b) for b in self.values_of("field_mT"))  # type: ignore[arg-type]
            or (DEFAULT_FIELD_MT,),
            n_per_frequency=self.rollers_per_point,
            speed_range_um_s=speed,  # type: ignore[arg-type]
            moment_range_Am2=moment,  # type: ignore[arg-type]
            log_uniform_moment=self.log_uniform_moment,
            orientation=self.orientation,
        )

    def parameters(self, point: Point) -> RollerParameters:
        """Model parameters [SI] at ``point``."""
        changes: dict[str, float] = {"radius_m": self.radius_um / UM_PER_M}
        field = point.get("field_mT")
        if field is not None:
            changes["field_T"] = float(field) / MT_PER_T  # type: ignore[arg-type]
        common = point.get("mobility")
        for name in ("mu_r", "mu_perp", "mu_t"):
            value = point.get(name) if common is None else common
            if value is not None:
                changes[name] = float(value)  # type: ignore[arg-type]
        return RollerParameters().replace(**changes)

    def settings(self, point: Point) -> SimulationSettings:
        """Numerical settings at ``point``."""
        dt = point.get("dt_s")
        pre = point.get("prealign_s")
        return SimulationSettings(
            scheme=self.scheme,  # type: ignore[arg-type]
            dt_s=None if dt is None else float(dt),  # type: ignore[arg-type]
            duration_s=self.duration_s,
            prealign_s=0.0 if pre is None else float(pre),  # type: ignore[arg-type]
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description, axes in file order; :func:`grid_from_mapping` reads it back."""
        return {
            "rollers_per_point": self.rollers_per_point,
            "seed": self.seed,
            "scheme": self.scheme,
            "duration_s": self.duration_s,
            "radius_um": self.radius_um,
            "log_uniform_moment": self.log_uniform_moment,
            # only when not the default, so that the fingerprint of an earlier grid holds
            **(
                {"orientation": self.orientation}
                if self.orientation != CampaignDesign.orientation
                else {}
            ),
            "axes": {a.name: [_plain(v) for v in a.values] for a in self.axes},
            "fixed": {name: _plain(v) for name, v in self.fixed},
            "figure": dict(zip(("x", "y"), self.figure_axes, strict=False)),
        }

    @property
    def fingerprint(self) -> str:
        """SHA-256 of everything that determines the points and their results: the settings,
        the fixed values, and the axes *in numbering order* with their values in order (the
        same axes listed in another file order are the same points; values in another order
        are not). The figure's axes do not count."""
        payload = self.to_dict()
        del payload["figure"]
        payload["axes"] = [[a.name, [_plain(v) for v in a.values]] for a in self.numbering]
        payload["format"] = FORMAT
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def _plain(value: AxisValue) -> float | list[float]:
    return list(value) if isinstance(value, tuple) else value


def _show(value: AxisValue) -> str:
    if isinstance(value, tuple):
        return f"[{value[0]:g}, {value[1]:g}]"
    return f"{value:g}"


def read_grid(path: str | os.PathLike[str]) -> SweepGrid:
    """Read a sweep grid from a TOML file.

    The file has top-level settings (``rollers_per_point``, ``seed``, ``scheme``,
    ``duration_s``, ``radius_um``, ``log_uniform_moment``), an ``[axes]`` table of lists, an
    optional ``[fixed]`` table of single values and an optional ``[figure]`` table (``x``,
    ``y``: the axes of the phase diagram). An axis is a list of values or a table
    ``{start, stop, num}`` of evenly spaced values.

    Raises
    ------
    InputError
        Not a regular file, too large, invalid TOML, unknown key, a value out of range or a
        grid too large; the message is one line that names the file and the key.
    """
    data = read_toml(path, what="grid file")
    try:
        return grid_from_mapping(data)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from exc


def grid_from_mapping(data: Mapping[str, Any]) -> SweepGrid:
    """Build a :class:`SweepGrid` from the parsed TOML (or :meth:`SweepGrid.to_dict`).

    The number of points is checked from the axes' lengths (a table's ``num``) before any
    value is built.

    Raises
    ------
    InputError
        As :func:`read_grid`, without the file name.
    """
    if not isinstance(data, Mapping):
        raise InputError("a grid is a table of settings with an [axes] table")
    unknown = sorted(set(data) - {*SETTINGS_KEYS, "axes", "fixed", "figure"})
    if unknown:
        raise InputError(f"unknown key(s) {', '.join(map(str, unknown))}")
    axes_table = _table(data, "axes")
    if not axes_table:
        raise InputError("the [axes] table must name at least one axis")
    lengths = {name: _axis_length(name, raw) for name, raw in axes_table.items()}
    _check_size(lengths)
    axes = tuple(Axis(name, _axis_values(name, raw)) for name, raw in axes_table.items())
    fixed = tuple(
        (name, _axis_value(name, raw, f"fixed.{name}"))
        for name, raw in _table(data, "fixed").items()
    )
    figure = _table(data, "figure")
    bad = sorted(set(figure) - {"x", "y"})
    if bad:
        raise InputError(f"unknown key(s) figure.{', figure.'.join(bad)} (use x and y)")
    for key in ("x", "y"):
        if key in figure and not isinstance(figure[key], str):
            raise InputError(f"figure.{key} must be the name of an axis, got {figure[key]!r}")
    settings: dict[str, Any] = {}
    for key, kind in (
        ("rollers_per_point", int),
        ("seed", int),
        ("scheme", str),
        ("duration_s", float),
        ("radius_um", float),
        ("log_uniform_moment", bool),
        ("orientation", str),
    ):
        if key in data:
            settings[key] = _typed(key, data[key], kind)
    return SweepGrid(
        axes=axes,
        fixed=fixed,
        figure_axes=tuple(figure[k] for k in ("x", "y") if k in figure),
        **settings,
    )


def _table(data: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise InputError(f"{key} must be a table ([{key}])")
    return value


def _typed(key: str, value: Any, kind: type) -> Any:
    if kind is float and _is_number(value):
        value = float(value)
        if not math.isfinite(value):
            raise InputError(f"{key} must be a finite number, got {value}")
    if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        wanted = {float: "a number", int: "a whole number", str: "a string", bool: "true/false"}
        raise InputError(f"{key} must be {wanted[kind]}, got {value!r}"[:200])
    return value


def _axis_length(name: str, raw: Any) -> int:
    """The number of values of axis ``name``, read without building them."""
    if name not in AXES:
        raise InputError(f"unknown axis {name!r} (known: {', '.join(AXES)})")
    if isinstance(raw, dict):
        if set(raw) != {"start", "stop", "num"} or name in RANGE_AXES:
            raise InputError(f"axes.{name}: a table axis needs exactly start, stop and num")
        num = _typed(f"axes.{name}.num", raw["num"], int)
        if not 1 <= num <= MAX_POINTS:
            raise InputError(
                f"axes.{name}.num must be between 1 and {MAX_POINTS:,} (the most points a "
                f"grid may have), got {num:,}"
            )
        return int(num)
    if not isinstance(raw, list) or not raw:
        raise InputError(f"axes.{name} must be a non-empty list or a table {{start, stop, num}}")
    return len(raw)


def _check_size(lengths: Mapping[str, int]) -> None:
    """Refuse a grid of more than :data:`MAX_POINTS` points, from the axes' lengths."""
    total = math.prod(lengths.values())
    if total > MAX_POINTS:
        sizes = " x ".join(f"{n:,} ({name})" for name, n in lengths.items())
        raise InputError(
            f"the grid has {sizes} = {total:.3g} points; at most {MAX_POINTS:,} are accepted "
            "(each point is a task and a file): use fewer values or several sweeps"
        )


def _axis_values(name: str, raw: Any) -> tuple[AxisValue, ...]:
    if isinstance(raw, dict):
        raw = _linspace(name, raw)
    values = tuple(_axis_value(name, v, f"axes.{name}") for v in raw)
    if len(set(values)) != len(values):
        raise InputError(f"axes.{name} has repeated values")
    return values


def _linspace(name: str, raw: dict[str, Any]) -> list[float]:
    num = raw["num"]
    start = _typed(f"axes.{name}.start", raw["start"], float)
    stop = _typed(f"axes.{name}.stop", raw["stop"], float)
    if num == 1:
        return [start]
    # Rounded to 12 significant digits so that 0.2 + k * step prints and compares as typed.
    return [float(f"{start + (stop - start) * i / (num - 1):.12g}") for i in range(num)]


def _axis_value(name: str, raw: Any, where: str) -> AxisValue:
    if name not in AXES:
        raise InputError(f"unknown parameter {where!r} (known: {', '.join(AXES)})")
    if name in RANGE_AXES:
        ok = isinstance(raw, list) and len(raw) == 2 and all(_is_number(v) for v in raw)
        if ok:
            low, high = float(raw[0]), float(raw[1])
            ok = math.isfinite(low) and math.isfinite(high) and 0 < low <= high
        if not ok:
            raise InputError(
                f"{where}: each value must be a range [low, high] of finite numbers, "
                f"0 < low <= high, got {raw!r}"[:200]
            )
        return (low, high)
    if not _is_number(raw) or not math.isfinite(raw):
        raise InputError(f"{where}: values must be finite numbers, got {raw!r}"[:200])
    value = float(raw)
    if value < 0 or (value == 0 and name not in ("frequency_hz", "field_mT", "prealign_s")):
        raise InputError(f"{where}: values must be positive, got {raw!r}")
    if name == "field_mT" and 0 < value < sys.float_info.min * MT_PER_T:
        raise InputError(
            f"{where}: a field of {value:g} mT is below what tesla can hold (the smallest normal "
            "float); give 0 or a field of a physical size"
        )
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _validate(grid: SweepGrid) -> None:
    """Check sizes first (from the axes' lengths), then every value once: time linear in the
    axes' lengths, never in the number of points."""
    if not grid.axes or not all(isinstance(a, Axis) and a.name in AXES for a in grid.axes):
        raise InputError(f"axes must be a non-empty tuple of Axis named from {', '.join(AXES)}")
    _check_size({a.name: len(a.values) for a in grid.axes})
    rpp = grid.rollers_per_point
    if not isinstance(rpp, int) or isinstance(rpp, bool) or not 1 <= rpp <= MAX_ROLLERS_PER_POINT:
        raise InputError(
            f"rollers_per_point must be a whole number from 1 to {MAX_ROLLERS_PER_POINT:,} (a "
            f"point is simulated in one worker's memory), got {rpp!r}"
        )
    if grid.n_rollers > MAX_SWEEP_ROLLERS:
        raise InputError(
            f"the sweep has {grid.n_points:,} points x {rpp:,} rollers = {grid.n_rollers:.3g} "
            f"rollers, more than the {MAX_SWEEP_ROLLERS:.0e} one sweep may simulate"
        )
    names = [a.name for a in grid.axes] + [name for name, _ in grid.fixed]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise InputError(f"{', '.join(repeated)} both swept and fixed (or given twice)")
    if "frequency_hz" not in names:
        raise InputError("frequency_hz must be an axis or a fixed value")
    if "mobility" in names and {"mu_r", "mu_perp", "mu_t"} & set(names):
        raise InputError("give either mobility (all three) or mu_r/mu_perp/mu_t, not both")
    if not isinstance(grid.seed, int) or not 0 <= grid.seed < 2**63:
        raise InputError(f"seed must be a whole number from 0 to 2^63 - 1, got {grid.seed!r}")
    if grid.scheme not in SCHEMES:
        raise InputError(f"scheme must be one of {', '.join(SCHEMES)}, got {grid.scheme!r}")
    if grid.orientation not in ORIENTATIONS:
        raise InputError(f"orientation must be one of {', '.join(ORIENTATIONS)}")
    for key in ("duration_s", "radius_um"):
        value = getattr(grid, key)
        if not (_is_number(value) and math.isfinite(value) and value > 0):
            raise InputError(f"{key} must be a positive finite number, got {value!r}")
    swept = [a.name for a in grid.axes]
    for name in grid.figure_axes:
        if name not in swept:
            raise InputError(f"figure axis {name!r} is not one of the axes ({', '.join(swept)})")
    if len(set(grid.figure_axes)) != len(grid.figure_axes) or len(grid.figure_axes) > 2:
        raise InputError("figure x and y must be different axes")
    _validate_values(grid)


def _validate_values(grid: SweepGrid) -> None:
    """Each value where the model checks it: the radius and every mobility in
    :class:`RollerParameters`, every step with the duration in :class:`SimulationSettings`."""
    where = {a.name: f"axes.{a.name}" for a in grid.axes} | {
        name: f"fixed.{name}" for name, _ in grid.fixed
    }
    try:
        RollerParameters(radius_m=grid.radius_um / UM_PER_M)
    except ValueError as exc:
        raise InputError(f"radius_um: {exc}") from None
    for name in ("mobility", "mu_r", "mu_perp", "mu_t"):
        for value in grid.values_of(name):
            try:
                RollerParameters(mu_r=float(value))  # type: ignore[arg-type]
            except ValueError as exc:
                raise InputError(f"{where[name]}: {exc}") from None
    steps = grid.values_of("dt_s") or (None,)
    for dt in steps:
        try:
            SimulationSettings(scheme=grid.scheme, dt_s=dt, duration_s=grid.duration_s)  # type: ignore[arg-type]
        except ValueError as exc:
            key = where.get("dt_s", "duration_s") if dt is not None else "duration_s"
            raise InputError(f"{key}: {exc}") from None
