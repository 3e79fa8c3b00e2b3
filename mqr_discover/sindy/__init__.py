"""Equation discovery: SINDy recovers the velocity and moment equations, estimates the
mobilities from the coefficients, and checks (and scores against) a claimed truth.

Modules: ``_settings`` (settings), ``_run`` (:func:`fit_sindy`), ``_result``
(:class:`SindyFit`, :func:`load_sindy`), ``_report`` (text and JSON), ``_figure`` (figures);
the computations: ``_data`` and ``_checks`` (the trajectories and what they can check),
``_library`` (monomials), ``_symmetry`` (rotation-covariant candidates), ``_rows`` (weak and
strong forms), ``_regression`` (sufficient statistics, STLSQ, cross-validation, bootstrap),
``_model`` (the estimator), ``_diagnostics`` (collinearities), ``_truth`` (the true
equations), ``_estimate`` (mobilities and the truth check), ``_metrics`` (scores),
``_rollout`` (rollouts).
"""

from ._data import add_noise, load_data
from ._library import INPUTS, STATE, VARIABLES, monomial_name, parse_monomial
from ._model import MQRSindy, initial_state
from ._result import SindyFit, load_sindy
from ._run import fit_sindy
from ._settings import FitOptions, SindySettings
from ._truth import true_equations

__all__ = [
    "INPUTS",
    "STATE",
    "VARIABLES",
    "FitOptions",
    "MQRSindy",
    "SindyFit",
    "SindySettings",
    "add_noise",
    "fit_sindy",
    "initial_state",
    "load_data",
    "load_sindy",
    "monomial_name",
    "parse_monomial",
    "true_equations",
]
