"""Label robustness: how often a roller's label flips under a 1e-9 relative perturbation.

    python bench/label_robustness.py                        # paper campaign, 2 perturbations
    python bench/label_robustness.py --n-per-frequency 2000 --repeats 4 --png robustness.png

Prints, per frequency, the anomalous fraction, the fraction of rollers whose label flips in
at least one perturbed copy, and the spread of the anomalous fraction over the copies: the
digits of a per-frequency rate beyond that spread are not the model's.
"""

from __future__ import annotations

import argparse

import numpy as np
import pandas as pd

from reference_model import CampaignDesign, Label, label_flip_rate, simulate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n-per-frequency", type=int, default=10_000)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--relative", type=float, default=1e-9)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--png", help="also draw the table as a figure")
    args = parser.parse_args()
    initial = CampaignDesign(n_per_frequency=args.n_per_frequency).sample(args.seed)
    labels, flip = label_flip_rate(initial, relative=args.relative, repeats=args.repeats)
    copies = [
        simulate(initial.perturbed(args.relative, 1000 + k)).label == Label.ANOMALOUS
        for k in range(args.repeats)
    ]
    f = initial.frequency_hz
    table = pd.DataFrame(
        {
            "anomalous_pct": 100 * pd.Series(labels == Label.ANOMALOUS).groupby(f).mean(),
            "flipping_pct": 100 * pd.Series(flip > 0).groupby(f).mean(),
            "copies_min_pct": 100 * np.min([pd.Series(c).groupby(f).mean() for c in copies], 0),
            "copies_max_pct": 100 * np.max([pd.Series(c).groupby(f).mean() for c in copies], 0),
        }
    )
    table.index.name = "frequency_hz"
    print(
        f"perturbation {args.relative:g} relative, {args.repeats} copies, "
        f"{args.n_per_frequency} rollers per frequency"
    )
    print(table.round(3).to_string())
    print(f"overall: {100 * (flip > 0).mean():.2f} % of rollers flip in at least one copy")
    if args.png:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6, 3.5))
        x = np.arange(len(table))
        ax.bar(x, table["anomalous_pct"], color="tab:red", alpha=0.6, label="anomalous %")
        ax.errorbar(
            x,
            table["anomalous_pct"],
            yerr=[
                table["anomalous_pct"] - table["copies_min_pct"],
                table["copies_max_pct"] - table["anomalous_pct"],
            ],
            fmt="none",
            color="k",
            capsize=3,
            label="range over perturbed copies",
        )
        ax.plot(x, table["flipping_pct"], "o-", color="tab:blue", label="rollers that flip %")
        ax.set_xticks(x, [f"{v:g}" for v in table.index])
        ax.set_xlabel("field frequency f [Hz]")
        ax.set_ylabel("% of rollers")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(args.png, dpi=130)


if __name__ == "__main__":
    main()
