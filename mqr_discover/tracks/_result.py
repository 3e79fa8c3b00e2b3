"""The result of :func:`~mqr_discover.tracks.analyze_tracks`."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from reference_model import RollerParameters

from .._io import atomic_directory, record_files, run_provenance, write_json
from ._example import Example
from ._orient import Orientation
from ._read import Skipped
from ._report import manifest, summary_lines
from ._settings import TracksSettings

TRACKS_FILE = "tracks.parquet"
SKIPPED_FILE = "skipped.csv"
MANIFEST_FILE = "manifest.json"
FIGURE_FILE = "tracks.png"
POSITIONS_FILE = "positions.parquet"
#: The tables of a tracks output, recorded with their digests in its manifest.
TABLE_FILES = (TRACKS_FILE, SKIPPED_FILE, POSITIONS_FILE)


def read_files(directories: list[str]) -> list[Path]:
    """The files of ``tracks`` output directories that a stage reading them reads: the paths an
    output of that stage must never replace."""
    return [
        Path(d) / name for d in directories for name in (MANIFEST_FILE, TRACKS_FILE, POSITIONS_FILE)
    ]


@dataclass(frozen=True, eq=False)
class TracksResult:
    """Outcome of :func:`~mqr_discover.tracks.analyze_tracks`.

    Attributes
    ----------
    table : DataFrame
        One row per analysed particle (docs/tracks.md lists the columns); with inference it is
        also a valid initial-conditions file.
    skipped : list of Skipped
        Particles not analysed, or whose analysis failed, and why.
    examples : list of Example
        Particles for the figure.
    settings : TracksSettings
    params : RollerParameters
    orientation : Orientation
        The y axis and field phase used, given or fitted.
    warnings : list of str
        What the outcome says about the options (broken linking, most fits failing, most
        labels anomalous, an orientation decided weakly or not at all).
    positions : DataFrame or None
        With inference, the positions analysed (``particle, frame, x_um, y_um`` in the
        right-handed frame), for ``calibrate --tracks``.
    source : str or None
        The table's path, when it was read from a file.
    wall_time_s : float
    table_digest : str or None
        SHA-256 of the table's positions as tracked (``particle, frame, x, y``, whatever the
        row order): ``calibrate --tracks`` records it with the orientation it fits, and
        ``tracks --parameters calibration.json`` finds the recording's orientation by it.
    provenance : dict — ``version``, ``created_utc`` and ``environment`` of the run
    """

    table: pd.DataFrame
    skipped: list[Skipped]
    examples: list[Example]
    settings: TracksSettings
    params: RollerParameters
    orientation: Orientation
    warnings: list[str]
    positions: pd.DataFrame | None
    source: str | None
    wall_time_s: float
    table_digest: str | None = None
    provenance: dict[str, Any] = dataclasses.field(default_factory=run_provenance)

    def summary(self) -> str:
        """The lines the command line prints: particles analysed and skipped, labels, fits,
        orientation, warnings."""
        return "\n".join(
            summary_lines(
                self.table,
                self.skipped,
                self.settings,
                self.orientation,
                self.warnings,
                self.wall_time_s,
            )
        )

    def to_dict(self) -> dict[str, Any]:
        """The content of ``manifest.json`` (JSON types)."""
        return manifest(
            self.table,
            self.skipped,
            self.settings,
            self.params,
            self.orientation,
            self.warnings,
            self.source,
            self.wall_time_s,
            self.provenance,
            self.table_digest,
        )

    def manifest(self) -> dict[str, Any]:
        """Same as :meth:`to_dict`."""
        return self.to_dict()

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``tracks.parquet``, ``skipped.csv``, ``manifest.json``, ``tracks.png`` (and
        with inference ``positions.parquet``) into the directory ``out``, atomically; never
        over the table it was read from. Returns ``out``."""
        from ._figure import plot_examples

        with atomic_directory(out, force=force, input_paths=[self.source]) as staging:
            self.table.to_parquet(staging / TRACKS_FILE, index=False)
            skipped = pd.DataFrame(
                [dataclasses.asdict(s) for s in self.skipped],
                columns=["particle", "n_frames", "kind", "reason"],
            )
            skipped.to_csv(staging / SKIPPED_FILE, index=False)
            if self.positions is not None:
                self.positions.to_parquet(staging / POSITIONS_FILE, index=False)
            # the tables' sizes and digests: calibrate --tracks refuses a table changed later
            files = record_files(staging, TABLE_FILES)
            write_json(staging / MANIFEST_FILE, {**self.to_dict(), "files": files})
            plot_examples(self.examples, self.table, staging / FIGURE_FILE)
        return Path(out)
