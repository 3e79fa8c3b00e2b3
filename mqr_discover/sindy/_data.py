"""The trajectories ``fit-sindy`` fits, from a dataset directory or a :class:`Dataset`, in the
scaled units, with the claim the manifest makes about the mobilities (or none)."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from reference_model import (
    MOBILITIES,
    PAM2_PER_AM2,
    CampaignDesign,
    InputError,
    RollerParameters,
)

from .._dataset import MANIFEST_FILE, TRAJECTORIES_FILE, Dataset, load_dataset
from .._io import read_json
from ._checks import check_fittable
from ._library import STATE

FloatArray = NDArray[np.float64]

#: Dataset columns (file units) of the variables, and the factor to the scaled units.
COLUMNS = (
    ("vx_um_s", 1.0),
    ("vy_um_s", 1.0),
    ("mx_Am2", PAM2_PER_AM2),
    ("my_Am2", PAM2_PER_AM2),
    ("mz_Am2", PAM2_PER_AM2),
    ("Bx_mT", 1.0),
    ("By_mT", 1.0),
    ("dBx_mT_s", 1.0),
    ("dBy_mT_s", 1.0),
)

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
        The particle radius [m] (the mobilities follow from the rates only with it).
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
    """Read and check the trajectories of a dataset: the checks of every reader
    (:func:`~mqr_discover.load_dataset`, which here accepts null mobilities), then those of a
    fit (``sindy._checks``).

    Raises
    ------
    InputError
        A missing or malformed dataset, a ``tracks`` output (positions only), or trajectories
        that fail a check; one line naming the file, the roller and the column.
    """
    ds = data if isinstance(data, Dataset) else _read_dataset(Path(data))
    claimed = ds.params if ds.manifest.mobilities_stated else None
    if ds.trajectories is None or ds.trajectories.empty:
        raise InputError(
            f"{ds.name} has no trajectories to fit; generate them with --keep-trajectories "
            "(or --preset sindy)"
        )
    frame = ds.trajectories.sort_values(["roller_id", "t_s"], kind="stable")
    design = ds.design or CampaignDesign()
    check_fittable(
        frame,
        ds.rollers,
        where=ds.name,
        interval_s=ds.manifest.trajectory_interval_s,
        moment_range_Am2=design.moment_range_Am2,
        speed_range_um_s=design.speed_range_um_s,
    )
    names = [c for c, _ in COLUMNS]
    factors = np.array([f for _, f in COLUMNS])
    table = ds.rollers.set_index("roller_id")
    z, t, ids = [], [], []
    for rid, group in frame.groupby("roller_id", sort=True):
        z.append(group[names].to_numpy(dtype=np.float64) * factors)
        t.append(group["t_s"].to_numpy(dtype=np.float64))
        ids.append(int(rid))
    return SindyData(
        z=z,
        t=t,
        roller_ids=ids,
        frequency_hz=table.loc[ids, "frequency_hz"].to_numpy(dtype=np.float64),
        field_mT=table.loc[ids, "field_mT"].to_numpy(dtype=np.float64),
        claimed=claimed,
        radius_m=ds.params.radius_m,
        dataset=ds,
    )


def _read_dataset(path: Path) -> Dataset:
    """The dataset through :func:`~mqr_discover.load_dataset` (the reader of every stage),
    which here accepts null mobilities; a ``tracks`` output is pointed elsewhere."""
    manifest_path = path / MANIFEST_FILE
    raw = read_json(manifest_path, what="manifest") if manifest_path.is_file() else None
    kind = raw.get("kind") if isinstance(raw, dict) else None
    if (path / "tracks.parquet").exists() or (isinstance(kind, str) and "tracks" in kind):
        raise InputError(f"{path} is a `tracks` output (positions only): {_POSITIONS_ONLY}")
    try:
        return load_dataset(path, need_trajectories=True, need_mobilities=False)
    except InputError as exc:
        text = str(exc)
        if TRAJECTORIES_FILE in text and "lacks column(s)" in text and "mx_Am2" in text:
            raise InputError(f"{text}; {_POSITIONS_ONLY}") from exc
        raise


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
