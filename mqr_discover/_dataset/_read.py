"""Reading a dataset directory, checked against its own manifest.

A manifest need not hold the summaries of its tables (:data:`SUMMARY_KEYS`): those it leaves
out are computed from the tables (:func:`complete_manifest`), so that data made elsewhere needs
only the minimal manifest of docs/file-format.md; those it gives must agree with them.

A dataset is used only if it is whole: ``rollers.parquet`` has the rows, ids, types and finite
values the manifest promises, its labels follow from the stored mean turning angles and the
manifest's threshold, its blocks and counts are the manifest's, its initial conditions lie in the
design, and the kept trajectories belong to its rollers. Anything else was changed after it was
written (or damaged): one :class:`~reference_model.InputError` line names the file and the check.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reference_model import (
    LABEL_NAMES,
    ROLLER_COLUMNS,
    TRAJECTORY_FILE_COLUMNS,
    InputError,
    Manifest,
    classify,
    count_labels,
    initial_conditions_from_frame,
    moment_angles,
    unit_slip,
)

from .._io import (
    parquet_columns,
    read_json,
    read_table,
    verify_files,
)
from ._dataset import Dataset
from ._write import MANIFEST_FILE, ROLLERS_FILE, TRAJECTORIES_FILE

#: Relative tolerance of derived columns against the values they derive from (float64 rounding
#: of a file written by this package is ~1e-16; a changed value is far larger).
_DERIVED_RTOL = 1e-9
#: Absolute tolerance of derived angles [deg].
_ANGLE_ATOL_DEG = 1e-6


def read_manifest(directory: str | os.PathLike[str]) -> Manifest:
    """Read and check ``manifest.json`` of a dataset directory (bounded JSON, typed), as it
    is written: a minimal manifest, which leaves its summaries to the tables, is read whole by
    :func:`load_dataset` only."""
    path = Path(directory) / MANIFEST_FILE
    return Manifest.from_dict(_raw_manifest(directory), str(path))


def _raw_manifest(directory: str | os.PathLike[str]) -> Any:
    path = Path(directory) / MANIFEST_FILE
    if (Path(directory) / "tracks.parquet").is_file():
        raise InputError(f"{directory} is a tracks output (positions only), not a dataset")
    if not path.is_file():
        hint = ""
        if (Path(directory) / "tracks.parquet").is_file():
            hint = " (it is a tracks output: positions only)"
        raise InputError(f"{directory} is not a dataset: no {MANIFEST_FILE}{hint}")
    return read_json(path, what="manifest")


#: Entries of ``manifest.json`` that summarise the tables: computed from them when absent (or
#: ``null``), checked against them when present.
SUMMARY_KEYS = (
    "n_rollers",
    "counts",
    "counts_per_frequency",
    "frequencies_hz",
    "fields_mT",
    "n_trajectories",
    "trajectory_interval_s",
)


def complete_manifest(raw: Any, rollers: pd.DataFrame, trajectories: pd.DataFrame | None) -> Any:
    """The parsed manifest with the summaries it leaves out (:data:`SUMMARY_KEYS`) computed from
    the tables; the summaries it gives are kept, for the checks to compare.

    Only well-formed tables are summarised (known labels, numeric blocks): for any other, the
    manifest is returned as it is and the checks name what is wrong.
    """
    if not isinstance(raw, dict):
        return raw
    out = dict(raw)

    def absent(key: str) -> bool:
        return out.get(key) is None

    if absent("n_rollers"):
        out["n_rollers"] = len(rollers)
    labels = rollers["label"].astype(str)
    blocks = rollers[["field_mT", "frequency_hz"]]
    summarisable = (
        labels.isin(LABEL_NAMES).all()
        and rollers["label"].notna().all()
        and all(pd.api.types.is_numeric_dtype(blocks[c]) for c in blocks)
        and bool(np.isfinite(blocks.to_numpy(np.float64)).all())
    )
    if summarisable and (absent("counts") or absent("counts_per_frequency")):
        table = count_labels(rollers["field_mT"], rollers["frequency_hz"], labels)
        if absent("counts"):
            out["counts"] = {name: int((labels == name).sum()) for name in LABEL_NAMES}
        if absent("counts_per_frequency"):
            out["counts_per_frequency"] = table.to_dict(orient="records")
    if trajectories is not None and "roller_id" in trajectories:
        if absent("n_trajectories"):
            out["n_trajectories"] = int(trajectories["roller_id"].nunique())
        if absent("trajectory_interval_s") and pd.api.types.is_numeric_dtype(trajectories["t_s"]):
            first = trajectories[trajectories["roller_id"] == trajectories["roller_id"].iloc[0]]
            steps = np.diff(np.sort(first["t_s"].to_numpy(np.float64)))
            if len(steps) and np.isfinite(steps).all() and steps.min() > 0:
                out["trajectory_interval_s"] = float(np.median(steps))
    return out


def check_files(directory: str | os.PathLike[str], raw: Any) -> None:
    """The dataset's Parquet files are those its manifest records (size and SHA-256; see
    :func:`~mqr_discover._io.verify_files`).

    Manifests written before the digests, or by other tools, record none: nothing to check.

    Raises
    ------
    InputError
        A recorded file is missing, of another size or content, or a Parquet file is there
        that the manifest does not record.
    """
    verify_files(directory, raw, (ROLLERS_FILE, TRAJECTORIES_FILE), what="dataset")


def read_parquet(path: Path, columns: tuple[str, ...]) -> pd.DataFrame:
    """A Parquet file of a dataset with at least ``columns`` (one line when it is not)."""
    if not path.exists():
        raise InputError(f"{path.parent} is not a dataset: no {path.name}")
    present = parquet_columns(path, what="dataset file")
    missing = [c for c in columns if c not in present]
    if missing:
        raise InputError(f"{path} lacks column(s) {', '.join(missing)}")
    return read_table(path, what="dataset file")


def check_rollers(rollers: pd.DataFrame, manifest: Manifest, where: str) -> pd.DataFrame:
    """Check ``rollers.parquet`` against its manifest; return it with ``label`` as strings.

    Raises
    ------
    InputError
        Naming ``where`` and the first check that fails.
    """
    if len(rollers) != manifest.n_rollers:
        raise InputError(
            f"{where} has {len(rollers)} rows but the manifest says {manifest.n_rollers} rollers; "
            "the file was changed after it was written"
        )
    if len(rollers) == 0:
        raise InputError(f"{where} has no rollers")
    ids = rollers["roller_id"]
    if not pd.api.types.is_integer_dtype(ids):
        raise InputError(f"{where}: roller_id must be integers, found {ids.dtype}")
    if ids.hasnans:  # a nullable integer column
        raise InputError(f"{where}: roller_id is missing in {int(ids.isna().sum())} row(s)")
    duplicated = ids[ids.duplicated()]
    if len(duplicated):
        raise InputError(f"{where}: roller_id {duplicated.iloc[0]} appears more than once")
    numeric = [c for c in ROLLER_COLUMNS if c not in ("roller_id", "label")]
    for column in numeric:
        values = rollers[column]
        if not pd.api.types.is_numeric_dtype(values) or pd.api.types.is_bool_dtype(values):
            raise InputError(f"{where}: column {column} must be numbers, found {values.dtype}")
        bad = ~np.isfinite(values.to_numpy(np.float64))
        if bad.any():
            raise InputError(
                f"{where}: column {column} has {int(bad.sum())} non-finite value(s), e.g. at "
                f"roller_id {ids.to_numpy()[bad][0]}"
            )
    missing = rollers["label"].isna().to_numpy()
    if missing.any():
        raise InputError(f"{where}: label is missing for {_first(ids, missing)}")
    labels = rollers["label"].astype(str)
    unknown = sorted(set(labels) - set(LABEL_NAMES))
    if unknown:
        raise InputError(f"{where} has unknown labels: {', '.join(map(repr, unknown))}")
    negative = rollers["mean_speed_um_s"].to_numpy(np.float64) < 0
    if negative.any():
        raise InputError(f"{where}: mean_speed_um_s is negative for {_first(ids, negative)}")
    with np.errstate(over="ignore", invalid="ignore"):  # a huge component fails the check below
        _check_derived(rollers, where)
    _check_labels(rollers, labels, manifest, where)
    _check_design(rollers, manifest, where)
    # the rules every initial condition obeys, whichever way it came in (speeds > 0, |psi|, ...)
    initial_conditions_from_frame(rollers, where=where)
    _check_blocks(rollers, labels, manifest, where)
    return rollers.assign(label=labels)


def _first(ids: pd.Series, bad: np.ndarray) -> str:
    return f"{int(bad.sum())} roller(s), e.g. roller_id {ids.to_numpy()[bad][0]}"


def _check_derived(rollers: pd.DataFrame, where: str) -> None:
    """|m0|, elevation and azimuth are functions of the moment's components."""
    m = rollers[["m0_x_Am2", "m0_y_Am2", "m0_z_Am2"]].to_numpy(np.float64)
    norm, elevation, azimuth = moment_angles(m)
    stored = rollers["m0_norm_Am2"].to_numpy(np.float64)
    bad = ~np.isclose(stored, norm, rtol=_DERIVED_RTOL, atol=0.0)
    if bad.any():
        raise InputError(
            f"{where}: m0_norm_Am2 is not |m0| for {_first(rollers['roller_id'], bad)}"
        )
    for column, value in (("m0_elevation_deg", elevation), ("m0_azimuth_deg", azimuth)):
        diff = np.abs((rollers[column].to_numpy(np.float64) - value + 180.0) % 360.0 - 180.0)
        bad = diff > _ANGLE_ATOL_DEG
        if bad.any():
            raise InputError(
                f"{where}: {column} does not follow from m0 for {_first(rollers['roller_id'], bad)}"
            )


