"""Reading a dataset directory through the file contract (DESIGN §4)."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from reference_model import RollerParameters

ROLLER_COLUMNS = (
    "roller_id", "frequency_hz", "field_mT", "m0_x_Am2", "m0_y_Am2", "m0_z_Am2", "m0_norm_Am2",
    "m0_elevation_deg", "m0_azimuth_deg", "v0_um_s", "psi_deg", "mean_turning_deg", "label",
    "mean_speed_um_s",
)  # fmt: skip
TRAJECTORY_COLUMNS = (
    "roller_id", "t_s", "x_um", "y_um", "vx_um_s", "vy_um_s", "mx_Am2", "my_Am2", "mz_Am2",
    "Bx_mT", "By_mT", "dBx_mT_s", "dBy_mT_s",
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class Dataset:
    """A dataset directory written by ``mqr-discover generate``.

    Attributes
    ----------
    path : Path
    manifest : dict
        The parsed ``manifest.json`` (parameters in SI).
    rollers : DataFrame
        ``rollers.parquet``, one row per roller.
    trajectories : DataFrame or None
        ``trajectories.parquet`` in long format, if the dataset kept any.
    """

    path: Path
    manifest: dict[str, Any]
    rollers: pd.DataFrame
    trajectories: pd.DataFrame | None

    @property
    def params(self) -> RollerParameters:
        """The model parameters the dataset was simulated with."""
        return RollerParameters(**self.manifest["parameters"])


def load_dataset(path: str | os.PathLike[str], *, need_trajectories: bool = False) -> Dataset:
    """Read and check a dataset directory.

    Parameters
    ----------
    path : path
        Directory with ``manifest.json`` and ``rollers.parquet`` (and ``trajectories.parquet``).
    need_trajectories : bool
        Raise if the dataset kept no trajectories.

    Raises
    ------
    ValueError
        When a file or column of the contract is missing.
    """
    path = Path(path)
    if not path.is_dir():
        raise ValueError(f"dataset directory {path} does not exist")
    manifest_path = path / "manifest.json"
    if not manifest_path.is_file():
        raise ValueError(f"{path} is not a dataset: no manifest.json")
    try:
        manifest = json.loads(manifest_path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{manifest_path} is not valid JSON: {exc}") from exc
    rollers_path = path / "rollers.parquet"
    if not rollers_path.is_file():
        raise ValueError(f"{path} is not a dataset: no rollers.parquet")
    rollers = pd.read_parquet(rollers_path)
    _require_columns(rollers, ROLLER_COLUMNS, rollers_path)
    rollers["label"] = rollers["label"].astype(str)
    trajectories = None
    traj_path = path / "trajectories.parquet"
    if traj_path.is_file():
        trajectories = pd.read_parquet(traj_path)
        _require_columns(trajectories, TRAJECTORY_COLUMNS, traj_path)
    elif need_trajectories:
        raise ValueError(
            f"{path} has no trajectories.parquet; generate it with --keep-trajectories "
            "(or --preset sindy)"
        )
    return Dataset(path=path, manifest=manifest, rollers=rollers, trajectories=trajectories)


def _require_columns(df: pd.DataFrame, columns: tuple[str, ...], where: Path) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise ValueError(f"{where} lacks column(s) {', '.join(missing)}")
