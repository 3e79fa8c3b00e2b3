"""The observed statistics a calibration fits: a small table of counts with their rollers.

A target file is a CSV with one row per reported statistic::

    statistic,frequencies_hz,count,n_rollers,peak,note
    anomalous,0.2 0.26 0.46 0.6 0.86 1.0 1.5 2.0 2.5 2.75,3220,100000,false,overall
    anomalous,1.5,1000,10000,true,the peak

``statistic`` is ``anomalous`` or ``straight``; ``frequencies_hz`` lists the field frequencies
[Hz] the count pools (space separated, equal rollers per frequency); ``count`` of ``n_rollers``
had that label; ``peak`` (optional) marks the one single-frequency row that the source reports as
the maximum over all frequencies of the target; ``note`` is free text.

Rows of one statistic may be nested (an overall count and one frequency inside it) but not
partly overlapping: nested rows are turned into disjoint groups (the overall count minus the
frequency's), so that no roller is counted twice in the likelihood.
"""

from __future__ import annotations

import csv
import importlib.resources
import io
import math
import os
from dataclasses import dataclass
from pathlib import Path

from reference_model import InputError

from .._io import read_text

STATISTICS: tuple[str, ...] = ("anomalous", "straight")
"""Labels a target may count."""

#: ``--target paper``: the statistics the seed paper reports for its 100,000 simulated rollers.
PAPER_TARGET = Path(str(importlib.resources.files("mqr_discover") / "data" / "paper_target.csv"))

_COLUMNS = ("statistic", "frequencies_hz", "count", "n_rollers")

#: Most rollers a target row may count: far beyond any experiment, and small enough that the
#: binomial likelihood stays exact in floating point.
MAX_OBSERVED_ROLLERS = 10**12


@dataclass(frozen=True)
class TargetRow:
    """One reported statistic.

    Attributes
    ----------
    statistic : str
        ``"anomalous"`` or ``"straight"``.
    frequencies_hz : tuple of float
        Frequencies pooled in the count [Hz], sorted.
    count : int
        Rollers with that label.
    n_rollers : int
        Rollers observed (equally many at each frequency).
    peak : bool
        This single frequency has the largest fraction of all the target's frequencies.
    note : str
    """

    statistic: str
    frequencies_hz: tuple[float, ...]
    count: int
    n_rollers: int
    peak: bool = False
    note: str = ""

    def __post_init__(self) -> None:
        if self.statistic not in STATISTICS:
            raise InputError(
                f"statistic must be one of {', '.join(STATISTICS)}, got {self.statistic!r}"
            )
        if not self.frequencies_hz or any(
            not (math.isfinite(f) and f >= 0) for f in self.frequencies_hz
        ):
            raise InputError("frequencies_hz must be a non-empty list of frequencies >= 0")
        if len(set(self.frequencies_hz)) != len(self.frequencies_hz):
            raise InputError(f"frequencies_hz has repeated values: {self.frequencies_hz}")
        if self.n_rollers > MAX_OBSERVED_ROLLERS:
            raise InputError(
                f"n_rollers {self.n_rollers:.3g} is more rollers than any experiment observes "
                f"(at most {MAX_OBSERVED_ROLLERS:.0e})"
            )
        if self.n_rollers < 1 or not 0 <= self.count <= self.n_rollers:
            raise InputError(f"need 0 <= count <= n_rollers and n_rollers >= 1, got {self}")
        if self.n_rollers % len(self.frequencies_hz):
            raise InputError(
                f"n_rollers {self.n_rollers} is not the same at each of "
                f"{len(self.frequencies_hz)} frequencies"
            )
        if self.peak and len(self.frequencies_hz) != 1:
            raise InputError("a peak row must name a single frequency")

    @property
    def fraction(self) -> float:
        """Observed fraction count / n_rollers."""
        return self.count / self.n_rollers

    @property
    def per_frequency(self) -> int:
        """Rollers observed at each frequency."""
        return self.n_rollers // len(self.frequencies_hz)


@dataclass(frozen=True)
class TargetGroup:
    """A disjoint group of observed rollers: one binomial term of the likelihood.

    Attributes
    ----------
    statistic : str
    frequencies_hz : tuple of float
        Frequencies of the group's rollers [Hz] (equally many at each).
    count : int
    n_rollers : int
    """

    statistic: str
    frequencies_hz: tuple[float, ...]
    count: int
    n_rollers: int


