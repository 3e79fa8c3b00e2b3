"""Type stub of :mod:`mqr_discover.law`: its public names, loaded lazily."""

from ._result import MomentLawResult, TermEstimate
from ._run import fit_moment_law
from ._settings import CANDIDATES, MomentLawSettings
from ._terms import FORMULAS, TERMS, UNITS, law_positions, term_vectors

__all__ = [
    "CANDIDATES",
    "FORMULAS",
    "TERMS",
    "UNITS",
    "MomentLawResult",
    "MomentLawSettings",
    "TermEstimate",
    "fit_moment_law",
    "law_positions",
    "term_vectors",
]
