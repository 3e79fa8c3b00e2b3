"""Type stub of :mod:`mqr_discover.sindy`: its public names, loaded lazily."""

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
