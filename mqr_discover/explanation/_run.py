"""``explain``: why rollers go against the field, from the dimensionless groups."""

from __future__ import annotations

import math
import os
from collections.abc import Sequence

import numpy as np
import pandas as pd
from sklearn.model_selection import train_test_split

from reference_model import PAM2_PER_AM2, InputError

from .._dataset import Dataset, load_dataset
from ..features import PI_OMEGA_MOBILITY
from ._collapse import Collapse, collapse_curves, collapse_spread, joint_curves, log_edges
from ._groups import BLOCK_KEYS, binary_rollers, choose_mobility
from ._result import ExplainResult
from ._rule import GroupRule
from ._settings import ExplainSettings
from ._threshold import fraction_below, onset_threshold
from ._transfer import EvaluationSet, score_models

__all__ = ["explain"]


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
    InputError
        For no dataset, a malformed one, or too few anomalous rollers at the training field.
    """
    settings = settings or ExplainSettings()
    if not datasets:
        raise InputError("explain needs at least one dataset")
    loaded = [d if isinstance(d, Dataset) else load_dataset(d) for d in datasets]
    names = tuple(d.name if d.path is None else d.path.name for d in loaded)
    if len(set(names)) < len(names):  # e.g. runs/a/data and runs/b/data
        names = tuple(f"{i}:{n}" for i, n in enumerate(names))
    table = binary_rollers(loaded)
    first = table[table["dataset"] == 0]
    if first.empty:
        raise InputError(
            f"{names[0]} has no regular or anomalous rollers (all are straight at its label "
            "threshold): nothing to explain"
        )
    b0 = settings.train_field_mT
    b0 = float(first["field_mT"].mode().iloc[0]) if b0 is None else float(b0)
    at_b0 = first[np.isclose(first["field_mT"], b0)]
    n_anom = int(at_b0["anomalous"].sum())
    if (
        n_anom < settings.forest.min_per_class
        or len(at_b0) - n_anom < settings.forest.min_per_class
    ):
        raise InputError(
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
        inputs=tuple(str(d.path) for d in loaded if d.path is not None),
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
    n_test = math.ceil(test_fraction * len(rollers))
    if min(n_test, len(rollers) - n_test) < strata.nunique():
        strata = pd.Series(label)  # too few rollers for every frequency: by label alone
    if min(n_test, len(rollers) - n_test) < strata.nunique() or strata.value_counts().min() < 2:
        raise InputError(
            f"{len(rollers)} rollers are too few to hold {test_fraction:.0%} out with both labels "
            "on either side; use a larger dataset"
        )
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
