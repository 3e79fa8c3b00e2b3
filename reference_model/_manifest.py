"""The typed ``manifest.json`` of a dataset directory: what was simulated, how, and with what.

:class:`Manifest` round-trips :class:`RollerParameters`, :class:`SimulationSettings` and
:class:`CampaignDesign` through JSON, and :meth:`Manifest.from_dict` checks a manifest read from
disk (schema version, types, ranges) so that a malformed one is one clear error, not a
traceback deep inside a computation. Reading and writing the file, and stamping a new manifest
with the time and the environment, is :mod:`mqr_discover`'s job.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ._errors import InputError
from ._initial import CampaignDesign
from ._parameters import (
    DEFAULT_DT_S,
    DEFAULT_MOBILITY,
    LABEL_NAMES,
    RollerParameters,
    SimulationSettings,
)
from ._schema import PARAMETER_UNITS, SCHEMA_VERSION, SUPPORTED_SCHEMA_VERSIONS


@dataclass(frozen=True)
class Provenance:
    """How a dataset was asked for.

    Attributes
    ----------
    command : str or None
        The command line, if it came from the CLI.
    preset : str or None
        Name of the campaign preset.
    keep_per_frequency : int or None
        Trajectories kept per (field, frequency) block.
    initial_conditions : str or None
        The initial-conditions file simulated instead of a random design.
    derived_from : str or None
        The dataset this one was re-labelled from.
    """

    command: str | None = None
    preset: str | None = None
    keep_per_frequency: int | None = None
    initial_conditions: str | None = None
    derived_from: str | None = None


@dataclass(frozen=True)
class Manifest:
    """``manifest.json`` of a dataset directory.

    Attributes
    ----------
    params : RollerParameters
        Model parameters (SI).
    settings : SimulationSettings
        Scheme, dt [s], duration [s], label sampling [s] and threshold [deg].
    n_rollers : int
        Rows of ``rollers.parquet``.
    counts : dict of str to int
        Rollers per label (``regular``, ``anomalous``, ``straight``).
    counts_per_frequency : tuple of dict
        Per (field, frequency): ``field_mT``, ``frequency_hz``, the three label counts,
        ``total``, ``anomalous_pct``.
    seed : int or None
        Seed of the random design (None for given initial conditions).
    design : CampaignDesign or None
        The random design, if the rollers were drawn from one.
    trajectory_interval_s : float or None
        Interval of the kept trajectories [s] (None when none were kept).
    n_trajectories : int
        Rollers with a row in ``trajectories.parquet``.
    wall_time_s : float or None
        Simulation wall time [s].
    provenance : Provenance
    environment : dict of str to str or None
        Python, platform, package versions and git commit of the code that wrote it.
    created_utc : str
        ISO time of writing.
    version : str
        Package version that wrote it.
    schema_version : int
    mobilities_stated : bool
        False when the manifest gives the three mobilities as ``null`` (unknown, e.g. data from
        elsewhere that ``fit-sindy`` is to estimate them from): ``params`` then holds
        placeholders, and ``to_dict`` writes ``null`` again.
    """

    params: RollerParameters
    settings: SimulationSettings
    n_rollers: int
    counts: dict[str, int]
    counts_per_frequency: tuple[dict[str, Any], ...] = ()
    seed: int | None = None
    design: CampaignDesign | None = None
    trajectory_interval_s: float | None = None
    n_trajectories: int = 0
    wall_time_s: float | None = None
    provenance: Provenance = field(default_factory=Provenance)
    environment: dict[str, str | None] = field(default_factory=dict)
    created_utc: str = ""
    version: str = ""
    schema_version: int = SCHEMA_VERSION
    mobilities_stated: bool = True

    @property
    def frequencies_hz(self) -> list[float]:
        """Distinct frequencies of the dataset [Hz], sorted."""
        return sorted({float(r["frequency_hz"]) for r in self.counts_per_frequency})

    @property
    def fields_mT(self) -> list[float]:
        """Distinct field magnitudes of the dataset [mT], sorted."""
        return sorted({float(r["field_mT"]) for r in self.counts_per_frequency})

    def to_dict(self) -> dict[str, Any]:
        """The JSON object written to ``manifest.json``."""
        s = self.settings
        parameters: dict[str, Any] = dataclasses.asdict(self.params)
        if not self.mobilities_stated:
            parameters.update(dict.fromkeys(MOBILITIES))
        return {
            "schema_version": self.schema_version,
            "package": "mqr-discover",
            "version": self.version,
            "created_utc": self.created_utc,
            "parameters": parameters,
            "parameter_units": PARAMETER_UNITS,
            "scheme": s.scheme,
            "dt_s": s.dt,
            "sample_interval_s": s.sample_interval_s,
            "duration_s": s.duration_s,
            "label_threshold_deg": s.label_threshold_deg,
            "prealign_s": s.prealign_s,
            "seed": self.seed,
            "frequencies_hz": self.frequencies_hz,
            "fields_mT": self.fields_mT,
            "n_per_frequency": None if self.design is None else self.design.n_per_frequency,
            "design": None if self.design is None else dataclasses.asdict(self.design),
            "n_rollers": self.n_rollers,
            "counts": dict(self.counts),
            "counts_per_frequency": list(self.counts_per_frequency),
            "trajectory_interval_s": self.trajectory_interval_s,
            "n_trajectories": self.n_trajectories,
            "wall_time_s": self.wall_time_s,
            **dataclasses.asdict(self.provenance),
            "environment": dict(self.environment),
        }

    @classmethod
    def from_dict(cls, data: Any, where: str = "manifest") -> Manifest:
        """Check and convert a parsed ``manifest.json``.

        Raises
        ------
        InputError
            For an unknown schema version, a missing or mistyped entry, or parameters out of
            range; the message names ``where`` and the entry.
        """
        d = _Reader(data, where)
        version = d.integer("schema_version")
        if version not in SUPPORTED_SCHEMA_VERSIONS:
            raise InputError(
                f"{where}: schema_version {version} is not supported by this version of "
                f"mqr-discover (it reads {', '.join(map(str, SUPPORTED_SCHEMA_VERSIONS))})"
            )
        params, stated = _parameters(d)
        scheme = d.text("scheme") if d.get("scheme") is not None else "rk4"
        interval = d.number("sample_interval_s")
        settings = d.build(
            "settings",
            SimulationSettings,
            {
                "scheme": scheme,
                # absent from data made elsewhere: the largest step of at most the scheme's
                # default that divides the label interval (to re-simulate these rollers)
                "dt_s": d.number("dt_s") if d.get("dt_s") is not None else _step(scheme, interval),
                "duration_s": d.number("duration_s"),
                "sample_interval_s": interval,
                "label_threshold_deg": d.number("label_threshold_deg"),
                # absent from manifests written before the pre-alignment existed
                "prealign_s": d.optional_number("prealign_s") or 0.0,
            },
        )
        design = None
        if d.get("design") is not None:
            raw = dict(d.mapping("design"))
            for key in ("frequencies_hz", "fields_mT", "speed_range_um_s", "moment_range_Am2"):
                if isinstance(raw.get(key), list):
                    raw[key] = tuple(raw[key])
            design = d.build("design", CampaignDesign, raw)
        counts = d.mapping("counts")
        if set(counts) != set(LABEL_NAMES) or not all(_is_int(v) for v in counts.values()):
            raise InputError(f"{where}: 'counts' must give an integer for each of {LABEL_NAMES}")
        blocks = d.get("counts_per_frequency") or []
        if not isinstance(blocks, list) or not all(
            isinstance(b, dict) and all(_is_number(b.get(k)) for k in ("frequency_hz", "field_mT"))
            for b in blocks
        ):
            raise InputError(
                f"{where}: 'counts_per_frequency' must be a list of blocks, each with its "
                "frequency_hz and field_mT"
            )
        provenance = Provenance(**{f.name: d.get(f.name) for f in dataclasses.fields(Provenance)})
        manifest = cls(
            params=params,
            settings=settings,
            n_rollers=d.integer("n_rollers"),
            counts={k: int(v) for k, v in counts.items()},
            counts_per_frequency=tuple(blocks),
            seed=d.optional_integer("seed"),
            design=design,
            trajectory_interval_s=d.optional_number("trajectory_interval_s"),
            n_trajectories=d.optional_integer("n_trajectories") or 0,
            wall_time_s=d.optional_number("wall_time_s"),
            provenance=provenance,
            environment=dict(d.get("environment") or {}),
            created_utc=str(d.get("created_utc") or ""),
            version=str(d.get("version") or ""),
            schema_version=version,
            mobilities_stated=stated,
        )
        for key in ("frequencies_hz", "fields_mT"):  # written for readers; they follow the blocks
            listed = d.get(key)
            if listed is not None and listed != getattr(manifest, key):
                raise InputError(
                    f"{where}: '{key}' lists {listed} but the blocks of 'counts_per_frequency' "
                    f"hold {getattr(manifest, key)}"
                )
        return manifest


#: The mobilities, which a manifest may give as ``null`` all three together (unknown).
MOBILITIES = ("mu_r", "mu_perp", "mu_t")
#: Entries of a manifest's ``parameters`` that must be there (``field_T`` may be left out:
#: each roller's own field, as ``null``).
REQUIRED_PARAMETERS = ("radius_m", *MOBILITIES)


def _parameters(d: _Reader) -> tuple[RollerParameters, bool]:
    """The manifest's parameters, and whether it states the mobilities (all, or all null)."""
    values = dict(d.mapping("parameters"))
    missing = [k for k in REQUIRED_PARAMETERS if k not in values]
    if missing:
        raise InputError(
            f"{d.where}: 'parameters' lacks {', '.join(missing)} (give each in SI; null "
            "mobilities, all three, say they are unknown)"
        )
    if values.get("radius_m") is None:
        raise InputError(
            f"{d.where}: parameters.radius_m is null; the particle radius is needed (state it "
            "in m): with it the coefficients and features turn into mobilities"
        )
    stated = [values[k] is not None for k in MOBILITIES]
    if any(stated) and not all(stated):
        given = [k for k, s in zip(MOBILITIES, stated, strict=True) if s]
        absent = [k for k, s in zip(MOBILITIES, stated, strict=True) if not s]
        raise InputError(
            f"{d.where}: parameters state {', '.join(given)} but not {', '.join(absent)}; "
            "state all three mobilities or none (null)"
        )
    if not any(stated):  # placeholders, never used as a claim: see Manifest.mobilities_stated
        values.update(dict.fromkeys(MOBILITIES, DEFAULT_MOBILITY))
    return d.build("parameters", RollerParameters, values), all(stated)


