"""The sweep grid: a small TOML file read into frozen dataclasses, validated with clear errors."""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from reference_model import (
    DEFAULT_FIELD_T,
    MT_PER_T,
    ORIENTATIONS,
    SCHEMES,
    UM_PER_M,
    CampaignDesign,
    RollerParameters,
    SimulationSettings,
)

#: Axes a grid may sweep, with their unit and meaning.
AXES: dict[str, str] = {
    "frequency_hz": "field frequency f [Hz]",
    "field_mT": "field magnitude B0 [mT]",
    "mobility": "common value of the three mobilities mu_r = mu_perp = mu_t [1/(N m s)]",
    "mu_r": "rolling mobility [1/(N m s)]",
    "mu_perp": "sliding mobility [1/(N m s)]",
    "mu_t": "tangential mobility [1/(N m s)]",
    "moment_range_Am2": "range [low, high] of the initial moment magnitude |m0| [A m^2]",
    "speed_range_um_s": "range [low, high] of the initial speed v0 [um/s]",
    "dt_s": "time step [s]",
}

#: Axes whose values are ranges ``[low, high]``; the others are numbers.
RANGE_AXES = ("moment_range_Am2", "speed_range_um_s")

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
        Position in the grid (last axis varies fastest).
    values : tuple of (str, value) pairs
        Every parameter of :data:`AXES` that the point sets: swept and fixed alike.
    block : int
        Index of the point's (field, frequency) pair, field-major: it keys the random draw.
    """

    point_id: int
    values: tuple[tuple[str, AxisValue], ...]
    block: int

    def get(self, name: str) -> AxisValue | None:
        """The point's value of parameter ``name``, or ``None`` if neither swept nor fixed."""
        return dict(self.values).get(name)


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
        Rollers simulated at each point.
    seed : int
        Seed of the random initial conditions.
    scheme : {"rk4", "paper"}
        Integration scheme.
    duration_s : float
        Simulated time T [s].
    radius_um : float
        Particle radius a [µm].
    log_uniform_moment : bool
        Draw |m0| log-uniformly instead of uniformly.
    orientation : str
        How the moment's direction is drawn: ``sphere`` (uniform on the sphere) or ``angles``
        (azimuth and elevation uniform in angle); :class:`~reference_model.CampaignDesign`.
    figure_axes : tuple of str
        The one or two axes of the phase diagram (x, then y).
    """

    axes: tuple[Axis, ...]
    fixed: tuple[tuple[str, AxisValue], ...] = ()
    rollers_per_point: int = 10_000
    seed: int = 0
    scheme: str = "rk4"
    duration_s: float = 10.0
    radius_um: float = 10.8
    log_uniform_moment: bool = False
    orientation: str = "sphere"
    figure_axes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values of each axis."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def n_points(self) -> int:
        """Number of grid points."""
        return math.prod(self.shape)

    @property
    def n_rollers(self) -> int:
        """Rollers in the whole sweep."""
        return self.n_points * self.rollers_per_point

    def values_of(self, name: str) -> tuple[AxisValue, ...]:
        """The values ``name`` takes in the grid: its axis, its fixed value, or ``()``."""
        for axis in self.axes:
            if axis.name == name:
                return axis.values
        fixed = dict(self.fixed)
        return (fixed[name],) if name in fixed else ()

    def points(self) -> list[Point]:
        """Every grid point, in ``point_id`` order."""
        fields = self.values_of("field_mT") or (DEFAULT_FIELD_T * MT_PER_T,)
        freqs = self.values_of("frequency_hz")
        out = []
        for pid, combo in enumerate(itertools.product(*(a.values for a in self.axes))):
            values = dict(self.fixed)
            values.update(zip((a.name for a in self.axes), combo, strict=True))
            values.setdefault("field_mT", fields[0])
            block = fields.index(values["field_mT"]) * len(freqs) + freqs.index(
                values["frequency_hz"]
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
            or (DEFAULT_FIELD_T * MT_PER_T,),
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
        return SimulationSettings(
            scheme=self.scheme,  # type: ignore[arg-type]
            dt_s=None if dt is None else float(dt),  # type: ignore[arg-type]
            duration_s=self.duration_s,
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description; :func:`grid_from_mapping` reads it back."""
        return {
            "rollers_per_point": self.rollers_per_point,
            "seed": self.seed,
            "scheme": self.scheme,
            "duration_s": self.duration_s,
            "radius_um": self.radius_um,
            "log_uniform_moment": self.log_uniform_moment,
            # only when not the default, so that the fingerprint of an earlier grid holds
            **({"orientation": self.orientation} if self.orientation != "sphere" else {}),
            "axes": {a.name: [_plain(v) for v in a.values] for a in self.axes},
            "fixed": {name: _plain(v) for name, v in self.fixed},
            "figure": dict(zip(("x", "y"), self.figure_axes, strict=False)),
        }

    @property
    def fingerprint(self) -> str:
        """SHA-256 of everything that determines the results (not the figure's axes)."""
        payload = self.to_dict()
        del payload["figure"]
        text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def _plain(value: AxisValue) -> float | list[float]:
    return list(value) if isinstance(value, tuple) else value


