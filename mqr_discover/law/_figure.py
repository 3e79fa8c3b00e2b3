"""``law.png``: recorded and refitted tracks, and the χ²/dof of every candidate law."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ._result import MomentLawResult


def plot_law(result: MomentLawResult, path: str | os.PathLike[str]) -> None:
    """Draw a few particles' recorded positions with the selected law's refit beside the
    χ²/dof of the selected law and of each one-term change, to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11.0, 4.4))
    for k, tr in enumerate(result.figure_tracks):
        data, model = np.asarray(tr["data"]), np.asarray(tr["model"])
        color = f"C{k}"
        ax.plot(data[:, 0], data[:, 1], ".", ms=2, color=color, alpha=0.6)
        ax.plot(model[:, 0], model[:, 1], "-", lw=0.9, color=color, label=str(tr["label"]))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [µm]")
    ax.set_ylabel("y [µm]")
    ax.set_title("recorded (dots) and refitted (lines)")
    if result.figure_tracks:
        ax.legend(fontsize=7, loc="best")
    names = list(result.chi2_per_dof)
    values = [result.chi2_per_dof[n]["chi2_per_dof"] for n in names]
    colors = ["tab:green" if n == "selected" else "tab:gray" for n in names]
    labels = ["{" + ", ".join(result.chi2_per_dof[n]["law"]) + "}" for n in names]
    bx.barh(range(len(names)), values, color=colors)
    bx.set_yticks(range(len(names)), labels, fontsize=7)
    bx.axvline(1.0, color="k", lw=0.8, ls="--")
    bx.set_xscale("log")
    bx.set_xlabel("chi2/dof")
    bx.set_title(f"candidate laws (selected: green; level {result.settings.level:g})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
