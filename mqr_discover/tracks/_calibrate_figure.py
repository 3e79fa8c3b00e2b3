"""``calibration.png`` of ``calibrate --tracks``: each ratio's profile with its points and
interval, the rounds (ratios and particles used), and the particles' χ²/dof against the noise."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ._calibrate_result import TracksCalibrationResult


def plot_calibration(result: TracksCalibrationResult, path: str | os.PathLike[str]) -> None:
    """Draw the calibration to ``path`` (PNG): one panel per ratio's profile, the rounds, and
    the per-particle χ²/dof (informing particles and those left out)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(17.0, 3.9))
    for ax, r in zip(axes[:2], result.ratios, strict=True):
        v, d = np.array(r.profile_values), np.array(r.profile_delta_chi2)
        ax.plot(v, d, "o-", ms=4, color="tab:blue", label="profile (each point re-fitted)")
        ax.axhline(result.threshold, color="k", lw=0.8, ls="--", label="threshold")
        ax.axvspan(r.low, r.high, color="tab:blue", alpha=0.12, label="reported interval")
        if np.isfinite(r.bootstrap_low):
            ax.axvline(r.bootstrap_low, color="tab:orange", lw=0.8, label="bootstrap")
            ax.axvline(r.bootstrap_high, color="tab:orange", lw=0.8)
        ax.axvline(
            r.robust_low,
            color="tab:purple",
            lw=0.8,
            ls=":",
            label=f"robust ({r.effective_particles:.2g} effective particles)",
        )
        ax.axvline(r.robust_high, color="tab:purple", lw=0.8, ls=":")
        ax.axvline(r.value, color="tab:red", lw=1)
        ax.set_xlabel(r.name)
        ax.set_ylabel("Δχ²")
        ax.set_title(f"{r.name} = {r.value:.4g} [{r.low:.4g}, {r.high:.4g}]", fontsize=9)
        ax.set_ylim(bottom=min(0.0, float(np.min(d)) if d.size else 0.0))
        ax.legend(fontsize=7)
    ax = axes[2]
    k = np.arange(1, len(result.rounds) + 1)
    for idx, (name, colour) in enumerate(
        (("mu_perp/mu_r", "tab:blue"), ("mu_t/mu_r", "tab:green"))
    ):
        ax.plot(k, [rd.ratios[idx] for rd in result.rounds], "o-", color=colour, label=name)
    ax.set_yscale("log")
    ax.set_xlabel("round")
    ax.set_ylabel("ratio")
    twin = ax.twinx()
    twin.plot(
        k,
        [rd.n_informing for rd in result.rounds],
        "s--",
        color="0.4",
        ms=3,
        label="particles informing",
    )
    twin.set_ylabel("particles informing")
    ax.legend(fontsize=7, loc="upper left")
    twin.legend(fontsize=7, loc="lower right")
    ax.set_title("rounds: ratios and particles used", fontsize=9)
    ax = axes[3]
    chi = np.array([p.chi2_per_dof for p in result.particles], dtype=np.float64)
    informs = np.array([p.informs for p in result.particles], dtype=bool)
    finite = np.isfinite(chi) & (chi > 0)
    if finite.any():
        bins = np.logspace(np.log10(chi[finite].min()), np.log10(chi[finite].max() * 1.01), 30)
        ax.hist(chi[finite & informs], bins=bins, color="tab:blue", label="informing")
        ax.hist(chi[finite & ~informs], bins=bins, color="tab:red", alpha=0.7, label="left out")
        ax.set_xscale("log")
    ax.axvline(1.0, color="k", lw=0.8, ls="--", label="χ²/dof = 1 (residuals = noise)")
    ax.set_xlabel("particle χ²/dof at the calibrated ratios")
    ax.set_ylabel("particles")
    ax.set_title(f"final fit: χ²/dof {result.chi2_per_dof:.3g}", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
