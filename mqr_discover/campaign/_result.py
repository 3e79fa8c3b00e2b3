"""What ``generate`` wrote (:class:`GenerateSummary`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from .._dataset import format_counts


@dataclass(frozen=True)
class GenerateSummary:
    """What ``generate`` wrote.

    Attributes
    ----------
    path : Path
        The dataset directory.
    counts : DataFrame
        Label counts per (field, frequency) with the anomalous percentage.
    n_rollers : int
    wall_time_s : float
        Simulation wall time [s].
    figure : Path or None
        The example-trajectory figure, if trajectories were kept.

    ``generate`` streams its dataset to disk as it simulates, so there is nothing left to
    save; :func:`~mqr_discover.simulate_campaign` returns the campaign in memory as a
    :class:`~mqr_discover.Dataset`, whose ``save`` writes it.
    """

    path: Path
    counts: pd.DataFrame
    n_rollers: int
    wall_time_s: float
    figure: Path | None

    def summary(self) -> str:
        """The counts table and the closing line that ``generate`` prints."""
        figure = f" (figure: {self.figure})" if self.figure else ""
        return (
            f"{format_counts(self.counts)}\n{self.n_rollers} rollers simulated in "
            f"{self.wall_time_s:.2f} s -> {self.path}{figure}"
        )

    def to_dict(self) -> dict[str, Any]:
        """Path, counts per block, rollers, wall time and figure, as JSON types."""
        return {
            "path": str(self.path),
            "counts": self.counts.to_dict(orient="records"),
            "n_rollers": self.n_rollers,
            "wall_time_s": self.wall_time_s,
            "figure": None if self.figure is None else str(self.figure),
        }
