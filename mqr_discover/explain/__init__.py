"""Explain anomalous motion with dimensionless groups: the collapse of the anomalous rate onto
Π_ω, the onset Π_ω*, a short rule, and models trained at one field and scored at others.

Modules: ``_groups`` (the groups and which mobility belongs in Π_ω), ``_collapse`` (rate curves
and their spread), ``_threshold`` (Π_ω*), ``_rule`` (the short rule), ``_transfer`` (models
scored across fields), ``_figure``, ``_report``, ``_run`` (:func:`explain`).
"""

from ._collapse import CollapseCurves, CollapseSpread, collapse_curves, collapse_spread
from ._groups import MobilityChoice, dimensionless_groups
from ._rule import GroupRule
from ._run import ExplainResult, ExplainSettings, explain
from ._threshold import OnsetThreshold, onset_threshold

__all__ = [
    "CollapseCurves",
    "CollapseSpread",
    "ExplainResult",
    "ExplainSettings",
    "GroupRule",
    "MobilityChoice",
    "OnsetThreshold",
    "collapse_curves",
    "collapse_spread",
    "dimensionless_groups",
    "explain",
    "onset_threshold",
]
