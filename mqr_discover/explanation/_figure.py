"""The collapse figure: anomalous rate per (field, frequency) block against ‖m0‖ and Π_ω."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..features import mobility_symbol
from ._collapse import CollapseCurves

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from ._report import ExplainData

_MARKERS = "osD^v<>ph*"


def _draw(ax: Axes, curves: CollapseCurves, min_n: int, names: tuple[str, ...]) -> None:
    import matplotlib as mpl

    rate = curves.rate
    low, high = curves.interval(0.68)
    centres = np.sqrt(curves.edges[:-1] * curves.edges[1:])
    freqs = np.unique(curves.blocks["frequency_hz"].to_numpy())
    cmap = mpl.colormaps["viridis"]
    combos = list(
        dict.fromkeys(zip(curves.blocks["dataset"], curves.blocks["field_mT"], strict=True))
    )
    for i, row in curves.blocks.iterrows():
        ok = curves.n[i] >= min_n
        if not ok.any():
            continue
        colour = cmap(np.searchsorted(freqs, row["frequency_hz"]) / max(len(freqs) - 1, 1))
        marker = _MARKERS[combos.index((row["dataset"], row["field_mT"])) % len(_MARKERS)]
        r = 100 * rate[i, ok]
        ax.errorbar(
            # the Wilson interval holds the rate; clipping removes round-off below zero
            centres[ok],
            r,
            yerr=np.clip([r - 100 * low[i, ok], 100 * high[i, ok] - r], 0, None),
            color=colour,
            marker=marker,
            ms=3,
            lw=0.6,
            elinewidth=0.5,
            alpha=0.7,
        )
    ax.set_xscale("log")
    ax.set_ylabel("anomalous rate [%] (68 % Wilson interval)")
    for k, (d, b0) in enumerate(combos):
        ax.plot(
            [], [], _MARKERS[k % len(_MARKERS)], color="grey", label=f"{names[int(d)]}, {b0:g} mT"
        )
    ax.legend(fontsize=7, loc="upper left")


def plot_collapse(result: ExplainData, path: Path) -> None:
    """Write the two-panel collapse figure to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c, s, t = result.collapse, result.settings, result.threshold
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.8), sharey=True, constrained_layout=True)
    _draw(left, c.moment, s.min_block_n, result.dataset_names)
    left.set_xlabel("moment magnitude |m0| [pA m²]")
    left.set_title(
        f"against |m0|: dispersion {c.spread_moment.dispersion:.1f} (dof {c.spread_moment.dof})"
    )
    _draw(right, c.pi_omega, s.min_block_n, result.dataset_names)
    right.set_xlabel(f"Π_ω = ω / ({mobility_symbol(result.pi_omega_mobility)} |m0| B0)")
    right.set_title(f"against Π_ω: dispersion {c.spread.dispersion:.1f} (dof {c.spread.dof})")
    right.axvspan(t.low, t.high, color="red", alpha=0.15)
    right.axvline(t.value, color="red", lw=1, label=f"Π_ω* = {t.value:.3g}")
    right.legend(fontsize=7, loc="upper left")
    freqs = np.unique(c.pi_omega.blocks["frequency_hz"].to_numpy())
    norm = matplotlib.colors.Normalize(freqs.min(), freqs.max())
    fig.colorbar(
        matplotlib.cm.ScalarMappable(norm=norm, cmap="viridis"), ax=right, label="frequency [Hz]"
    )
    fig.savefig(path, dpi=120)
    plt.close(fig)
