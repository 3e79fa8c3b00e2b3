"""The pre-aligned moment: anomalous fraction and elevation at E-on against the pre-alignment
time, for the default and the calibrated mobilities, with the Discussion's verdict.

    python bench/prealign.py [--n-per-frequency 1000] [--out runs/prealign]

Writes ``prealign.json`` (the verdict entries, with their curves), ``prealign.md`` and
``prealign.png`` into ``--out``, and prints the Markdown.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from mqr_discover._inputs import read_parameters
from mqr_discover._io import write_json
from mqr_discover.modes._prealign import plot_prealign, prealign_curve, prealign_verdict
from reference_model import CampaignDesign, RollerParameters

ROOT = Path(__file__).resolve().parents[1]
TIMES_S = (0.0, 0.1, 0.25, 0.5, 1.0, 2.0, 5.0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n-per-frequency", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/prealign"))
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    design = CampaignDesign(n_per_frequency=args.n_per_frequency)
    models = {
        "default": RollerParameters(),
        "calibrated": read_parameters(ROOT / "data" / "calibrated_parameters.json"),
    }
    entries, lines = [], []
    for name, params in models.items():
        curve = prealign_curve(TIMES_S, design, params, seed=args.seed)
        entries.append(prealign_verdict(curve, model=name))
        plot_prealign(curve, args.out / f"prealign_{name}.png")
        lines += [
            f"### {name} model ({design.n_rollers:,} rollers, paper frequencies)",
            "",
            "| T [s] | anomalous [%] (95 % CI) | mean abs. elevation at E-on [deg] | "
            "in-plane (< 10°) [%] |",
            "|---|---|---|---|",
        ]
        for _, r in curve.iterrows():
            lines.append(
                f"| {r['prealign_s']:g} | {r['anomalous_pct']:.2f} "
                f"({r['anomalous_low_pct']:.2f}–{r['anomalous_high_pct']:.2f}) | "
                f"{r['mean_abs_elevation_on_deg']:.1f} | {r['in_plane_pct']:.1f} |"
            )
        lines += ["", f"Verdict: **{entries[-1]['status']}**: {entries[-1]['reason']}", ""]
    write_json(args.out / "prealign.json", entries)
    text = "\n".join(lines)
    (args.out / "prealign.md").write_text(text + "\n", encoding="utf-8")
    print(text)


if __name__ == "__main__":
    main()
