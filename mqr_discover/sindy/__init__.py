"""Equation discovery: SINDy recovers the velocity and moment equations and is scored against
the truth computed from the model's parameters.

Modules: ``_library`` (monomials without exact collinearities), ``_truth`` (true equations),
``_model`` (the estimator), ``_diagnostics`` (collinear groups), ``_metrics`` (scores),
``_rollout`` (held-out rollouts), ``_report`` (files and figures), ``_fit`` (the pipeline).
"""

from ._fit import SindyFit, add_noise, fit_sindy, load_scaled_trajectories, load_sindy
from ._library import INPUTS, STATE, VARIABLES, monomial_name, parse_monomial
from ._model import MQRSindy, SindySettings
from ._truth import true_equations

__all__ = [
    "INPUTS",
    "STATE",
    "VARIABLES",
    "MQRSindy",
    "SindyFit",
    "SindySettings",
    "add_noise",
    "fit_sindy",
    "load_scaled_trajectories",
    "load_sindy",
    "monomial_name",
    "parse_monomial",
    "true_equations",
]
