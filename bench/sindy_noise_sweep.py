"""Noise sweep of ``fit-sindy`` (the library function behind ``--noise-sweep``), with wall time.

.venv/bin/python bench/sindy_noise_sweep.py                  # generates --preset sindy data
.venv/bin/python bench/sindy_noise_sweep.py --data data/sindy --formulation strong
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from mqr_discover import PRESETS, SindySettings, fit_sindy, generate


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=Path, help="dataset (default: generate --preset sindy)")
    ap.add_argument("--levels", default="0,0.01,0.02,0.05,0.1", help="noise fractions")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--optimizer", default="stlsq", choices=["stlsq", "sr3", "ensemble"])
    ap.add_argument("--formulation", default="weak", choices=["strong", "weak"])
    ap.add_argument("--library", default="symmetric", choices=["symmetric", "monomial"])
    args = ap.parse_args()
    settings = SindySettings(
        optimizer=args.optimizer, formulation=args.formulation, library=args.library
    )
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if data is None:
            data = Path(tmp) / "sindy"
            generate(data, PRESETS["sindy"], seed=0)
        start = time.perf_counter()
        report = fit_sindy(
            data,
            noise_sweep=[float(v) for v in args.levels.split(",")],
            seed=args.seed,
            settings=settings,
        )
        wall = time.perf_counter() - start
    assert report.noise_sweep is not None
    print(
        f"optimizer {args.optimizer}, formulation {args.formulation}, library {args.library}, "
        f"seed {args.seed}"
    )
    print(report.noise_sweep.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    n = len(report.noise_sweep) + 1
    print(f"wall time {wall:.1f} s for {n} fits with rollouts ({wall / n:.1f} s per fit)")


if __name__ == "__main__":
    main()
