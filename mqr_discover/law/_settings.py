"""Settings of the moment-law fit: which candidates are tried and how one is selected."""

from __future__ import annotations

from dataclasses import dataclass

from reference_model import InputError

from ..tracks._settings import check_count, check_range
from ._terms import TERMS

#: The terms tested for selection (rolling is the velocity law's own and always kept).
CANDIDATES = ("spin", "alignment", "precession", "z-spin")
CORRECTIONS = ("holm", "bonferroni")


@dataclass(frozen=True)
class MomentLawSettings:
    """How the moment law is fitted and selected.

    Attributes
    ----------
    level : float
        Family-wise level α of the selection: a term absent from the truth enters (or stays)
        with probability <= α per fit, over all candidates together (default 0.05).
    correction : {"holm", "bonferroni"}
        How α is shared among the candidates: Holm's step-down (the k-th term added is tested
        at α/(m − k + 1)) or Bonferroni (every test at α/m), m = ``len(candidates)``.
    candidates : tuple of str
        Terms tested, from ``spin, alignment, precession, z-spin``; rolling is always in the law
        (rolling without slip ties it to the velocity law's drift).
    window_fraction : float
        Fraction of each particle's fitting window (the ``tracks --infer`` window) fitted.
    n_windows : int
        Continuation windows of every law's fit, doubling up to ``window_fraction`` (short
        windows have wide basins).
    max_iterations : int
        Levenberg–Marquardt iterations of one law's fit at most.
    outlier_p : float
        A particle whose χ² under the selected law, over the median χ²/dof of the particles
        (at least 1), is improbable under its noise (χ² of its degrees of freedom beyond the
        1 − ``outlier_p``/P quantile, Bonferroni over the P particles) is fitted again from
        random starts; still so, it is left out and the selection repeated (a wrong basin,
        a broken track or another motion). Not when more than half the particles are: then
        the law is in question, not they (default 1e-3).
    n_starts : int
        Random starts of a particle fitted again (a wrong basin under the selected law).
    seed : int
        Seeds those starts.
    max_seconds : float
        Time budget [s]; past it the selection stops where it is and says so.
    converge_start : bool
        Start the paper's law from where ``calibrate --tracks``' rounds converge (its ratio
        search, rounds and phase corrections, over half the fitting window) rather than from
        the mobilities and states the tracks were analysed with.
    """

    level: float = 0.05
    correction: str = "holm"
    candidates: tuple[str, ...] = CANDIDATES
    window_fraction: float = 1.0
    n_windows: int = 3
    max_iterations: int = 100
    outlier_p: float = 1e-3
    n_starts: int = 64
    seed: int = 0
    max_seconds: float = 3600.0
    converge_start: bool = True

    def __post_init__(self) -> None:
        check_range(self.level, 1e-6, 0.5, "level", "level", "")
        if self.correction not in CORRECTIONS:
            raise InputError(
                f"correction must be one of {', '.join(CORRECTIONS)}, got {self.correction!r}"
            )
        unknown = [c for c in self.candidates if c not in CANDIDATES]
        if unknown or len(set(self.candidates)) != len(self.candidates) or not self.candidates:
            raise InputError(
                f"candidates must be distinct names from {', '.join(CANDIDATES)} (rolling is "
                f"always in the law), got {self.candidates!r}"
            )
        check_range(self.window_fraction, 0.05, 1.0, "window_fraction", "window_fraction", "")
        check_count(self.n_windows, 1, 6, "n_windows", "n_windows")
        check_count(self.max_iterations, 1, 10_000, "max_iterations", "max_iterations")
        check_range(self.outlier_p, 1e-12, 0.5, "outlier_p", "outlier_p", "")
        check_count(self.n_starts, 1, 100_000, "n_starts", "n_starts")
        check_count(self.seed, 0, 2**63 - 1, "seed", "seed")
        check_range(self.max_seconds, 1e-3, 1e7, "max_seconds", "max_seconds", "s")

    @property
    def order(self) -> tuple[str, ...]:
        """The candidates in the order of ``TERMS`` (:mod:`~mqr_discover.law`)."""
        return tuple(t for t in TERMS if t in self.candidates)

    def threshold(self, rank: int) -> float:
        """The level the ``rank``-th test (0-based) of a step is held to."""
        m = len(self.candidates)
        if self.correction == "bonferroni":
            return self.level / m
        return self.level / max(m - rank, 1)
