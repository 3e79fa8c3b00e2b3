"""The result of a sweep run (:class:`SweepResult`)."""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from .._io import atomic_directory, to_jsonable
from ._report import run_lines
from ._store import FIGURE, LEDGER, MANIFEST, POINTS, SUMMARY


@dataclass(frozen=True)
class SweepResult:
    """What :func:`~mqr_discover.sweep.run_sweep` did; the sweep itself is the directory
    ``path``.

    Attributes
    ----------
    path : Path
        The sweep directory.
    table : DataFrame
        The table of ``summary.parquet``, one row per point (see
        :func:`~mqr_discover.sweep.summary_frame`).
    manifest : dict
        The sweep's ``manifest.json``.
    n_points : int
        Points in the grid.
    n_computed : int
        Points simulated by this run.
    n_skipped : int
        Points already finished by an earlier run, checked and not simulated again.
    rejected : tuple of (int, str)
        Points whose partition failed its check and were recomputed, with the reason.
    n_rollers_computed : int
        Rollers simulated by this run.
    compute_time_s : float
        Wall time from the first task submitted to the last partition written [s].
    wall_time_s : float
        Wall time of the whole run, cluster start and figure included [s].
    figure : Path or None
        ``phase_diagram.png``, or ``None`` if it was not drawn.
    executor : str
        ``"serial"``, ``"local cluster, N workers, ..."`` or the scheduler address.
    """

    path: Path
    table: pd.DataFrame
    manifest: dict[str, Any]
    n_points: int
    n_computed: int
    n_skipped: int
    n_rollers_computed: int
    compute_time_s: float
    wall_time_s: float
    figure: Path | None
    executor: str
    rejected: tuple[tuple[int, str], ...] = field(default=())

    @property
    def rollers_per_s(self) -> float:
        """Rollers simulated per second of compute time by this run."""
        return self.n_rollers_computed / self.compute_time_s if self.compute_time_s > 0 else 0.0

    def summary(self) -> str:
        """The lines ``mqr-discover sweep`` prints."""
        return "\n".join(
            run_lines(
                n_points=self.n_points,
                n_computed=self.n_computed,
                n_skipped=self.n_skipped,
                n_rollers_computed=self.n_rollers_computed,
                compute_time_s=self.compute_time_s,
                executor=self.executor,
                n_anomalous=int(self.table["n_anomalous"].sum()),
                n_rollers=int(self.table["n_rollers"].sum()),
                path=self.path,
                figure=self.figure,
                rejected=self.rejected,
            )
        )

    def to_dict(self) -> dict[str, Any]:
        """The sweep's manifest: the grid, its fingerprint, the counts and one record per run."""
        return to_jsonable(self.manifest)

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Copy the sweep to the directory ``out`` (atomically; partitions are hard-linked
        where the file system allows, they are never changed in place). ``out`` being the
        sweep itself returns it unchanged.

        Raises
        ------
        FileExistsError
            ``out`` exists and ``force`` is not set.
        ValueError
            ``out`` is the sweep's parent or inside it, or not replaceable (see
            ``mqr_discover._io.check_output``).
        """
        if Path(os.path.realpath(out)) == Path(os.path.realpath(self.path)):
            return self.path
        with atomic_directory(out, force=force, input_paths=[self.path]) as staging:
            for name in (MANIFEST, LEDGER, SUMMARY, FIGURE):
                if (self.path / name).is_file():
                    shutil.copy2(self.path / name, staging / name)
            (staging / POINTS).mkdir()
            for name in self.table["file"]:
                source, target = self.path / name, staging / name
                try:
                    os.link(source, target)
                except OSError:
                    shutil.copy2(source, target)
        return Path(out)