def _check_labels(rollers: pd.DataFrame, labels: pd.Series, manifest: Manifest, where: str) -> None:
    threshold = manifest.settings.label_threshold_deg
    expected = np.asarray(LABEL_NAMES)[classify(rollers["mean_turning_deg"].to_numpy(), threshold)]
    bad = labels.to_numpy() != expected
    if bad.any():
        raise InputError(
            f"{where}: label does not follow from mean_turning_deg at the manifest's threshold "
            f"{threshold:g} deg for {_first(rollers['roller_id'], bad)}"
        )


def _check_blocks(rollers: pd.DataFrame, labels: pd.Series, manifest: Manifest, where: str) -> None:
    """The (field, frequency) blocks and their label counts are the manifest's."""
    table = count_labels(rollers["field_mT"], rollers["frequency_hz"], labels)
    recorded = pd.DataFrame(list(manifest.counts_per_frequency))
    columns = ["field_mT", "frequency_hz", *LABEL_NAMES]
    if recorded.empty or not set(columns) <= set(recorded.columns):
        raise InputError(f"{where}: the manifest lists no counts per (field, frequency) block")
    merged = table[columns].merge(
        recorded[columns], on=["field_mT", "frequency_hz"], how="outer", suffixes=("", "_m")
    )
    for _, row in merged.iterrows():
        block = f"{row['frequency_hz']:g} Hz / {row['field_mT']:g} mT"
        if any(pd.isna(row[name]) for name in LABEL_NAMES):
            raise InputError(f"{where}: the block {block} is not in the manifest")
        if any(pd.isna(row[f"{name}_m"]) for name in LABEL_NAMES):
            raise InputError(f"{where}: the manifest's block {block} has no rollers in the file")
        for name in LABEL_NAMES:
            if int(row[name]) != int(row[f"{name}_m"]):
                raise InputError(
                    f"{where}: {int(row[name])} {name} rollers at {block}, the manifest says "
                    f"{int(row[f'{name}_m'])}"
                )
    for name in LABEL_NAMES:
        if int((labels == name).sum()) != manifest.counts[name]:
            raise InputError(
                f"{where}: {int((labels == name).sum())} {name} rollers, the manifest's counts "
                f"say {manifest.counts[name]}"
            )
    design = manifest.design
    if design is not None:  # every block of the design, each with its n rollers
        sizes = table.set_index(["field_mT", "frequency_hz"])[list(LABEL_NAMES)].sum(axis=1)
        for field in design.fields_mT:
            for frequency in design.frequencies_hz:
                n = int(sizes.get((field, frequency), 0))
                if n != design.n_per_frequency:
                    raise InputError(
                        f"{where}: {n} rollers at {frequency:g} Hz / {field:g} mT, the manifest's "
                        f"design draws {design.n_per_frequency} per block"
                    )


