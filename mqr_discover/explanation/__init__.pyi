"""Type stub of :mod:`mqr_discover.explanation`: its public names, loaded lazily (SPEC 1)."""

from ._collapse import Collapse, CollapseCurves, CollapseSpread, collapse_curves, collapse_spread
from ._groups import MobilityChoice, dimensionless_groups
from ._result import ExplainResult
from ._rule import GroupRule
from ._run import explain
from ._settings import ExplainSettings
from ._threshold import OnsetThreshold, onset_threshold

__all__ = [
    "Collapse",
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
