"""Explain anomalous motion with dimensionless groups: the collapse of the anomalous rate onto
Π_ω, the onset Π_ω*, a short rule, and models trained at one field and scored at others.

Modules, in the shape of every stage: ``_settings`` (:class:`ExplainSettings`), ``_run``
(:func:`explain`), ``_result`` (:class:`ExplainResult`), ``_report`` (``explain.md``,
``explain.json``), ``_figure`` (``collapse.png``); and the stage's own: ``_groups`` (which
mobility belongs in Π_ω), ``_collapse`` (rate curves and their spread), ``_threshold`` (Π_ω*),
``_rule`` (the short rule), ``_transfer`` (models scored across fields). The groups are
:func:`mqr_discover.features.dimensionless_groups`.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..features import dimensionless_groups
    from ._collapse import CollapseCurves, CollapseSpread, collapse_curves, collapse_spread
    from ._groups import MobilityChoice
    from ._result import Collapse, ExplainResult
    from ._rule import GroupRule
    from ._run import explain
    from ._settings import ExplainSettings
    from ._threshold import OnsetThreshold, onset_threshold

# The stage's public names, imported on first access: the command line reads the settings
# (``_settings``) without loading scikit-learn.
_LAZY = {
    "dimensionless_groups": "..features",
    "CollapseCurves": "._collapse",
    "CollapseSpread": "._collapse",
    "collapse_curves": "._collapse",
    "collapse_spread": "._collapse",
    "MobilityChoice": "._groups",
    "Collapse": "._result",
    "ExplainResult": "._result",
    "GroupRule": "._rule",
    "explain": "._run",
    "ExplainSettings": "._settings",
    "OnsetThreshold": "._threshold",
    "onset_threshold": "._threshold",
}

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


def __dir__() -> list[str]:
    return list(__all__)


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
