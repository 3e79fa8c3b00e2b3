"""The trajectories ``fit-sindy`` fits, from a dataset directory or a :class:`Dataset`, in the
scaled units, with the claim the manifest makes about the mobilities (or none)."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from reference_model import (
    CALIBRATED_MOBILITY,
    PAM2_PER_AM2,
    ROLLER_COLUMNS,
    TRAJECTORY_FILE_COLUMNS,
    CampaignDesign,
    InputError,
    Manifest,
    RollerParameters,
)

from .._dataset import Dataset, check_files
from .._io import parquet_columns, read_json, read_table
from ._checks import check_trajectories
from ._library import STATE

FloatArray = NDArray[np.float64]

#: Dataset columns (file units) of the variables, and the factor to the scaled units.
COLUMNS = (
    ("vx_um_s", 1.0), ("vy_um_s", 1.0), ("mx_Am2", PAM2_PER_AM2), ("my_Am2", PAM2_PER_AM2),
    ("mz_Am2", PAM2_PER_AM2), ("Bx_mT", 1.0), ("By_mT", 1.0), ("dBx_mT_s", 1.0),
    ("dBy_mT_s", 1.0),
)  # fmt: skip

MOBILITIES = ("mu_r", "mu_perp", "mu_t")

_POSITIONS_ONLY = (
    "fit-sindy needs each roller's moment and velocity over time (trajectories.parquet with "
    "vx_um_s ... mz_Am2, Bx_mT ... dBy_mT_s), which tracked positions do not give: infer the "
    "hidden states with `mqr-discover tracks --infer`, or fit the mobilities to tracks with "
    "`mqr-discover calibrate --tracks`"
)


@dataclass(frozen=True, eq=False)
class SindyData:
    """Trajectories in scaled units and what is known about them.

    Attributes
    ----------
    z : list of ndarray, each (n_samples, 9)
        ``vx vy mx my mz Bx By dBx dBy`` [µm/s, pAm2, mT, mT/s].
    t : list of ndarray, each (n_samples,)
        Times [s].
    roller_ids : list of int
    frequency_hz, field_mT : ndarray, shape (K,)
        The field of each trajectory.
    claimed : RollerParameters or None
        The parameters the manifest states, or None when it states no mobilities.
    radius_m : float
        The particle radius [m] (the mobilities follow from the coefficients only with it).
    dataset : Dataset
        The dataset (its manifest holds placeholders for unstated mobilities: use
        ``claimed``).
    """

    z: list[FloatArray]
    t: list[FloatArray]
    roller_ids: list[int]
    frequency_hz: FloatArray
    field_mT: FloatArray
    claimed: RollerParameters | None
    radius_m: float
    dataset: Dataset

    @property
    def name(self) -> str:
        return self.dataset.name

    @property
    def blocks(self) -> dict[tuple[float, float], int]:
        """Trajectories per (field [mT], frequency [Hz]) block."""
        out: dict[tuple[float, float], int] = {}
        for b, f in zip(self.field_mT.tolist(), self.frequency_hz.tolist(), strict=True):
            out[(b, f)] = out.get((b, f), 0) + 1
        return out


def load_data(data: Dataset | str | os.PathLike[str]) -> SindyData:
    """Read and check the trajectories of a dataset (the checks of ``sindy._checks``).

    Raises
    ------
    InputError
        A missing or malformed dataset, a ``tracks`` output (positions only), or trajectories
        that fail a check; one line naming the file, the roller and the column.
    """
    claimed: RollerParameters | None
    if isinstance(data, Dataset):
        ds, claimed = data, data.params
    else:
        ds, claimed = _read_dataset(Path(data))
    if ds.trajectories is None or ds.trajectories.empty:
        raise InputError(
            f"{ds.name} has no trajectories to fit; generate them with --keep-trajectories "
            "(or --preset sindy)"
        )
    frame = ds.trajectories.sort_values(["roller_id", "t_s"], kind="stable")
    design = ds.design or CampaignDesign()
    check_trajectories(
        frame, ds.rollers, where=ds.name, interval_s=ds.manifest.trajectory_interval_s,
        moment_range_Am2=design.moment_range_Am2, speed_range_um_s=design.speed_range_um_s,
    )  # fmt: skip
    names = [c for c, _ in COLUMNS]
    factors = np.array([f for _, f in COLUMNS])
    table = ds.rollers.set_index("roller_id")
    z, t, ids = [], [], []
    for rid, group in frame.groupby("roller_id", sort=True):
        z.append(group[names].to_numpy(dtype=np.float64) * factors)
        t.append(group["t_s"].to_numpy(dtype=np.float64))
        ids.append(int(rid))  # type: ignore[call-overload]
    return SindyData(
        z=z, t=t, roller_ids=ids,
        frequency_hz=table.loc[ids, "frequency_hz"].to_numpy(dtype=np.float64),
        field_mT=table.loc[ids, "field_mT"].to_numpy(dtype=np.float64),
        claimed=claimed, radius_m=ds.params.radius_m, dataset=ds,
    )  # fmt: skip


def _read_dataset(path: Path) -> tuple[Dataset, RollerParameters | None]:
    if not path.is_dir():
        raise InputError(f"dataset directory {path} does not exist")
    manifest_path = path / "manifest.json"
    raw = read_json(manifest_path, what="manifest") if manifest_path.exists() else None
    kind = raw.get("kind") if isinstance(raw, dict) else None
    if (path / "tracks.parquet").exists() or (isinstance(kind, str) and "tracks" in kind):
        raise InputError(f"{path} is a `tracks` output (positions only): {_POSITIONS_ONLY}")
    if raw is None:
        raise InputError(f"{path} is not a dataset: no manifest.json")
    check_files(path, raw)
    raw, claimed_values = _without_unstated_mobilities(raw, str(manifest_path))
    try:
        manifest = Manifest.from_dict(raw, str(manifest_path))
    except InputError:
        raise
    except ValueError as exc:
        raise InputError(str(exc)) from exc
    rollers = _read_table(path / "rollers.parquet", tuple(ROLLER_COLUMNS))
    traj_path = path / "trajectories.parquet"
    if not traj_path.exists():
        raise InputError(
            f"{path} has no trajectories.parquet; generate it with --keep-trajectories "
            "(or --preset sindy)"
        )
    trajectories = _read_table(traj_path, TRAJECTORY_FILE_COLUMNS, positions_hint=True)
    ds = Dataset(manifest=manifest, rollers=rollers, trajectories=trajectories, path=path)
    claimed = None if claimed_values is None else manifest.params
    return ds, claimed


def _without_unstated_mobilities(raw: Any, where: str) -> tuple[Any, dict[str, float] | None]:
    """The manifest with placeholders where it states no mobilities (``null``), and the
    stated values (None when none is stated)."""
    if not isinstance(raw, dict) or not isinstance(raw.get("parameters"), dict):
        return raw, {}
    params = dict(raw["parameters"])
    stated = [params.get(k) is not None for k in MOBILITIES]
    if params.get("radius_m") is None:
        raise InputError(
            f"{where}: parameters.radius_m is null; the particle radius is needed to turn "
            "the recovered coefficients into mobilities (state it in m)"
        )
    if all(stated):
        return raw, {k: params[k] for k in MOBILITIES}
    if any(stated):
        raise InputError(
            f"{where}: parameters state {', '.join(k for k, s in zip(MOBILITIES, stated, strict=True) if s)} "
            f"but not {', '.join(k for k, s in zip(MOBILITIES, stated, strict=True) if not s)}; "
            "state all three mobilities or none (null)"
        )
    for k in MOBILITIES:
        params[k] = CALIBRATED_MOBILITY  # a placeholder, never used: the claim is None
    return {**raw, "parameters": params}, None


def _read_table(
    path: Path, columns: Sequence[str], *, positions_hint: bool = False
) -> pd.DataFrame:
    present = parquet_columns(path)
    missing = [c for c in columns if c not in present]
    if missing:
        hint = f"; {_POSITIONS_ONLY}" if positions_hint and "mx_Am2" in missing else ""
        raise InputError(f"{path} lacks column(s) {', '.join(missing)}{hint}")
    frame = read_table(path)
    for c in columns:
        if c != "label" and not pd.api.types.is_numeric_dtype(frame[c]):
            raise InputError(f"{path}: column {c} must be numeric, got {frame[c].dtype}")
    return frame


def add_noise(
    z: Sequence[FloatArray], fraction: float, rng: np.random.Generator
) -> list[FloatArray]:
    """Gaussian noise of ``fraction`` times each state variable's standard deviation (pooled
    over all trajectories) on the states ``vx vy mx my mz``; the inputs (the applied field)
    stay exact."""
    n_state = len(STATE)
    if fraction == 0:
        return [np.array(zi) for zi in z]
    std = np.concatenate(z)[:, :n_state].std(axis=0)
    out = []
    for zi in z:
        zi = np.array(zi)
        zi[:, :n_state] += fraction * std * rng.standard_normal((len(zi), n_state))
        out.append(zi)
    return out


def stated(params: RollerParameters) -> dict[str, float]:
    """The three mobilities of ``params`` [1/(N m s)]."""
    return {k: float(v) for k, v in dataclasses.asdict(params).items() if k in MOBILITIES}