def _step(scheme: str, interval_s: float) -> float | None:
    """The largest step of at most the scheme's default dividing ``interval_s`` (None when the
    scheme or the interval is invalid: the settings' own check then says so)."""
    default = DEFAULT_DT_S.get(scheme)
    if default is None or not (math.isfinite(interval_s) and interval_s > 0):
        return None
    return interval_s / max(1, math.ceil(interval_s / default * (1 - 1e-12)))


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


class _Reader:
    """Typed access to a parsed JSON object, with errors that name the entry."""

    def __init__(self, data: Any, where: str) -> None:
        if not isinstance(data, dict):
            raise InputError(f"{where}: a manifest must be a JSON object")
        self.data, self.where = data, where

    def get(self, key: str) -> Any:
        return self.data.get(key)

    def _need(self, key: str) -> Any:
        if key not in self.data:
            raise InputError(f"{self.where}: missing entry '{key}'")
        return self.data[key]

    def _fail(self, key: str, kind: str) -> InputError:
        return InputError(f"{self.where}: '{key}' must be {kind}, got {self.data.get(key)!r}")

    def mapping(self, key: str) -> Mapping[str, Any]:
        value = self._need(key)
        if not isinstance(value, dict):
            raise self._fail(key, "an object")
        return value

    def text(self, key: str) -> str:
        value = self._need(key)
        if not isinstance(value, str):
            raise self._fail(key, "a string")
        return value

    def number(self, key: str) -> float:
        value = self._need(key)
        if not _is_number(value):
            raise self._fail(key, "a number")
        return float(value)

    def integer(self, key: str) -> int:
        value = self._need(key)
        if not _is_int(value):
            raise self._fail(key, "an integer")
        return int(value)

    def optional_number(self, key: str) -> float | None:
        return None if self.data.get(key) is None else self.number(key)

    def optional_integer(self, key: str) -> int | None:
        return None if self.data.get(key) is None else self.integer(key)

    def build(self, key: str, cls: Any, values: Mapping[str, Any]) -> Any:
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(values) - names)
        if unknown:
            raise InputError(f"{self.where}: unknown entries in '{key}': {', '.join(unknown)}")
        try:
            return cls(**values)
        except (TypeError, ValueError) as exc:
            raise InputError(f"{self.where}: invalid '{key}': {exc}") from exc
