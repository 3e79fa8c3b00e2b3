"""Explain anomalous motion with dimensionless groups: the collapse of the anomalous rate onto
Π_ω, the onset Π_ω*, a short rule, and models trained at one field and scored at others.

Modules, in the shape of every stage: ``_settings`` (:class:`ExplainSettings`), ``_run``
(:func:`~mqr_discover.explanation.explain`), ``_result`` (:class:`ExplainResult`), ``_report`` (``explain.md``,
``explain.json``), ``_figure`` (``collapse.png``); and the stage's own: ``_groups`` (which
mobility belongs in Π_ω), ``_collapse`` (rate curves and their spread), ``_threshold`` (Π_ω*),
``_rule`` (the short rule), ``_transfer`` (models scored across fields). The groups are
:func:`mqr_discover.features.dimensionless_groups`.
"""

import lazy_loader as _lazy

# The public names of __init__.pyi, each imported on first use: the command line reads the
# settings (``_settings``) without loading scikit-learn.
__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
