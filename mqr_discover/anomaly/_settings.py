"""Settings of the anomaly stage: training and evaluation (:class:`AnomalySettings`) and the
rules that turn the paper comparison's numbers into verdicts (:class:`Tolerances`).

This module imports nothing heavy: the command line reads its defaults from here.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any

from reference_model import InputError

from ..features import FEATURE_SETS

#: Parameters of the forest that :class:`AnomalySettings` passes to the estimator.
FOREST_PARAMETERS = ("n_estimators", "max_samples", "min_samples_leaf", "max_features", "n_jobs")


@dataclass(frozen=True)
class AnomalySettings:
    """Settings of ``predict-anomaly`` training and evaluation.

    The forest's parameters here are the one source of the estimator's defaults
    (:class:`~mqr_discover.anomaly.AnomalyForest` reads them from ``AnomalySettings()``).

    Attributes
    ----------
    test_fraction : float
        Fraction of the rollers held out for evaluation, stratified by label and frequency.
    n_estimators : int
        Trees in the forest.
    max_samples : float
        Fraction of training rows bootstrapped per tree.
    min_samples_leaf : int
        Minimum rows per leaf.
    max_features : float
        Fraction of the features tried at each split.
    n_jobs : int
        Parallel jobs of fitting and prediction (-1: all cores).
    permutation_repeats : int
        Shuffles per feature for the permutation importance on the held-out set.
    permutation_scoring : str
        Score whose drop measures importance (``average_precision``: a rare-class metric).
    pd_rows : int
        Held-out rows over which partial dependence is averaged (a seeded subsample).
    pd_grid : int
        Grid points per continuous feature (the frequency grid is the campaign's frequencies).
    pd_grid_2d : int
        Grid points per axis of the azimuth x elevation partial dependence.
    min_per_class : int
        Fewest anomalous (and regular) rollers to train on.
    features : str
        ``raw`` (the six features of Fig. 4) or ``groups`` (the three dimensionless groups).
    """

    test_fraction: float = 0.2
    n_estimators: int = 160
    max_samples: float = 0.5
    min_samples_leaf: int = 5
    max_features: float = 0.5
    n_jobs: int = -1
    permutation_repeats: int = 5
    permutation_scoring: str = "average_precision"
    pd_rows: int = 4000
    pd_grid: int = 25
    pd_grid_2d: int = 11
    min_per_class: int = 10
    features: str = "raw"

    def __post_init__(self) -> None:
        if self.features not in FEATURE_SETS:
            raise InputError(f"features must be one of {', '.join(FEATURE_SETS)}")
        if not 0.0 < self.test_fraction < 1.0:
            raise InputError("test_fraction must be in (0, 1)")
        if min(self.n_estimators, self.min_samples_leaf, self.permutation_repeats) < 1:
            raise InputError("n_estimators, min_samples_leaf, permutation_repeats must be >= 1")
        if min(self.pd_rows, self.pd_grid, self.pd_grid_2d, self.min_per_class) < 1:
            raise InputError("pd_rows, pd_grid, pd_grid_2d, min_per_class must be >= 1")
        if not 0.0 < self.max_samples <= 1.0 or not 0.0 < self.max_features <= 1.0:
            raise InputError("max_samples and max_features must be in (0, 1]")

    def forest_parameters(self) -> dict[str, Any]:
        """The estimator's parameters (``FOREST_PARAMETERS``), without the seed."""
        return {name: getattr(self, name) for name in FOREST_PARAMETERS}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return dataclasses.asdict(self)


#: The defaults, read by the estimator and by the command line.
DEFAULT_SETTINGS = AnomalySettings()

#: (azimuth, elevation) cells of the orientation maps, finest first: 30° × 20° cells in angle
#: (the map of Fig. 4(d)), then coarser ones for campaigns with few anomalous rollers.
CELL_GRIDS: tuple[tuple[int, int], ...] = ((12, 9), (6, 9), (6, 6), (4, 4), (3, 3), (2, 2))


def _doc(default: Any, doc: str) -> Any:
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class Tolerances:
    """The rules that turn the numbers of ``paper_comparison.md`` into verdicts (one table).

    Attributes
    ----------
    z_noise : float
        abs(z) of a score test up to which a difference is within sampling noise; intervals used
        by verdicts have the matching two-sided confidence (``noise_confidence``).
    relative_close : float
        Relative difference up to which a rate beyond sampling noise is still called close.
    alpha_flat : float
        χ² p-value below which the anomalous rate (or count) depends on an angle.
    min_expected_per_bin : float
        Fewest expected anomalous rollers per angle bin of that χ² test (fewer bins otherwise).
    max_angle_bins : int
        Most angle bins of the χ² test.
    importance_flat : float
        Permutation-importance share (of the largest) up to which the classifier ignores a
        feature.
    pd_fold_rising : float
        Ratio of the classifier's partial dependence over the fastest and the slowest
        ``speed_share`` of the speeds from which it rises with the speed.
    speed_share : float
        Share of the speed range at each end compared by the speed statement (0.2: fifths).
    speed_bins : int
        Equal bins of v0 for the binned rates and counts.
    moment_bins : int
        Equal bins of ‖m0‖ for the rate curve, the peak bin and the counts.
    moment_mass : float
        Central share of the anomalous ‖m0‖ distribution whose ends are compared with the
        paper's range.
    moment_factor : float
        Factor within which an end of that central share matches an end of the paper's range
        (read off a histogram).
    elevation_bands : int
        Equal bands of elevation angle for the counts of Fig. 4(d) (9: 20° bands; odd, so that
        one band is the equator).
    in_plane_deg : float
        the absolute elevation [deg] below which a moment counts as in the plane, for the contrast
        "out of plane against in plane" beside the paper's threshold.
    min_anomalous_per_cell : int
        Fewest anomalous rollers every orientation-map cell must hold; the finest grid of
        ``CELL_GRIDS`` that has them is used (no empty cells, no infinite ratios).
    pd_share_small : float
        Share of its peak below which the classifier's ‖m0‖ partial dependence counts as gone.
    confidence : float
        Two-sided confidence of the intervals shown beside numbers (Wilson, Katz).
    """

    z_noise: float = _doc(3.0, "|z| within sampling noise")
    relative_close: float = _doc(0.25, "relative difference 'close'")
    alpha_flat: float = _doc(0.01, "χ² p below which 'depends'")
    min_expected_per_bin: float = _doc(5.0, "expected anomalous per angle bin")
    max_angle_bins: int = _doc(12, "angle bins at most")
    importance_flat: float = _doc(0.10, "importance share the classifier 'ignores'")
    pd_fold_rising: float = _doc(1.5, "PD fold that 'rises'")
    speed_share: float = _doc(0.2, "share of the speed range at each end")
    speed_bins: int = _doc(9, "speed bins")
    moment_bins: int = _doc(15, "|m0| bins")
    moment_mass: float = _doc(0.90, "central share of anomalous |m0|")
    moment_factor: float = _doc(2.0, "factor on the |m0| range ends")
    elevation_bands: int = _doc(9, "elevation bands")
    in_plane_deg: float = _doc(15.0, "in-plane |elevation| [deg]")
    min_anomalous_per_cell: int = _doc(5, "anomalous rollers per map cell")
    pd_share_small: float = _doc(0.10, "share of the PD peak that is 'gone'")
    confidence: float = _doc(0.95, "confidence of the intervals shown")

    def __post_init__(self) -> None:
        if self.elevation_bands < 3 or self.elevation_bands % 2 == 0:
            raise InputError("elevation_bands must be odd and at least 3")
        if not 0.0 < self.speed_share < 0.5 or not 0.0 < self.moment_mass < 1.0:
            raise InputError("speed_share must be in (0, 0.5) and moment_mass in (0, 1)")
        if min(self.speed_bins, self.moment_bins, self.max_angle_bins) < 2:
            raise InputError("speed_bins, moment_bins and max_angle_bins must be >= 2")

    @property
    def noise_confidence(self) -> float:
        """Two-sided confidence that matches ``z_noise`` (0.9973 at z = 3)."""
        return math.erf(self.z_noise / math.sqrt(2.0))

    def describe(self) -> str:
        """One line listing every tolerance, for the report."""
        return "; ".join(f"{f.metadata['doc']}: {getattr(self, f.name):g}" for f in fields(self))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready copy."""
        return dataclasses.asdict(self)


TOLERANCES = Tolerances()
