"""``explain``: why rollers go against the field, from the dimensionless groups."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from sklearn.model_selection import train_test_split

from .._dataset import Dataset, load_dataset
from .._io import atomic_directory
from ..anomaly._eval import AnomalySettings
from ..anomaly._features import PAM2_PER_AM2, PI_OMEGA_MOBILITY
from ._collapse import (
    CollapseCurves,
    CollapseSpread,
    collapse_curves,
    collapse_spread,
    joint_curves,
    log_edges,
)
from ._groups import BLOCK_KEYS, MobilityChoice, binary_rollers, choose_mobility
from ._rule import GroupRule
from ._threshold import OnsetThreshold, fraction_below, onset_threshold
from ._transfer import EvaluationSet, score_models


@dataclass(frozen=True)
class ExplainSettings:
    """Settings of :func:`explain`, with the tolerances its report's wording follows.

    Attributes
    ----------
    test_fraction : float
        Held-out fraction of the training field's rollers (stratified by label and frequency).
    train_field_mT : float or None
        B0 [mT] to train on (default: the most common field of the first dataset).
    n_bins : int
        Log-spaced Π_ω bins of the collapse.
    joint_bins : tuple of int
        Bins of Π_ω (log), Π_v (log) and sin² elevation (even) of the joint collapse.
    min_block_n : int
        Fewest rollers of a block in a bin for it to enter the spread.
    n_boot : int
        Bootstrap replicates of Π_ω*.
    confidence : float
        Coverage of the Π_ω* interval.
    rule_max_conditions, rule_max_depth, rule_min_samples_leaf : int
        Size of the short rule (a decision tree on the groups).
    forest : AnomalySettings
        The random forest (the one ``predict-anomaly`` trains).
    collapse_z : float
        Tolerance: curves "collapse" when their dispersion is at most 1 + z sqrt(2 / dof).
    auc_tolerance : float
        Tolerance: two AUCs (or APs) "agree" when they differ by at most this.
    rule_auc_ratio : float
        Target: the rule "keeps up" when its held-out AUC is at least this times the forest's.
    transfer_auc, transfer_ap : float
        Targets: a model "transfers" to a field when it reaches both there.
    boosting_threads : int
        OpenMP threads of gradient boosting: on a shared machine more threads busy-wait and
        slow it down many times over (``bench/explain.py`` times one and two).
    """

    test_fraction: float = 0.2
    train_field_mT: float | None = None
    n_bins: int = 16
    joint_bins: tuple[int, int, int] = (16, 12, 3)
    min_block_n: int = 30
    n_boot: int = 2000
    confidence: float = 0.95
    rule_max_conditions: int = 3
    rule_max_depth: int = 3
    rule_min_samples_leaf: int = 50
    forest: AnomalySettings = field(default_factory=AnomalySettings)
    collapse_z: float = 3.0
    auc_tolerance: float = 0.005
    rule_auc_ratio: float = 0.95
    transfer_auc: float = 0.98
    transfer_ap: float = 0.8
    boosting_threads: int = 1

    def __post_init__(self) -> None:
        if not 0.0 < self.test_fraction < 1.0 or not 0.0 < self.confidence < 1.0:
            raise ValueError("test_fraction and confidence must be in (0, 1)")
        if (
            min(
                self.n_bins,
                self.min_block_n,
                self.n_boot,
                self.rule_max_conditions,
                *self.joint_bins,
            )
            < 1
        ):
            raise ValueError(
                "n_bins, joint_bins, min_block_n, n_boot, rule_max_conditions must be >= 1"
            )
        if self.rule_max_depth > 3:
            raise ValueError("the short rule has depth <= 3")


@dataclass(frozen=True)
class Collapse:
    """Rate curves of every (dataset, field, frequency) block.

    Attributes
    ----------
    pi_omega : CollapseCurves
        Against Π_ω.
    moment : CollapseCurves
        Against |m0| [pA m²] (the same rollers without the group's scaling): the baseline.
    spread, spread_moment : CollapseSpread
        Between-block spread of each.
    spread_fields : CollapseSpread
        Against Π_ω with one curve per (dataset, field), pooling frequencies.
    joint, joint_fields : CollapseSpread
        Blocks (and fields) compared cell by cell of a grid over all three groups.
    """

    pi_omega: CollapseCurves
    moment: CollapseCurves
    spread: CollapseSpread
    spread_moment: CollapseSpread
    spread_fields: CollapseSpread
    joint: CollapseSpread
    joint_fields: CollapseSpread


@dataclass(frozen=True)
class ExplainResult:
    """What :func:`explain` measured (see :meth:`save` for the files).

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

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> dict[str, Path]:
        """Write ``explain.md``, ``explain.json``, ``collapse.png`` to ``out`` (atomically).

        Returns
        -------
        dict
            ``{"report", "json", "figure"}`` -> path.
        """
        from ._figure import plot_collapse
        from ._report import report_json, report_markdown

        out = Path(out)
        with atomic_directory(out, force=force) as staging:
            plot_collapse(self, staging / "collapse.png")
            (staging / "explain.md").write_text(report_markdown(self))
            (staging / "explain.json").write_text(report_json(self))
        return {
            "report": out / "explain.md",
            "json": out / "explain.json",
            "figure": out / "collapse.png",
        }

    def summary(self) -> str:
        """The report's headline numbers, for the terminal."""
        from ._report import summary_lines

        return "\n".join(summary_lines(self))


def _collapse(table: pd.DataFrame, settings: ExplainSettings) -> Collapse:
    a = table["anomalous"].to_numpy()
    x = table["pi_omega"].to_numpy()
    m = table["m0_norm_Am2"].to_numpy() * PAM2_PER_AM2
    blocks = table[list(BLOCK_KEYS)]
    curves = collapse_curves(x, a, blocks, log_edges(x, settings.n_bins))
    moment = collapse_curves(m, a, blocks, log_edges(m, settings.n_bins))
    fields = collapse_curves(x, a, table[["dataset", "field_mT"]], curves.edges)
    groups = [x, table["pi_v"].to_numpy(), table["sin2_elevation"].to_numpy()]
    joint = [
        collapse_spread(
            joint_curves(groups, [True, True, False], settings.joint_bins, a, keys),
            settings.min_block_n,
        )
        for keys in (blocks, table[["dataset", "field_mT"]])
    ]
    return Collapse(
        pi_omega=curves,
        moment=moment,
        spread=collapse_spread(curves, settings.min_block_n),
        spread_moment=collapse_spread(moment, settings.min_block_n),
        spread_fields=collapse_spread(fields, settings.min_block_n),
        joint=joint[0],
        joint_fields=joint[1],
    )


def _evaluation_sets(
    table: pd.DataFrame, names: Sequence[str], field_mT: float, test: np.ndarray
) -> list[EvaluationSet]:
    sets = [EvaluationSet(f"held-out ({names[0]})", field_mT, test)]
    for (i, b0), part in table.groupby(["dataset", "field_mT"], sort=True):
        if i == 0 and np.isclose(b0, field_mT):
            continue
        sets.append(
            EvaluationSet(f"{names[int(i)]} at {b0:g} mT", float(b0), part.index.to_numpy())
        )
    return sets


def explain(
    datasets: Sequence[Dataset | str | os.PathLike[str]],
    settings: ExplainSettings | None = None,
    *,
    seed: int = 0,
) -> ExplainResult:
    """Explain anomalous motion with the dimensionless groups.

    Parameters
    ----------
    datasets : sequence of Dataset or path
        Campaigns written by ``mqr-discover generate``; the models are trained on the first
        one's rollers at one field (``settings.train_field_mT``) and scored on every other
        (dataset, field).
    settings : ExplainSettings, optional
    seed : int
        Seed of the split, the models and the bootstrap.

    Returns
    -------
    ExplainResult

    Raises
    ------
    ValueError
        For no dataset, a malformed one, or too few anomalous rollers at the training field.
    """
    settings = settings or ExplainSettings()
    if not datasets:
        raise ValueError("explain needs at least one dataset")
    loaded = [d if isinstance(d, Dataset) else load_dataset(d) for d in datasets]
    names = tuple(d.name if d.path is None else d.path.name for d in loaded)
    if len(set(names)) < len(names):  # e.g. runs/a/data and runs/b/data
        names = tuple(f"{i}:{n}" for i, n in enumerate(names))
    table = binary_rollers(loaded)
    first = table[table["dataset"] == 0]
    b0 = settings.train_field_mT
    b0 = float(first["field_mT"].mode().iloc[0]) if b0 is None else float(b0)
    at_b0 = first[np.isclose(first["field_mT"], b0)]
    n_anom = int(at_b0["anomalous"].sum())
    if (
        n_anom < settings.forest.min_per_class
        or len(at_b0) - n_anom < settings.forest.min_per_class
    ):
        raise ValueError(
            f"{names[0]} has {n_anom} anomalous of {len(at_b0)} non-straight rollers at {b0:g} mT; "
            f"explain needs at least {settings.forest.min_per_class} of each class there"
        )
    tr, te = _split(at_b0, settings.test_fraction, seed)
    train, test = at_b0.index.to_numpy()[tr], at_b0.index.to_numpy()[te]
    ss = np.random.SeedSequence(seed)
    threshold = onset_threshold(
        table["pi_omega"].to_numpy()[train],
        table["anomalous"].to_numpy()[train],
        np.random.default_rng(ss.spawn(1)[0]),
        n_boot=settings.n_boot,
        confidence=settings.confidence,
    )
    sets = _evaluation_sets(table, names, b0, test)
    below = pd.DataFrame([_below(s.name, table.iloc[s.positions], threshold.value) for s in sets])
    rule = GroupRule(
        settings.rule_max_conditions, settings.rule_max_depth, settings.rule_min_samples_leaf, seed
    )
    scores, fitted = score_models(
        table,
        train,
        sets,
        forest=settings.forest,
        rule=rule,
        seed=seed,
        boosting_threads=settings.boosting_threads,
    )
    return ExplainResult(
        dataset_names=names,
        mobility=choose_mobility(loaded, min_n=settings.min_block_n),
        pi_omega_mobility=PI_OMEGA_MOBILITY,
        collapse=_collapse(table, settings),
        threshold=threshold,
        below=below,
        rule=fitted["rule (groups)"],  # type: ignore[arg-type]
        scores=scores,
        train_field_mT=b0,
        settings=settings,
        seed=seed,
    )


def _split(rollers: pd.DataFrame, test_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Positions of training and held-out rollers, stratified by label x frequency (a roller
    alone in its stratum joins the largest stratum of its label)."""
    label = rollers["anomalous"].map({True: "a", False: "r"}).to_numpy()
    strata = pd.Series(label + "|" + rollers["frequency_hz"].map("{:.6g}".format).to_numpy())
    counts = strata.value_counts()
    for i in np.flatnonzero((strata.map(counts) < 2).to_numpy()):
        same = counts[counts.index.str.startswith(label[i] + "|") & (counts >= 2)]
        if len(same):
            strata.iloc[i] = same.idxmax()
    positions = np.arange(len(rollers))
    train, test = train_test_split(
        positions, test_size=test_fraction, stratify=strata.to_numpy(), random_state=seed
    )
    return np.sort(train), np.sort(test)


def _below(name: str, part: pd.DataFrame, threshold: float) -> dict[str, object]:
    k, n_a = fraction_below(part["pi_omega"].to_numpy(), part["anomalous"].to_numpy(), threshold)
    return {
        "evaluation": name,
        "n_anomalous": n_a,
        "n_anomalous_below": k,
        "n": len(part),
        "n_below": int((part["pi_omega"].to_numpy() < threshold).sum()),
    }
