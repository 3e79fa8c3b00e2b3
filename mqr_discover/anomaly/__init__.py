"""Anomaly prediction: a random forest learns which rollers go against the field and
reproduces the paper's Fig. 4, and the paper's statements are checked against the campaign.

Modules, in the shape of every stage: ``_settings`` (:class:`AnomalySettings`, the verdict
:class:`Tolerances`), ``_run`` (:func:`train_anomaly_model`), ``_result`` (:class:`AnomalyFit`),
``_report`` (text and JSON), ``_figure`` (Fig. 4); and the stage's own: ``_model`` (the
estimator and its threshold), ``_eval`` (split, metrics, importance, partial dependence),
``_predict`` (the loaded model), ``_io`` and ``_safety`` (the model file), ``_paper`` (the
paper's figures), ``_numbers``, ``_verdicts`` and ``_comparison`` (the paper comparison).
The features are :mod:`mqr_discover.features`.
"""

import lazy_loader as _lazy

# The public names of __init__.pyi, each imported on first use: the command line reads the
# settings (``_settings``) without loading scikit-learn.
__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
