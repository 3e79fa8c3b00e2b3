"""The tables of the dataset files in memory: simulation results to the rows of
``rollers.parquet`` and ``trajectories.parquet`` (in the file units of
:mod:`reference_model._schema`), label counts per block, and initial conditions from a table."""

from __future__ import annotations

from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import ArrayLike, NDArray

from ._errors import InputError
from ._initial import InitialConditions
from ._modes import MODE_NAMES
from ._parameters import LABEL_NAMES, RollerParameters
from ._schema import (
    INITIAL_CONDITION_COLUMNS,
    MAX_ROLLER_ID,
    TRAJECTORY_QUANTITIES,
    UM_PER_M,
    moment_angles,
)
from ._simulate import SimulationResult, Trajectories


def rollers_frame(result: SimulationResult) -> pd.DataFrame:
    """One row per roller with the columns of ``rollers.parquet`` (:data:`ROLLER_COLUMNS`,
    then the moment at the electric field's start of ``EXTRA_ROLLER_COLUMNS``)."""
    ic = result.initial
    m = ic.m0_Am2
    m_on = result.moment_on_Am2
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
            "m_on_x_Am2": m_on[:, 0],
            "m_on_y_Am2": m_on[:, 1],
            "m_on_z_Am2": m_on[:, 2],
            **_shape_columns(result),
        }
    )


def _shape_columns(result: SimulationResult) -> dict[str, Any]:
    """The mode and shape columns of ``rollers.parquet`` (``EXTRA_ROLLER_COLUMNS``)."""
    n = len(result.initial)
    feat = result.features
    settings = result.settings
    if feat is None or result.mode is None or settings is None:
        nan = np.full(n, np.nan)
        return {
            "mode": pd.Categorical([None] * n, categories=list(MODE_NAMES)),
            "total_turning_deg": nan,
            "drift_fraction": nan,
            "reversals_per_period": nan,
            "speed_minima": np.zeros(n, np.int64),
            "stops": np.zeros(n, np.int64),
            "sharp_turns": np.zeros(n, np.int64),
        }
    periods = np.maximum(result.initial.frequency_hz * settings.duration_s, 1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        drift = np.hypot(feat[:, 0], feat[:, 1]) / feat[:, 2]
    n_intervals = settings.n_samples - 1  # the arithmetic of classify_modes, so that
    # mode_codes on these columns gives the mode again (relabel)
    return {
        "mode": pd.Categorical.from_codes(result.mode, categories=list(MODE_NAMES)),
        "total_turning_deg": result.mean_turning_deg * n_intervals,
        "drift_fraction": np.where(feat[:, 2] > 0, drift, 0.0),
        "reversals_per_period": feat[:, 3] / periods,
        "speed_minima": feat[:, 4].astype(np.int64),
        "stops": feat[:, 5].astype(np.int64),
        "sharp_turns": feat[:, 6].astype(np.int64),
    }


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
        raise InputError(f"{where} lacks column(s) {', '.join(missing)}")
    if len(df) == 0:
        raise InputError(f"{where} has no rows")
    numeric = [*INITIAL_CONDITION_COLUMNS, *(c for c in ("field_mT",) if c in df.columns)]
    values = {}
    for c in numeric:
        col = numeric_values(df[c], c, where)
        bad = ~np.isfinite(col)
        if bad.any():
            raise InputError(
                f"{where}: column {c} has {bad.sum()} missing, non-numeric or non-finite value(s)"
            )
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
        raise InputError(f"{where}: {exc}") from exc


def numeric_values(column: pd.Series, name: str, where: str) -> NDArray[np.float64]:
    """A column of a table as float64, NaN where a value is missing or not a number.

    True/false values, dates and durations are refused (pandas would make them 0/1 or
    nanoseconds), and an integer too large for a float (a 400-digit id in a CSV) becomes ±inf
    instead of an ``OverflowError``.

    Raises
    ------
    InputError
        Naming ``where`` and the column ``name``.
    """
    if pd.api.types.is_bool_dtype(column):
        raise InputError(f"{where}: column {name} holds true/false values, not numbers")
    if pd.api.types.is_datetime64_any_dtype(column) or pd.api.types.is_timedelta64_dtype(column):
        raise InputError(f"{where}: column {name} holds dates or durations, not numbers")
    try:
        return pd.to_numeric(column, errors="coerce").to_numpy(np.float64)
    except OverflowError:  # pandas does not coerce integers beyond float64
        return np.array([_float_or_nan(v) for v in column], dtype=np.float64)


def _float_or_nan(value: Any) -> float:
    try:
        return float(value)
    except OverflowError:  # an int beyond float64
        return float("inf") if value > 0 else float("-inf")
    except (TypeError, ValueError):
        return float("nan")


def _roller_ids(column: pd.Series, path: str) -> NDArray[np.int64]:
    """Whole numbers within ±:data:`MAX_ROLLER_ID` as int64, or a ValueError."""
    if pd.api.types.is_bool_dtype(column):
        raise InputError(f"{path}: roller_id holds true/false values, not numbers")
    if pd.api.types.is_integer_dtype(column) and column.hasnans:  # nullable integers
        raise InputError(f"{path}: roller_id is missing in {int(column.isna().sum())} row(s)")
    if pd.api.types.is_integer_dtype(column):
        ids = column.to_numpy()
        big = (ids > MAX_ROLLER_ID) | (ids < -MAX_ROLLER_ID)  # exact, as integers
    else:
        floats = numeric_values(column, "roller_id", path)
        with np.errstate(invalid="ignore"):
            big = ~np.isfinite(floats) | (np.abs(floats) > MAX_ROLLER_ID)
            big |= floats != np.round(floats)
        ids = np.where(big, 0, floats)
    if big.any():
        raise InputError(
            f"{path}: roller_id must be whole numbers within ±2^53, e.g. not "
            f"{str(column.to_numpy()[np.flatnonzero(big)[0]])[:25]}"
        )
    return ids.astype(np.int64)
