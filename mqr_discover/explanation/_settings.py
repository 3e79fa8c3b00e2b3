"""Settings of :func:`~mqr_discover.explanation.explain`, with the tolerances its report's wording
follows. Light: the command line reads its defaults from here."""

from __future__ import annotations

from dataclasses import dataclass, field

from reference_model import InputError

from ..anomaly._settings import AnomalySettings

#: The files :meth:`~mqr_discover.explanation.ExplainResult.save` writes.
REPORT_FILE, JSON_FILE, FIGURE_FILE = "explain.md", "explain.json", "collapse.png"


@dataclass(frozen=True)
class ExplainSettings:
    """Settings of :func:`~mqr_discover.explanation.explain`, with the tolerances its report's wording follows.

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
            raise InputError("test_fraction and confidence must be in (0, 1)")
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
            raise InputError(
                "n_bins, joint_bins, min_block_n, n_boot, rule_max_conditions must be >= 1"
            )
        if self.rule_max_depth > 3:
            raise InputError("the short rule has depth <= 3")
