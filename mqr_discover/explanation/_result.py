""":class:`ExplainResult`: what :func:`~mqr_discover.explanation.explain` measured, and its files."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from .._io import atomic_directory, write_json
from ._collapse import Collapse
from ._figure import plot_collapse
from ._groups import MobilityChoice
from ._report import report_dict, report_markdown, summary_text
from ._rule import GroupRule
from ._settings import FIGURE_FILE, JSON_FILE, REPORT_FILE, ExplainSettings
from ._threshold import OnsetThreshold


@dataclass(frozen=True)
class ExplainResult:
    """What :func:`~mqr_discover.explanation.explain` measured (see ``save`` for the files).

    Attributes
    ----------
    dataset_names : tuple of str
    mobility : MobilityChoice
        The collapse with each candidate mobility in Π_ω, on these datasets.
    pi_omega_mobility : str
        The mobility Π_ω is built with.
    collapse : Collapse
    threshold : OnsetThreshold
        Π_ω*, measured on the training split.
    below : DataFrame
        Per evaluation set: ``evaluation, n_anomalous, n_anomalous_below, n, n_below``.
    rule : GroupRule
        The fitted short rule.
    scores : DataFrame
        Every model on every evaluation set (see ``score_models``).
    train_field_mT : float
    settings : ExplainSettings
    seed : int
    inputs : tuple of str
        Paths of the datasets it was given (never replaced by ``save``).
    """

    dataset_names: tuple[str, ...]
    mobility: MobilityChoice
    pi_omega_mobility: str
    collapse: Collapse
    threshold: OnsetThreshold
    below: pd.DataFrame
    rule: GroupRule
    scores: pd.DataFrame
    train_field_mT: float
    settings: ExplainSettings
    seed: int
    inputs: tuple[str, ...] = ()

    def summary(self) -> str:
        """The report's headline numbers, for the terminal."""
        return summary_text(self)

    def to_dict(self) -> dict[str, Any]:
        """The content of ``explain.json``."""
        return report_dict(self)

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``explain.md``, ``explain.json`` and ``collapse.png`` into the directory
        ``out``, atomically (never replacing one of the datasets it was given).

        Returns
        -------
        Path
            ``out``.
        """
        with atomic_directory(out, force=force, input_paths=list(self.inputs)) as staging:
            plot_collapse(self, staging / FIGURE_FILE)
            (staging / REPORT_FILE).write_text(report_markdown(self), encoding="utf-8")
            write_json(staging / JSON_FILE, self.to_dict())
        return Path(out)