def read_grid(path: str | os.PathLike[str]) -> SweepGrid:
    """Read a sweep grid from a TOML file.

    The file has top-level settings (``rollers_per_point``, ``seed``, ``scheme``,
    ``duration_s``, ``radius_um``, ``log_uniform_moment``), an ``[axes]`` table of lists, an
    optional ``[fixed]`` table of single values and an optional ``[figure]`` table (``x``,
    ``y``: the axes of the phase diagram). An axis is a list of values or a table
    ``{start, stop, num}`` of evenly spaced values.

    Raises
    ------
    ValueError
        Unreadable file, invalid TOML, unknown key or a value out of range; the message is one
        line that names the file and the key.
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read grid file {path}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{path} is not valid TOML: {exc}") from exc
    try:
        return grid_from_mapping(data)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from exc


def grid_from_mapping(data: Mapping[str, Any]) -> SweepGrid:
    """Build a :class:`SweepGrid` from the parsed TOML (or :meth:`SweepGrid.to_dict`)."""
    unknown = sorted(set(data) - {*SETTINGS_KEYS, "axes", "fixed", "figure"})
    if unknown:
        raise ValueError(f"unknown key(s) {', '.join(unknown)}")
    axes_table = _table(data, "axes")
    if not axes_table:
        raise ValueError("the [axes] table must name at least one axis")
    axes = tuple(Axis(name, _axis_values(name, raw)) for name, raw in axes_table.items())
    fixed = tuple(
        (name, _axis_value(name, raw, f"fixed.{name}"))
        for name, raw in _table(data, "fixed").items()
    )
    figure = _table(data, "figure")
    bad = sorted(set(figure) - {"x", "y"})
    if bad:
        raise ValueError(f"unknown key(s) figure.{', figure.'.join(bad)} (use x and y)")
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
        figure_axes=tuple(str(figure[k]) for k in ("x", "y") if k in figure),
        **settings,
    )


def _table(data: Mapping[str, Any], key: str) -> dict[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ValueError(f"{key} must be a table ([{key}])")
    return value


def _typed(key: str, value: Any, kind: type) -> Any:
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        raise ValueError(f"{key} must be {'a number' if kind is float else kind.__name__}")
    return value


def _axis_values(name: str, raw: Any) -> tuple[AxisValue, ...]:
    if name not in AXES:
        raise ValueError(f"unknown axis {name!r} (known: {', '.join(AXES)})")
    if isinstance(raw, dict):
        raw = _linspace(name, raw)
    if not isinstance(raw, list) or not raw:
        raise ValueError(f"axes.{name} must be a non-empty list or a table {{start, stop, num}}")
    values = tuple(_axis_value(name, v, f"axes.{name}") for v in raw)
    if len(set(values)) != len(values):
        raise ValueError(f"axes.{name} has repeated values")
    return values


def _linspace(name: str, raw: dict[str, Any]) -> list[float]:
    if set(raw) != {"start", "stop", "num"} or name in RANGE_AXES:
        raise ValueError(f"axes.{name}: a table axis needs exactly start, stop and num")
    num = raw["num"]
    if not isinstance(num, int) or isinstance(num, bool) or num < 1:
        raise ValueError(f"axes.{name}.num must be a positive integer")
    start = _typed(f"axes.{name}.start", raw["start"], float)
    stop = _typed(f"axes.{name}.stop", raw["stop"], float)
    if num == 1:
        return [start]
    # Rounded to 12 significant digits so that 0.2 + k * step prints and compares as typed.
    return [float(f"{start + (stop - start) * i / (num - 1):.12g}") for i in range(num)]


def _axis_value(name: str, raw: Any, where: str) -> AxisValue:
    if name not in AXES:
        raise ValueError(f"unknown parameter {where!r} (known: {', '.join(AXES)})")
    if name in RANGE_AXES:
        ok = isinstance(raw, list) and len(raw) == 2 and all(_is_number(v) for v in raw)
        if not ok or not 0 < raw[0] <= raw[1]:
            raise ValueError(f"{where}: each value must be a range [low, high], 0 < low <= high")
        return (float(raw[0]), float(raw[1]))
    if not _is_number(raw) or not math.isfinite(raw):
        raise ValueError(f"{where}: values must be numbers, got {raw!r}")
    value = float(raw)
    if value < 0 or (value == 0 and name != "frequency_hz" and name != "field_mT"):
        raise ValueError(f"{where}: values must be positive, got {raw!r}")
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _validate(grid: SweepGrid) -> None:
    names = [a.name for a in grid.axes] + [name for name, _ in grid.fixed]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise ValueError(f"{', '.join(repeated)} both swept and fixed")
    if "frequency_hz" not in names:
        raise ValueError("frequency_hz must be an axis or a fixed value")
    if "mobility" in names and {"mu_r", "mu_perp", "mu_t"} & set(names):
        raise ValueError("give either mobility (all three) or mu_r/mu_perp/mu_t, not both")
    if grid.rollers_per_point < 1:
        raise ValueError("rollers_per_point must be >= 1")
    if grid.seed < 0:
        raise ValueError("seed must be >= 0")
    if grid.scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {', '.join(SCHEMES)}, got {grid.scheme!r}")
    if grid.orientation not in ORIENTATIONS:
        raise ValueError(f"orientation must be one of {', '.join(ORIENTATIONS)}")
    if not (math.isfinite(grid.duration_s) and grid.duration_s > 0):
        raise ValueError("duration_s must be positive")
    if not (math.isfinite(grid.radius_um) and grid.radius_um > 0):
        raise ValueError("radius_um must be positive")
    swept = [a.name for a in grid.axes]
    for name in grid.figure_axes:
        if name not in swept:
            raise ValueError(f"figure axis {name!r} is not one of the axes ({', '.join(swept)})")
    if len(set(grid.figure_axes)) != len(grid.figure_axes):
        raise ValueError("figure x and y must be different axes")
    for point in grid.points():
        grid.settings(point)  # dt must divide the label interval, etc.
        grid.parameters(point)
