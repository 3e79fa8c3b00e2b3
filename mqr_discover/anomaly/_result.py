""":class:`AnomalyFit`: a trained and evaluated anomaly classifier, and its files."""

from __future__ import annotations

import os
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
        Paths of the datasets it was trained on or compared with (never replaced by
        :meth:`save`).
    others : tuple of Comparison
        The paper comparison of each campaign it was compared with (``compare_with`` of
        :func:`~mqr_discover.anomaly.train_anomaly_model`), set beside its own.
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
    others: tuple[Comparison, ...] = ()

    @cached_property
    def comparison(self) -> Comparison | None:
        """The paper's Fig. 4 statements against the training campaign and the classifier
        (None for a model on the group features: Fig. 4 is over the raw ones)."""
        if self.model.features_kind != "raw":
            return None
        outputs = ClassifierOutputs(self.held_out, self.partial_dependence, self.metrics)
        return compare(self.rollers, outputs, name=self.name, sampling=self.sampling)

    @property
    def comparisons(self) -> list[Comparison]:
        """``comparison``, then those of ``others`` (empty for a model on the group
        features)."""
        return [] if self.comparison is None else [self.comparison, *self.others]

    def summary(self) -> str:
        """A few lines for the terminal: metrics, threshold, importances, the paper comparison."""
        text = fit_summary(self.metrics, self.wall_time_s)
        if self.comparisons:
            text += "\n" + comparison_summary(self.comparisons)
        return text

    def to_dict(self) -> dict[str, Any]:
        """Everything the fit writes as JSON: the content of ``metrics.json`` and, under
        ``paper_comparison`` (for a model on the raw features), that of
        ``paper_comparison.json``."""
        out = dict(self.metrics)
        if self.comparisons:
            out["paper_comparison"] = comparison_json(self.comparisons)
        return out

    def save(
        self,
        out: str | os.PathLike[str],
        *,
        force: bool = False,
        figures: bool = True,
    ) -> Path:
        """Write ``model.skops``, ``metrics.json`` and, for a model on the raw features,
        ``paper_comparison.md`` and ``paper_comparison.json`` and, with ``figures``,
        ``fig4.png`` with one PNG per panel, into the directory ``out``, atomically. None of
        ``inputs`` is ever replaced.

        Returns
        -------
        Path
            ``out``.
        """
        with atomic_directory(out, force=force, input_paths=self.inputs) as staging:
            save_model(
                staging / MODEL_FILE,
                self.model.estimator,
                training_manifest=self.model.training_manifest.to_dict(),
                features=self.model.features,
                training_domain=self.model.training_domain,
            )
            write_json(staging / METRICS_FILE, self.metrics)
            comparisons = self.comparisons
            if comparisons:
                text = comparison_markdown(
                    comparisons,
                    paper=load_paper_reported(),
                    tolerances=TOLERANCES,
                    metrics=self.metrics,
                )
                (staging / COMPARISON_FILE).write_text(text, encoding="utf-8")
                write_json(staging / COMPARISON_JSON, self.to_dict()["paper_comparison"])
            if figures and comparisons:
                plot_fig4(
                    self.rollers,
                    self.held_out,
                    self.partial_dependence,
                    staging / FIG4_FILE,
                    threshold_deg=self.model.training_manifest.settings.label_threshold_deg,
                )
        return Path(out)
