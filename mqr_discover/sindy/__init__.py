"""Equation discovery: SINDy recovers the velocity and moment equations, estimates the
mobilities (the roller model fitted to the rates), and checks (and scores against) a claimed truth.

Modules: ``_settings`` (settings), ``_run`` (:func:`~mqr_discover.sindy.fit_sindy`), ``_result``
(:class:`SindyFit`, :func:`load_sindy`), ``_report`` (text and JSON), ``_figure`` (figures);
the computations: ``_data`` and ``_checks`` (the trajectories and what they can check),
``_library`` (monomials), ``_symmetry`` (rotation-covariant candidates), ``_rows`` (weak and
strong forms), ``_regression`` (sufficient statistics, STLSQ, cross-validation, bootstrap),
``_model`` (the estimator), ``_diagnostics`` (collinearities), ``_truth`` (the true
equations), ``_estimate`` (mobilities and the truth check), ``_metrics`` (scores),
``_rollout`` (rollouts).

The names are loaded on first use (declared in ``__init__.pyi``), so that the command line can
read :class:`SindySettings` without loading pysindy, pandas and scipy.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