@dataclass(frozen=True)
class Target:
    """A validated target table.

    Attributes
    ----------
    rows : tuple of TargetRow
        As written in the file.
    source : str
        The file it came from.
    """

    rows: tuple[TargetRow, ...]
    source: str = ""

    def __post_init__(self) -> None:
        if not self.rows:
            raise InputError("the target has no rows")
        if sum(r.peak for r in self.rows) > 1:
            raise InputError("at most one row may be the peak")
        self.groups  # noqa: B018 - validates the nesting

    @property
    def frequencies_hz(self) -> tuple[float, ...]:
        """All frequencies the target speaks of [Hz], sorted: the ones to simulate."""
        return tuple(sorted({f for r in self.rows for f in r.frequencies_hz}))

    @property
    def peak(self) -> TargetRow | None:
        """The row reported as the maximum over frequencies, if any."""
        return next((r for r in self.rows if r.peak), None)

    @property
    def groups(self) -> tuple[TargetGroup, ...]:
        """Disjoint groups: each row minus the rows nested in it (see the module docstring).

        Raises
        ------
        ValueError
            For partly overlapping rows, repeated rows, unequal rollers per frequency between
            nested rows, or nested counts that do not fit in their parent.
        """
        out: list[TargetGroup] = []
        for row in self.rows:
            own = set(row.frequencies_hz)
            inside = []
            for other in self.rows:
                if other is row or other.statistic != row.statistic:
                    continue
                theirs = set(other.frequencies_hz)
                if theirs == own:
                    raise InputError(f"two {row.statistic} rows pool the same frequencies")
                if own & theirs and not (theirs < own or own < theirs):
                    raise InputError(
                        f"{row.statistic} rows at {sorted(own)} and {sorted(theirs)} overlap "
                        "partly; rows must be nested or disjoint"
                    )
                if theirs < own:
                    inside.append(other)
            direct = [
                r
                for r in inside
                if not any(set(r.frequencies_hz) < set(o.frequencies_hz) for o in inside)
            ]
            out.extend(_residual(row, direct))
        return tuple(out)


def _residual(row: TargetRow, direct: list[TargetRow]) -> list[TargetGroup]:
    """``row`` minus its directly nested rows; empty if nothing is left."""
    for child in direct:
        if child.per_frequency != row.per_frequency:
            raise InputError(
                f"nested rows must have equal rollers per frequency: {row.per_frequency} at "
                f"{list(row.frequencies_hz)} but {child.per_frequency} at {list(child.frequencies_hz)}"
            )
    taken = {f for c in direct for f in c.frequencies_hz}
    rest = tuple(f for f in row.frequencies_hz if f not in taken)
    count = row.count - sum(c.count for c in direct)
    n = row.n_rollers - sum(c.n_rollers for c in direct)
    if count < 0 or count > n:
        raise InputError(
            f"the {row.statistic} rows nested in {list(row.frequencies_hz)} count more rollers "
            "than it does"
        )
    if not rest:
        return []
    return [TargetGroup(row.statistic, rest, count, n)]


def read_target(path: str | os.PathLike[str]) -> Target:
    """Read and validate a target CSV; ``"paper"`` names the shipped paper target.

    Raises
    ------
    InputError
        For a missing or malformed file (with the row number).
    """
    path = PAPER_TARGET if str(path) == "paper" else Path(path)
    text = read_text(path, what="target file")
    try:
        records = list(csv.DictReader(io.StringIO(text, newline="")))
    except csv.Error as exc:
        raise InputError(f"the target {path} is not a readable CSV table: {exc}") from exc
    if not records:
        raise InputError(f"the target {path} has no rows")
    missing = [c for c in _COLUMNS if c not in records[0]]
    if missing:
        raise InputError(f"the target {path} lacks column(s) {', '.join(missing)}")
    rows = []
    for i, rec in enumerate(records, start=2):
        try:
            rows.append(
                TargetRow(
                    statistic=rec["statistic"].strip(),
                    frequencies_hz=tuple(sorted(float(v) for v in rec["frequencies_hz"].split())),
                    count=int(rec["count"]),
                    n_rollers=int(rec["n_rollers"]),
                    peak=(rec.get("peak") or "false").strip().lower() in ("true", "yes", "1"),
                    note=(rec.get("note") or "").strip(),
                )
            )
        except (ValueError, TypeError, AttributeError) as exc:
            raise InputError(f"{path}, line {i}: {exc}") from exc
    try:
        return Target(tuple(rows), source=str(path))
    except ValueError as exc:
        raise InputError(f"{path}: {exc}") from exc
