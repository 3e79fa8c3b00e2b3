"""Writing a dataset directory: ``rollers.parquet`` and ``trajectories.parquet`` appended batch
by batch, then ``manifest.json`` stamped with its provenance, all inside a staging directory
published atomically."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from reference_model import (
    LABEL_NAMES,
    CampaignDesign,
    Manifest,
    Provenance,
    RollerParameters,
    SimulationResult,
    SimulationSettings,
    Trajectories,
    label_counts,
    merge_label_counts,
    rollers_frame,
    trajectories_frame,
)

from .._io import (
    atomic_directory,
    environment,
    package_version,
    record_files,
    utc_now,
    write_json,
)

#: File names of the dataset directory.
MANIFEST_FILE = "manifest.json"
ROLLERS_FILE = "rollers.parquet"
TRAJECTORIES_FILE = "trajectories.parquet"


def new_manifest(
    params: RollerParameters,
    settings: SimulationSettings,
    counts_per_frequency: list[dict[str, Any]],
    **fields: Any,
) -> Manifest:
    """A :class:`~reference_model.Manifest` stamped with the time, package version and
    environment."""
    counts = {
        name: int(sum(int(row[name]) for row in counts_per_frequency)) for name in LABEL_NAMES
    }
    return Manifest(
        params=params,
        settings=dataclasses.replace(settings, dt_s=settings.dt),  # as it is read back
        counts=counts,
        counts_per_frequency=tuple(counts_per_frequency),
        created_utc=utc_now(),
        version=package_version(),
        environment=environment(),
        **fields,
    )


def write_manifest(directory: str | os.PathLike[str], manifest: Manifest) -> Path:
    """Write ``manifest.json`` (strict JSON) into ``directory``; returns its path.

    The manifest also records the size and SHA-256 of the dataset's Parquet files
    (``files``), which :func:`~mqr_discover.load_dataset` checks: a file damaged or changed
    after it was written is refused, whatever values it decodes to.
    """
    directory = Path(directory)
    files = record_files(directory, (ROLLERS_FILE, TRAJECTORIES_FILE))
    return write_json(directory / MANIFEST_FILE, {**manifest.to_dict(), "files": files})


class DatasetWriter:
    """Append simulation batches to a dataset directory being built.

    Rows go to ``rollers.parquet`` and ``trajectories.parquet`` one row group per batch, so
    memory stays bounded by the batch, whatever the campaign size. Use inside
    ``atomic_directory``, then :meth:`close` and write the manifest with
    :meth:`manifest`.

    Parameters
    ----------
    directory : path
        The (staging) directory to write into.
    """

    def __init__(self, directory: str | os.PathLike[str]) -> None:
        self.directory = Path(directory)
        self._rollers: pq.ParquetWriter | None = None
        self._trajectories: pq.ParquetWriter | None = None
        self._counts: list[pd.DataFrame] = []
        self.n_rollers = 0
        self.n_trajectories = 0

    def add(self, result: SimulationResult) -> pd.DataFrame:
        """Write one batch: its rollers and, if any, its kept trajectories.

        Returns the batch's ``rollers.parquet`` rows (:func:`~reference_model.rollers_frame`).
        """
        rollers = rollers_frame(result)
        self._rollers = _append(self._rollers, self.directory / ROLLERS_FILE, rollers)
        if result.trajectories is not None:
            self.add_trajectories(result.trajectories)
        self._counts.append(label_counts(result))
        self.n_rollers += len(result.initial)
        return rollers

    def add_trajectories(self, trajectories: Trajectories) -> None:
        """Write kept trajectories (of rollers added now or in other batches)."""
        if len(trajectories.roller_id):
            self._trajectories = _append(
                self._trajectories,
                self.directory / TRAJECTORIES_FILE,
                trajectories_frame(trajectories),
            )
            self.n_trajectories += len(trajectories.roller_id)

    @property
    def counts(self) -> pd.DataFrame:
        """Label counts per (field, frequency) over everything added so far."""
        return merge_label_counts(self._counts)

    def close(self) -> None:
        """Finish the Parquet files."""
        for writer in (self._rollers, self._trajectories):
            if writer is not None:
                writer.close()

    def manifest(
        self,
        params: RollerParameters,
        settings: SimulationSettings,
        *,
        seed: int | None = None,
        design: CampaignDesign | None = None,
        trajectory_interval_s: float | None = None,
        wall_time_s: float | None = None,
        provenance: Provenance | None = None,
    ) -> Manifest:
        """Write ``manifest.json`` for what was added, and return it."""
        manifest = new_manifest(
            params,
            settings,
            self.counts.to_dict(orient="records"),
            n_rollers=self.n_rollers,
            seed=seed,
            design=design,
            trajectory_interval_s=trajectory_interval_s if self.n_trajectories else None,
            n_trajectories=self.n_trajectories,
            wall_time_s=wall_time_s,
            provenance=provenance or Provenance(),
        )
        write_manifest(self.directory, manifest)
        return manifest


#: Columns worth dictionary-encoding (few distinct values); encoding the float columns too
#: costs five times the write time for a larger file.
DICTIONARY_COLUMNS = ("label", "roller_id", "mode")


def parquet_options(columns: list[str]) -> dict[str, Any]:
    """Options of every Parquet file a dataset holds (see :data:`DICTIONARY_COLUMNS`)."""
    return {"use_dictionary": [c for c in DICTIONARY_COLUMNS if c in columns]}


def _append(writer: pq.ParquetWriter | None, path: Path, frame: pd.DataFrame) -> pq.ParquetWriter:
    table = pa.Table.from_pandas(frame, preserve_index=False)
    if writer is None:
        writer = pq.ParquetWriter(path, table.schema, **parquet_options(table.column_names))
    # Row groups of ROW_GROUP rows: no single call runs long, so Ctrl-C and SIGTERM act at once.
    for start in range(0, max(table.num_rows, 1), ROW_GROUP):
        writer.write_table(table.slice(start, ROW_GROUP))
    return writer


#: Rows per Parquet row group.
ROW_GROUP = 32_768


def write_dataset(
    out: str | os.PathLike[str],
    result: SimulationResult,
    params: RollerParameters,
    settings: SimulationSettings,
    *,
    seed: int | None = None,
    design: CampaignDesign | None = None,
    trajectory_interval_s: float | None = None,
    wall_time_s: float | None = None,
    provenance: Provenance | None = None,
    force: bool = False,
) -> Path:
    """Write one simulation result as a dataset directory, atomically.

    Parameters
    ----------
    out : path
        Directory to create.
    result, params, settings :
        What was simulated and how.
    seed, design :
        The random campaign the initial conditions came from, if any (recorded in the manifest).
    trajectory_interval_s : float, optional
        Interval of the kept trajectories [s] (manifest only).
    wall_time_s : float, optional
        Simulation wall time [s] (manifest only).
    provenance : Provenance, optional
        How the dataset was asked for (manifest only).
    force : bool
        Replace an existing directory.

    Returns
    -------
    Path
        ``out``. For campaigns too large to hold at once, use :class:`DatasetWriter`.
    """
    with atomic_directory(out, force=force) as staging:
        writer = DatasetWriter(staging)
        writer.add(result)
        writer.close()
        writer.manifest(
            params,
            settings,
            seed=seed,
            design=design,
            trajectory_interval_s=trajectory_interval_s,
            wall_time_s=wall_time_s,
            provenance=provenance,
        )
    return Path(out)
