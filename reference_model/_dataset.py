"""Writing the dataset directory (``manifest.json``, ``rollers.parquet``, ``trajectories.parquet``)
atomically, in the file units of :mod:`reference_model._schema`."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
from numpy.typing import ArrayLike, NDArray

from ._atomic import atomic_directory
from ._initial import CampaignDesign, InitialConditions
from ._manifest import Manifest, Provenance, new_manifest
from ._parameters import LABEL_NAMES, RollerParameters, SimulationSettings
from ._schema import INITIAL_CONDITION_COLUMNS, TRAJECTORY_QUANTITIES, UM_PER_M, moment_angles
from ._simulate import SimulationResult, Trajectories


def rollers_frame(result: SimulationResult) -> pd.DataFrame:
    """One row per roller with the columns of ``rollers.parquet`` (:data:`ROLLER_COLUMNS`)."""
    ic = result.initial
    m = ic.m0_Am2
    norm, elevation, azimuth = moment_angles(m)
    return pd.DataFrame(
        {
            "roller_id": ic.roller_id.astype(np.int64),
            "frequency_hz": ic.frequency_hz,
            "field_mT": ic.field_mT,
            "m0_x_Am2": m[:, 0],
            "m0_y_Am2": m[:, 1],
            "m0_z_Am2": m[:, 2],
            "m0_norm_Am2": norm,
            "m0_elevation_deg": elevation,
            "m0_azimuth_deg": azimuth,
            "v0_um_s": ic.v0_um_s,
            "psi_deg": ic.psi_deg,
            "mean_turning_deg": result.mean_turning_deg,
            "label": pd.Categorical.from_codes(result.label, categories=list(LABEL_NAMES)),
            "mean_speed_um_s": result.mean_speed_m_s * UM_PER_M,
        }
    )


def trajectories_frame(traj: Trajectories) -> pd.DataFrame:
    """Long-format table of ``trajectories.parquet`` (:data:`TRAJECTORY_FILE_COLUMNS`)."""
    k, s = traj.data.shape[:2]
    d = traj.data.reshape(k * s, -1)
    columns: dict[str, Any] = {
        "roller_id": np.repeat(traj.roller_id.astype(np.int64), s),
        "t_s": np.tile(traj.t_s, k),
    }
    columns.update({name: d[:, j] * f for j, (name, _, f) in enumerate(TRAJECTORY_QUANTITIES)})
    return pd.DataFrame(columns)


def label_counts(result: SimulationResult) -> pd.DataFrame:
    """Counts of each label per (field, frequency), with the anomalous fraction in percent."""
    return count_labels(result.initial.field_mT, result.initial.frequency_hz, result.label)


def count_labels(field_mT: ArrayLike, frequency_hz: ArrayLike, label: ArrayLike) -> pd.DataFrame:
    """Label counts per (field, frequency) block.

    Parameters
    ----------
    field_mT, frequency_hz : array_like, shape (N,)
        Block of each roller [mT], [Hz].
    label : array_like, shape (N,)
        :class:`~reference_model.Label` codes, or the label names.

    Returns
    -------
    DataFrame
        ``field_mT, frequency_hz, regular, anomalous, straight, total, anomalous_pct``.
    """
    label = np.asarray(label)
    categories = list(LABEL_NAMES)
    df = pd.DataFrame(
        {
            "field_mT": np.asarray(field_mT, dtype=np.float64),
            "frequency_hz": np.asarray(frequency_hz, dtype=np.float64),
            "label": pd.Categorical(label, categories=categories)
            if label.dtype.kind in "OUS"
            else pd.Categorical.from_codes(label, categories=categories),
        }
    )
    table = (
        df.groupby(["field_mT", "frequency_hz", "label"], observed=False)
        .size()
        .unstack("label")
        .reindex(columns=list(LABEL_NAMES), fill_value=0)
        .reset_index()
    )
    return merge_label_counts([table])


def merge_label_counts(tables: list[pd.DataFrame]) -> pd.DataFrame:
    """Sum per-batch :func:`label_counts` tables; recompute totals and the anomalous percentage."""
    table = (
        pd.concat(tables)
        .groupby(["field_mT", "frequency_hz"])[list(LABEL_NAMES)]
        .sum()
        .astype(np.int64)
    )
    table["total"] = table.sum(axis=1)
    table = table[table["total"] > 0]
    table["anomalous_pct"] = 100.0 * table["anomalous"] / table["total"]
    return table.reset_index()


def read_initial_conditions(
    path: str | os.PathLike[str], params: RollerParameters | None = None
) -> InitialConditions:
    """Read rollers to simulate from a CSV or Parquet file.

    Required columns are :data:`INITIAL_CONDITION_COLUMNS`; ``roller_id`` (default 0 … N-1) and
    ``field_mT`` (default ``params.field_T`` if set, else 11.2 mT) are optional. Extra columns are ignored, so a
    ``rollers.parquet`` can be re-simulated as it is.

    Raises
    ------
    ValueError
        For an unreadable file, a missing column or a non-finite or out-of-range value.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"initial-conditions file {path} does not exist")
    try:
        if path.suffix.lower() in (".parquet", ".pq"):
            df = pd.read_parquet(path)
        else:
            df = pd.read_csv(path)
    except Exception as exc:
        raise ValueError(f"cannot read {path}: {exc}") from exc
    return initial_conditions_from_frame(df, params, where=str(path))