def _check_design(rollers: pd.DataFrame, manifest: Manifest, where: str) -> None:
    """Rollers drawn from a random design lie in its blocks and ranges."""
    design = manifest.design
    if design is None:
        return
    ids = rollers["roller_id"]
    checks = (
        ("frequency_hz", ~np.isin(rollers["frequency_hz"], design.frequencies_hz), "a frequency"),
        ("field_mT", ~np.isin(rollers["field_mT"], design.fields_mT), "a field"),
        ("v0_um_s", _outside(rollers["v0_um_s"], design.speed_range_um_s), "a speed"),
        ("m0_norm_Am2", _outside(rollers["m0_norm_Am2"], design.moment_range_Am2), "a moment"),
        ("psi_deg", _outside(rollers["psi_deg"], (0.0, 360.0)), "a direction"),
    )
    for column, bad, what in checks:
        if bad.any():
            raise InputError(
                f"{where}: {column} holds {what} outside the manifest's design for {_first(ids, bad)}"
            )


def _outside(values: pd.Series, bounds: tuple[float, float]) -> np.ndarray:
    low, high = bounds
    v = values.to_numpy(np.float64)
    slack = _DERIVED_RTOL * max(abs(low), abs(high))
    return (v < low - slack) | (v > high + slack)


def check_trajectories(
    trajectories: pd.DataFrame, rollers: pd.DataFrame, manifest: Manifest, where: str
) -> None:
    """The kept trajectories are finite numbers, of rollers of the table, as many as recorded."""
    for column in TRAJECTORY_FILE_COLUMNS:
        values = trajectories[column]
        if not pd.api.types.is_numeric_dtype(values) or pd.api.types.is_bool_dtype(values):
            raise InputError(f"{where}: column {column} must be numbers, found {values.dtype}")
        if values.hasnans or not np.isfinite(values.to_numpy(np.float64)).all():
            raise InputError(f"{where}: column {column} has missing or non-finite values")
    kept = pd.unique(trajectories["roller_id"])
    stray = np.setdiff1d(kept, rollers["roller_id"].to_numpy())
    if len(stray):
        raise InputError(
            f"{where}: roller_id {stray[0]} has a trajectory but no row in {ROLLERS_FILE}"
        )
    if len(kept) != manifest.n_trajectories:
        raise InputError(
            f"{where} holds {len(kept)} trajectories but the manifest says "
            f"{manifest.n_trajectories}"
        )


