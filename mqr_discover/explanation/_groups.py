"""The dimensionless groups of each roller and which mobility belongs in Π_ω.

The groups themselves are :func:`mqr_discover.features.dimensionless_groups`, shared with the
anomaly model, so that a model trained on them and this analysis use one definition.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from reference_model import InputError

from .._dataset import Dataset
from ..features import (
    MOBILITY_CANDIDATES,
    PI_OMEGA_MOBILITY,
    POSITIVE,
    STRAIGHT,
    dimensionless_groups,
    mobility_value,
)
from ._collapse import CollapseSpread, collapse_spread, joint_curves

__all__ = ["MobilityChoice", "binary_rollers", "choose_mobility", "dimensionless_groups"]

#: Block keys of the collapse: one curve per dataset, field and frequency.
BLOCK_KEYS = ("dataset", "field_mT", "frequency_hz")


def binary_rollers(datasets: Sequence[Dataset], mobility: str = PI_OMEGA_MOBILITY) -> pd.DataFrame:
    """The non-straight rollers of all datasets, with their groups.

    Returns
    -------
    DataFrame
        The ``rollers.parquet`` columns, plus ``dataset`` (position in ``datasets``),
        ``anomalous`` (bool) and ``pi_omega``, ``pi_v``, ``sin2_elevation``, each computed with
        its own dataset's parameters; straight rollers are left out.
    """
    parts = []
    for i, data in enumerate(datasets):
        r = data.rollers[data.rollers["label"].astype(str) != STRAIGHT].reset_index(drop=True)
        g = dimensionless_groups(r, data.params, mobility)
        parts.append(r.assign(dataset=i, anomalous=r["label"].astype(str) == POSITIVE).join(g))
    table = pd.concat(parts, ignore_index=True)
    if not np.isfinite(table["pi_omega"].to_numpy()).all():
        raise InputError("a roller with zero moment has no finite Π_ω; remove it")
    return table


@dataclass(frozen=True)
class MobilityChoice:
    """How well the rate of different campaigns collapses onto the groups, with each candidate
    mobility in Π_ω.

    The campaigns are compared cell by cell of a grid over (Π_ω, Π_v, sin² elevation): if the
    rate is a function of the groups alone, campaigns with different mobilities agree in every
    cell (dispersion about 1).

    Attributes
    ----------
    candidates : tuple of str
        The mobilities tried (``MOBILITY_CANDIDATES``).
    spreads : tuple of CollapseSpread
        The spread between datasets for each candidate.
    best : str
        The candidate with the smallest dispersion.
    plain_pi_v : CollapseSpread
        The spread with ``best`` but Π_v = v0 / (a ω), without the mobility ratio μ_r / μ_t.
    distinguishable : bool
        Whether the datasets can tell the candidates apart at all: only if the ratio of two
        mobilities differs between datasets (otherwise the candidates' Π_ω differ by one factor).
    """

    candidates: tuple[str, ...]
    spreads: tuple[CollapseSpread, ...]
    best: str
    plain_pi_v: CollapseSpread
    distinguishable: bool


def _joint_spread(
    table: pd.DataFrame, pi_v: np.ndarray, n_bins: tuple[int, int, int], min_n: int
) -> CollapseSpread:
    curves = joint_curves(
        [table["pi_omega"].to_numpy(), pi_v, table["sin2_elevation"].to_numpy()],
        [True, True, False],
        n_bins,
        table["anomalous"].to_numpy(),
        table[["dataset"]],
    )
    return collapse_spread(curves, min_n)


def choose_mobility(
    datasets: Sequence[Dataset], n_bins: tuple[int, int, int] = (10, 8, 2), min_n: int = 30
) -> MobilityChoice:
    """Measure, for every candidate mobility, how well the datasets' rates collapse onto the
    groups (see :class:`MobilityChoice`)."""
    spreads = []
    for mobility in MOBILITY_CANDIDATES:
        table = binary_rollers(datasets, mobility)
        spreads.append(_joint_spread(table, table["pi_v"].to_numpy(), n_bins, min_n))
    dispersions = np.array([s.dispersion for s in spreads])
    best = (
        MOBILITY_CANDIDATES[int(np.nanargmin(dispersions))]
        if np.isfinite(dispersions).any()
        else PI_OMEGA_MOBILITY
    )
    table = binary_rollers(datasets, best)
    ratio = np.array([d.params.mu_r / d.params.mu_t for d in datasets])
    plain = _joint_spread(
        table, table["pi_v"].to_numpy() / ratio[table["dataset"].to_numpy()], n_bins, min_n
    )
    values = np.array(
        [[mobility_value(d.params, m) for m in MOBILITY_CANDIDATES] for d in datasets]
    )
    ratios = values / values[:, :1]
    distinguishable = bool(np.any(ratios.max(axis=0) > ratios.min(axis=0) * (1 + 1e-9)))
    return MobilityChoice(MOBILITY_CANDIDATES, tuple(spreads), best, plain, distinguishable)
