"""The outcome of :func:`~mqr_discover.law.fit_moment_law`: the law selected, its coefficients,
the mobility ratios, every candidate law's χ², and how each particle is fitted."""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .._io import atomic_directory, package_version, utc_now, write_json
from ..tracks._result import read_files
from ._settings import MomentLawSettings
from ._terms import FORMULAS, TERMS, UNITS

SINDY_FILE = "sindy.json"
EQUATIONS_FILE = "equations.txt"
FIGURE_FILE = "law.png"

ASSUMPTIONS = (
    "in-plane velocity v = v0 u + g m_z (B_x, B_y), g = a mu_t, and du/dt = c_spin (m x B)_z z x u "
    "(the paper's); rolling without slip ties the rolling coefficient to g: c_roll = mu_r/(a mu_t)",
    "scale symmetry: (m0, mu_r, mu_perp, mu_t) -> (m0/k, k mu_r, k mu_perp, k mu_t) leaves every "
    "track unchanged, so positions fix ratios only; mu_r is held at the tracks' value and the "
    "coefficients of spin and alignment (per pA m2) and the moments follow that convention",
    "phase symmetry: (m, B) -> (-m, -B) (field phase + 180 deg) leaves every term but precession "
    "unchanged and flips precession's sign: with a fitted phase its sign is not identified",
)


@dataclass(frozen=True)
class TermEstimate:
    """One candidate term.

    Attributes
    ----------
    name : str
    selected : bool
    coefficient : float — in the selected law, or, for a term left out, in the law with it
        added (units: ``UNITS`` of the terms)
    low, high : float or None — 95 % interval (Wald, noise scale included)
    z : float or None — coefficient over its standard error
    lr_p : float or None — p-value of the likelihood ratio of the law with and without it
        (None for rolling, always in the law)
    loo_p : float or None — the largest such p-value with one particle left out (its share
        of the χ² difference removed): a term one particle alone calls for has it large
    """

    name: str
    selected: bool
    coefficient: float
    low: float | None
    high: float | None
    z: float | None
    lr_p: float | None
    loo_p: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return {
            "coefficient": self.coefficient,
            "interval": [self.low, self.high],
            "z": self.z,
            "lr_p": self.lr_p,
            "loo_p": self.loo_p,
            "selected": self.selected,
            "formula": FORMULAS[self.name],
            "unit": UNITS[self.name],
        }


