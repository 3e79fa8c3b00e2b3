""":class:`AnomalyFit`: a trained and evaluated anomaly classifier, and its files."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import pandas as pd

from .._dataset import Dataset
from .._io import atomic_directory, write_json
from ..features import MOBILITY_SYMBOLS
from ._comparison import ClassifierOutputs, Comparison, compare
from ._eval import PartialDependence
from ._figure import plot_fig4
from ._model_file import save_model
from ._paper import load_paper_reported
from ._predict import AnomalyModel
from ._report import comparison_json, comparison_markdown, comparison_summary, fit_summary
from ._settings import TOLERANCES

MODEL_FILE = "model.skops"
METRICS_FILE = "metrics.json"
FIG4_FILE = "fig4.png"
COMPARISON_FILE = "paper_comparison.md"
COMPARISON_JSON = "paper_comparison.json"


def campaign_sampling(dataset: Dataset) -> dict[str, Any]:
    """How a campaign drew its rollers (empty for rollers given as a file)."""
    design = dataset.manifest.design
    if design is None:
        return {}
    return {"orientation": design.orientation, "log_uniform_moment": design.log_uniform_moment}


def model_name(dataset: Dataset) -> str:
    """A short name of a campaign's model: its mobilities, its sampling of the moment's
    direction, and where it came from."""
    p, s = dataset.params, campaign_sampling(dataset)
    mobilities = ", ".join(
        f"{MOBILITY_SYMBOLS[k]} {getattr(p, k):.3g}".replace("e+", "e")
        for k in ("mu_r", "mu_perp", "mu_t")
    )
    sampling = ""
    if s:
        sampling = f", {s['orientation']}" + (", log |m0|" if s["log_uniform_moment"] else "")
    where = dataset.name if dataset.path is None else dataset.path.name
    return f"{mobilities}{sampling} ({where})"


@dataclass(frozen=True, eq=False)
class AnomalyFit:
    """A trained and evaluated anomaly classifier.

    Attributes
    ----------
    model : AnomalyModel
        The classifier with its features, training range and training manifest;
        ``model.predict_proba(rollers)`` gives ``p_anomalous`` for any rollers.
    metrics : dict
        The content of ``metrics.json``: held-out ROC AUC, average precision, balanced
        accuracy, counts, straight rollers, permutation importance, partial dependence, timing.
    rollers : DataFrame
        The training dataset's roller table (for the figures and the paper comparison).
    held_out : DataFrame
        Held-out rollers (all labels) with ``p_anomalous`` and ``predicted_anomalous``.
    partial_dependence : PartialDependence
    wall_time_s : float
        Training and evaluation time [s].
    name : str
        The training campaign's name in the paper comparison (``model_name``).
    sampling : dict
        How the training campaign drew its rollers (``campaign_sampling``).
    inputs : tuple of str
        Paths of the datasets it was trained on (never replaced by :meth:`save`).
    """

    model: AnomalyModel
    metrics: dict[str, Any]
    rollers: pd.DataFrame
    held_out: pd.DataFrame
    partial_dependence: PartialDependence
    wall_time_s: float
    name: str = "this campaign"
    sampling: dict[str, Any] | None = None
    inputs: tuple[str, ...] = ()

    @cached_property
    def comparison(self) -> Comparison | None:
        """The paper's Fig. 4 statements against the training campaign and the classifier
        (None for a model on the group features: Fig. 4 is over the raw ones)."""
        if self.model.features_kind != "raw":
            return None
        outputs = ClassifierOutputs(self.held_out, self.partial_dependence, self.metrics)
        return compare(self.rollers, outputs, name=self.name, sampling=self.sampling)

    def comparisons(self, compare_with: Sequence[Dataset] = ()) -> list[Comparison]:
        """``comparison``, then the simulation of each campaign in ``compare_with``."""
        if self.comparison is None:
            return []
        paper = load_paper_reported()
        others = [
            compare(d.rollers, name=model_name(d), sampling=campaign_sampling(d), paper=paper)
            for d in compare_with
        ]
        return [self.comparison, *others]

    def summary(self) -> str:
        """A few lines for the terminal: metrics, threshold, importances, the paper comparison."""
        text = fit_summary(self.metrics, self.wall_time_s)
        if self.comparison is not None:
            text += "\n" + comparison_summary([self.comparison])
        return text

    def to_dict(self) -> dict[str, Any]:
        """The content of ``metrics.json``."""
        return dict(self.metrics)

    def save(
        self,
        out: str | os.PathLike[str],
        *,
        force: bool = False,
        figures: bool = True,
        compare_with: Sequence[Dataset] = (),
    ) -> Path:
        """Write ``model.skops``, ``metrics.json`` and, for a model on the raw features,
        ``paper_comparison.md`` and ``paper_comparison.json`` and, with ``figures``,
        ``fig4.png`` with one PNG per panel, into the directory ``out``, atomically.

        ``compare_with``: other campaigns (e.g. simulated with the calibrated mobilities, or
        with another sampling) whose simulation the paper comparison sets beside this one's.
        Neither the training dataset nor those are ever replaced.

        Returns
        -------
        Path
            ``out``.
        """
        inputs = [*self.inputs, *(str(d.path) for d in compare_with if d.path is not None)]
        with atomic_directory(out, force=force, input_paths=inputs) as staging:
            save_model(
                staging / MODEL_FILE,
                self.model.estimator,
                training_manifest=self.model.training_manifest.to_dict(),
                features=self.model.features,
                training_domain=self.model.training_domain,
            )
            write_json(staging / METRICS_FILE, self.to_dict())
            comparisons = self.comparisons(compare_with)
            if comparisons:
                text = comparison_markdown(
                    comparisons, paper=load_paper_reported(), tolerances=TOLERANCES,
                    metrics=self.metrics,
                )  # fmt: skip
                (staging / COMPARISON_FILE).write_text(text, encoding="utf-8")
                write_json(staging / COMPARISON_JSON, comparison_json(comparisons))
            if figures and comparisons:
                plot_fig4(
                    self.rollers,
                    self.held_out,
                    self.partial_dependence,
                    staging / FIG4_FILE,
                    threshold_deg=self.model.training_manifest.settings.label_threshold_deg,
                )
        return Path(out)