def initial_conditions_from_frame(
    df: pd.DataFrame, params: RollerParameters | None = None, *, where: str = "rollers"
) -> InitialConditions:
    """Validated initial conditions from a table with the columns of a file.

    Parameters
    ----------
    df : DataFrame
        Columns :data:`INITIAL_CONDITION_COLUMNS`, optional ``roller_id`` and ``field_mT``;
        extra columns are ignored (a ``rollers.parquet`` table works as it is).
    params : RollerParameters, optional
        Gives the field of rollers without ``field_mT`` (see :meth:`InitialConditions.from_arrays`).
    where : str
        Names the source in error messages.

    Raises
    ------
    ValueError
        For a missing column, no rows, or a non-finite or out-of-range value.
    """
    missing = [c for c in INITIAL_CONDITION_COLUMNS if c not in df.columns]
    if missing:
        raise ValueError(f"{where} lacks column(s) {', '.join(missing)}")
    if len(df) == 0:
        raise ValueError(f"{where} has no rows")
    numeric = [*INITIAL_CONDITION_COLUMNS, *(c for c in ("field_mT",) if c in df.columns)]
    values = {}
    for c in numeric:
        if pd.api.types.is_bool_dtype(df[c]):
            raise ValueError(f"{where}: column {c} holds true/false values, not numbers")
        col = pd.to_numeric(df[c], errors="coerce").to_numpy(np.float64)
        bad = ~np.isfinite(col)
        if bad.any():
            raise ValueError(f"{where}: column {c} has {bad.sum()} missing or non-numeric value(s)")
        values[c] = col
    roller_id = _roller_ids(df["roller_id"], where) if "roller_id" in df.columns else None
    try:
        return InitialConditions.from_arrays(
            frequency_hz=values["frequency_hz"],
            m0_Am2=np.column_stack([values[f"m0_{a}_Am2"] for a in "xyz"]),
            v0_um_s=values["v0_um_s"],
            psi_deg=values["psi_deg"],
            field_mT=values.get("field_mT"),
            roller_id=roller_id,
            params=params,
        )
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from exc


#: Roller ids read from a file must be integers of at most this size: larger ones do not
#: survive a float column exactly (2^53).
MAX_ROLLER_ID = 2**53


def _roller_ids(column: pd.Series, path: str) -> NDArray[np.int64]:
    """Whole numbers within ±:data:`MAX_ROLLER_ID` as int64, or a ValueError."""
    if pd.api.types.is_bool_dtype(column):
        raise ValueError(f"{path}: roller_id holds true/false values, not numbers")
    if pd.api.types.is_integer_dtype(column):
        ids = column.to_numpy()
        big = np.abs(ids.astype(np.float64)) > MAX_ROLLER_ID
    else:
        floats = pd.to_numeric(column, errors="coerce").to_numpy(np.float64)
        with np.errstate(invalid="ignore"):
            big = ~np.isfinite(floats) | (np.abs(floats) > MAX_ROLLER_ID)
            big |= floats != np.round(floats)
        ids = np.where(big, 0, floats)
    if big.any():
        raise ValueError(
            f"{path}: roller_id must be whole numbers within ±2^53, e.g. not "
            f"{column.to_numpy()[np.flatnonzero(big)[0]]!s}"
        )
    return ids.astype(np.int64)


class DatasetWriter:
    """Append simulation batches to a dataset directory being built.

    Rows go to ``rollers.parquet`` and ``trajectories.parquet`` one row group per batch, so
    memory stays bounded by the batch, whatever the campaign size. Use inside
    :func:`atomic_directory`, then :meth:`close` and write the manifest with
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

        Returns the batch's ``rollers.parquet`` rows (:func:`rollers_frame`).
        """
        rollers = rollers_frame(result)
        self._rollers = _append(self._rollers, self.directory / "rollers.parquet", rollers)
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
                self.directory / "trajectories.parquet",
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
        manifest.write(self.directory)
        return manifest


def _append(writer: pq.ParquetWriter | None, path: Path, frame: pd.DataFrame) -> pq.ParquetWriter:
    table = pa.Table.from_pandas(frame, preserve_index=False)
    if writer is None:
        writer = pq.ParquetWriter(path, table.schema)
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