@dataclass(frozen=True, eq=False)
class MomentLawResult:
    """The moment law found from positions.

    Attributes
    ----------
    selected : tuple of str — the terms of the law selected (rolling first)
    terms : dict — name -> TermEstimate, every candidate
    chi2_per_dof : dict — "selected" and each one-term change ("+term", "-term") -> law, χ²,
        dof, χ²/dof
    ratios : dict — "mu_perp/mu_r", "mu_t/mu_r" -> value and 95 % interval
    particles : list of dict — each particle's fit (χ², residuals, χ²/dof, state, whether it
        informs the law and why not)
    phases : list of dict — each recording's field phase (given, or fitted and corrected)
    tests : list of Test — every likelihood-ratio test of the selection, in order
    paper : dict — the paper's coefficients at the tracks' mobilities (rolling, spin)
    mu_r : float — μ_r held [1/(s pA m² mT)]
    radius_um : float — a [µm]
    sources : list of str — the tracks directories
    settings : MomentLawSettings
    warnings : list of str
    wall_time_s : float
    command : str or None
    figure_tracks : list of dict — recorded and refitted positions of a few particles
    """

    selected: tuple[str, ...]
    terms: dict[str, TermEstimate]
    chi2_per_dof: dict[str, dict[str, Any]]
    ratios: dict[str, dict[str, Any]]
    particles: list[dict[str, Any]]
    phases: list[dict[str, Any]]
    tests: list[Any]
    paper: dict[str, float]
    mu_r: float
    radius_um: float
    sources: list[str]
    settings: MomentLawSettings
    warnings: list[str]
    wall_time_s: float
    command: str | None = None
    figure_tracks: list[dict[str, Any]] = field(default_factory=list)

    @property
    def n_informing(self) -> int:
        return sum(1 for p in self.particles if p["informs"])

    def equation(self) -> str:
        """The law selected, one line."""
        parts = [f"{self.terms[t].coefficient:+.5g} {FORMULAS[t]}" for t in self.selected]
        return "dm/dt = " + " ".join(parts)

    def summary(self) -> str:
        """The lines the command line prints."""
        sel = self.chi2_per_dof["selected"]
        lines = [
            f"moment law from {len(self.particles)} tracked particle(s) in {len(self.sources)} "
            f"recording(s) ({self.n_informing} inform it): selected {{{', '.join(self.selected)}}}"
            f", chi2/dof {sel['chi2_per_dof']:.4g}",
            f"  {self.equation()}",
        ]
        for name in TERMS:
            t = self.terms[name]
            iv = "" if t.low is None else f" [{t.low:.4g}, {t.high:.4g}]"
            z = "" if t.z is None else f", z {t.z:.3g}"
            p = "" if t.lr_p is None else f", LR p {t.lr_p:.3g}"
            mark = "*" if t.selected else " "
            lines.append(f"  {mark} {name:<10} {t.coefficient:+.4g}{iv} {UNITS[name]}{z}{p}")
        for key, r in self.ratios.items():
            lo, hi = r["interval"]
            iv = "" if lo is None else f" (95 % interval {lo:.4g} - {hi:.4g})"
            lines.append(f"  {key} = {r['value']:.4g}{iv}")
        lines.append(
            f"  selection: level {self.settings.level:g} over {len(self.settings.candidates)} "
            f"candidates ({self.settings.correction}); mu_r held at its tracks value (ratios only)"
        )
        lines.extend(f"warning: {w}" for w in self.warnings)
        lines.append(f"wall time {self.wall_time_s:.1f} s")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """The content of ``sindy.json``."""
        return {
            "kind": "mqr-discover fit-sindy --tracks",
            "version": package_version(),
            "created_utc": utc_now(),
            "moment_law": {
                "selected": list(self.selected),
                "equation": self.equation(),
                "terms": {name: self.terms[name].to_dict() for name in TERMS},
                "chi2_per_dof": self.chi2_per_dof,
                "ratios": self.ratios,
                "particles": self.particles,
                "phases": self.phases,
                "tests": [dataclasses.asdict(t) for t in self.tests],
                "paper": self.paper,
                "units": "um, s, pAm2 (1e-12 A m2), mT; mu_r held at "
                f"{self.mu_r:.6g} 1/(s pAm2 mT), radius {self.radius_um:.6g} um",
                "assumptions": list(ASSUMPTIONS),
            },
            "tracks": self.sources,
            "settings": dataclasses.asdict(self.settings),
            "warnings": self.warnings,
            "wall_time_s": self.wall_time_s,
            "command": self.command,
        }

    def equations_text(self) -> str:
        """The law found beside the paper's, term by term."""
        lines = [
            "moment law dm/dt = sum of coefficient x term (units um, s, pAm2, mT; mu_r held at "
            f"{self.mu_r:.6g} 1/(s pAm2 mT))",
            "",
            f"{'term':<12}{'formula':<20}{'found':>14}  {'95 % interval':<26}{'paper':>12}",
        ]
        for name in TERMS:
            t = self.terms[name]
            found = f"{t.coefficient:+.5g}" if t.selected else "0"
            iv = "" if t.low is None else f"[{t.low:+.4g}, {t.high:+.4g}]"
            paper = self.paper.get(name, 0.0)
            lines.append(f"{name:<12}{FORMULAS[name]:<20}{found:>14}  {iv:<26}{paper:>+12.5g}")
        lines += ["", f"found: {self.equation()}"]
        paper_law = " ".join(f"{self.paper[t]:+.5g} {FORMULAS[t]}" for t in ("rolling", "spin"))
        lines += [f"paper: dm/dt = {paper_law}  (at the mobilities the tracks were analysed with)"]
        lines += ["", "assumed:"] + [f"  - {a}" for a in ASSUMPTIONS]
        return "\n".join(lines) + "\n"

    def save(self, out: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write ``sindy.json``, ``equations.txt`` and ``law.png`` into the directory ``out``
        (atomically; never over one of the tracks directories it read). Returns ``out``."""
        from ._figure import plot_law

        with atomic_directory(out, force=force, input_paths=read_files(self.sources)) as staging:
            write_json(staging / SINDY_FILE, self.to_dict())
            (staging / EQUATIONS_FILE).write_text(self.equations_text())
            plot_law(self, staging / FIGURE_FILE)
        return Path(out)