def load_dataset(
    path: str | os.PathLike[str],
    *,
    need_trajectories: bool = False,
    need_mobilities: bool = True,
) -> Dataset:
    """Read a dataset directory and check it against its manifest (module docstring).

    Parameters
    ----------
    path : path
        Directory with ``manifest.json`` and ``rollers.parquet`` (and ``trajectories.parquet``).
    need_trajectories : bool
        Raise if the dataset kept no trajectories.
    need_mobilities : bool
        Raise if the manifest gives the mobilities as ``null`` (unknown); ``fit-sindy``, which
        estimates them, reads such a dataset (``Manifest.mobilities_stated``).

    Returns
    -------
    Dataset

    Raises
    ------
    InputError
        When a file or column of the contract is missing, the manifest is malformed or of a
        schema version this version does not read, or the files disagree with the manifest.
    """
    path = Path(path)
    if not path.is_dir():
        raise InputError(f"dataset directory {path} does not exist")
    raw = _raw_manifest(path)
    where = str(path / MANIFEST_FILE)
    check_files(path, raw)
    rollers_path = path / ROLLERS_FILE
    table = read_parquet(rollers_path, tuple(ROLLER_COLUMNS))
    trajectories = None
    trajectories_path = path / TRAJECTORIES_FILE
    if trajectories_path.exists():
        trajectories = read_parquet(trajectories_path, TRAJECTORY_FILE_COLUMNS)
    manifest = Manifest.from_dict(complete_manifest(raw, table, trajectories), where)
    for name in ("radius_m", "field_T"):  # a unit typed wrong in a manifest written elsewhere
        value = getattr(manifest.params, name)
        slip = None if value is None else unit_slip(name, value)
        if slip is not None:
            raise InputError(f"{where}: parameters: {slip}")
    if need_mobilities and not manifest.mobilities_stated:
        raise InputError(
            f"{where}: the mobilities mu_r, mu_perp, mu_t are null (unknown), and this command "
            "needs them: state them in 'parameters' (fit-sindy estimates them from trajectories)"
        )
    rollers = check_rollers(table, manifest, str(rollers_path))
    if trajectories is not None:
        check_trajectories(trajectories, rollers, manifest, str(trajectories_path))
    elif need_trajectories:
        raise InputError(
            f"{path} has no {TRAJECTORIES_FILE}; generate it with --keep-trajectories "
            "(or --preset sindy)"
        )
    elif manifest.n_trajectories:
        raise InputError(
            f"{path} has no {TRAJECTORIES_FILE} but the manifest says "
            f"{manifest.n_trajectories} trajectories were kept"
        )
    return Dataset(manifest=manifest, rollers=rollers, trajectories=trajectories, path=path)
