"""Wall time of ``predict-anomaly`` training and evaluation on the paper campaign (100,000 rollers).

Usage::

    .venv/bin/python bench/anomaly_train_time.py [--data DIR] [--repeats N]

Without ``--data`` the paper campaign (``generate --preset paper``, seed 0) is simulated into a
temporary directory first. Prints, for each repeat and as the median over the repeats, the
training + evaluation time (fit, metrics, permutation importance and partial dependence from
``metrics.json["timing_s"]``), the time with Fig. 4 and the paper comparison written, and the
held-out metrics (the same in every repeat: the seed is fixed).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from mqr_discover import PRESETS, generate, train_anomaly_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--data", type=Path, help="dataset directory (default: simulate the paper preset)"
    )
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    walls, totals = [], []
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data
        if data is None:
            data = Path(tmp) / "paper"
            generate(data, PRESETS["paper"], seed=0, progress=False)
        for k in range(args.repeats):
            t0 = time.perf_counter()
            fit = train_anomaly_model(data, seed=0)
            fit.save(Path(tmp) / f"out{k}")
            totals.append(time.perf_counter() - t0)
            walls.append(fit.wall_time_s)
            timing = ", ".join(f"{n} {v:.1f} s" for n, v in fit.metrics["timing_s"].items())
            print(
                f"repeat {k}: train+evaluate {walls[-1]:.1f} s ({timing}); "
                f"with figures and comparison {totals[-1]:.1f} s"
            )
    m = fit.metrics
    pi = m["permutation_importance"]
    print(
        f"cores {os.cpu_count()}  rollers {m['dataset']['n_rollers']}  median of {args.repeats}: "
        f"train+evaluate {statistics.median(walls):.1f} s, with figures and comparison "
        f"{statistics.median(totals):.1f} s\n"
        f"  ROC AUC {m['roc_auc']:.4f}  AP {m['average_precision']:.4f}  "
        f"balanced accuracy {m['balanced_accuracy']:.4f}  threshold {m['threshold']['value']:.4f}\n"
        f"  PD peak {m['partial_dependence']['frequency_hz']['argmax']:g} Hz  "
        "importance share: "
        + ", ".join(f"{n} {v['relative_to_largest']:.3f}" for n, v in pi.items())
    )


if __name__ == "__main__":
    main()
