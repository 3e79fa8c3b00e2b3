"""A dataset in memory: the typed manifest, the roller table and the trajectories."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from reference_model import (
    LABEL_NAMES,
    MODE_NAMES,
    CampaignDesign,
    Manifest,
    RollerParameters,
    SimulationSettings,
    classify,
    count_labels,
    mode_codes,
)

from .._io import atomic_directory
from ._report import format_counts
from ._write import ROLLERS_FILE, TRAJECTORIES_FILE, parquet_options, write_manifest


@dataclass(frozen=True, eq=False)
class Dataset:
    """A campaign's results: what ``mqr-discover generate`` writes, in memory.

    Attributes
    ----------
    manifest : Manifest
        Parameters (SI), numerical settings, design, counts and provenance.
    rollers : DataFrame
        One row per roller, the columns of :data:`reference_model.ROLLER_COLUMNS` (file units;
        ``label`` as strings).
    trajectories : DataFrame or None
        Long-format time series of the kept rollers (:data:`~reference_model.TRAJECTORY_FILE_COLUMNS`), if any.
    path : Path or None
        Directory it was read from or saved to.
    """

    manifest: Manifest
    rollers: pd.DataFrame
    trajectories: pd.DataFrame | None = None
    path: Path | None = None

    @property
    def params(self) -> RollerParameters:
        """The model parameters the dataset was simulated with."""
        return self.manifest.params

    @property
    def settings(self) -> SimulationSettings:
        """Scheme, dt, duration and label rule of the simulation."""
        return self.manifest.settings

    @property
    def design(self) -> CampaignDesign | None:
        """The random design of the campaign (None for given initial conditions)."""
        return self.manifest.design

    @property
    def name(self) -> str:
        """The directory it came from, or ``"<in memory>"``."""
        return "<in memory>" if self.path is None else str(self.path)

    @property
    def counts(self) -> pd.DataFrame:
        """Label counts per (field, frequency), with the anomalous percentage."""
        return count_labels(
            self.rollers["field_mT"], self.rollers["frequency_hz"], self.rollers["label"]
        )

    def summary(self) -> str:
        """The label counts per (field, frequency) block, as ``generate`` prints them."""
        return format_counts(self.counts)

    def to_dict(self) -> dict[str, Any]:
        """The content of ``manifest.json``."""
        return self.manifest.to_dict()

    def relabel(self, threshold_deg: float, *, command: str | None = None) -> Dataset:
        """The same rollers labelled at another straightness threshold, without re-simulating.

        The label depends on the simulation only through the stored mean turning angle θ̄, so
        this gives, roller for roller, the labels of a fresh simulation with that threshold.

        Parameters
        ----------
        threshold_deg : float
            New threshold [deg]: anomalous if θ̄ > threshold, regular if θ̄ < -threshold.
        command : str, optional
            Recorded in the manifest's provenance.
        """
        settings = dataclasses.replace(self.settings, label_threshold_deg=threshold_deg)
        codes = classify(self.rollers["mean_turning_deg"].to_numpy(), threshold_deg)
        rollers = self.rollers.copy()
        rollers["label"] = pd.Categorical.from_codes(codes, categories=list(LABEL_NAMES)).astype(
            str
        )
        if {"mode", "reversals_per_period", "drift_fraction", "total_turning_deg"} <= set(rollers):
            modes = mode_codes(
                codes,
                *(
                    rollers[c].to_numpy(np.float64)
                    for c in ("reversals_per_period", "drift_fraction", "total_turning_deg")
                ),
            )
            rollers["mode"] = pd.Categorical.from_codes(modes, categories=list(MODE_NAMES))
        table = count_labels(rollers["field_mT"], rollers["frequency_hz"], codes)
        manifest = dataclasses.replace(
            self.manifest,
            settings=settings,
            counts={name: int(table[name].sum()) for name in LABEL_NAMES},
            counts_per_frequency=tuple(table.to_dict(orient="records")),
            provenance=dataclasses.replace(
                self.manifest.provenance, derived_from=self.name, command=command
            ),
        )
        return Dataset(manifest=manifest, rollers=rollers, trajectories=self.trajectories)

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write the dataset directory atomically (``manifest.json`` and the Parquet files);
        ``force`` replaces an output this tool wrote, never the dataset this one came from."""
        with atomic_directory(out, force=force, input_paths=[self.path]) as staging:
            rollers = self.rollers.copy()
            rollers["label"] = pd.Categorical(rollers["label"], categories=list(LABEL_NAMES))
            rollers.to_parquet(
                staging / ROLLERS_FILE, index=False, **parquet_options(list(rollers.columns))
            )
            if self.trajectories is not None and len(self.trajectories):
                self.trajectories.to_parquet(
                    staging / TRAJECTORIES_FILE,
                    index=False,
                    **parquet_options(list(self.trajectories.columns)),
                )
            write_manifest(staging, self.manifest)
        return Path(out)
