"""Calibration against the paper's statistics: wall time, and the result on fresh rollers.

    python bench/calibrate.py                                   # calibrate, then check
    python bench/calibrate.py --calibration DIR/calibration.json  # check an existing result
    python bench/calibrate.py --write-parameters data/calibrated_parameters.json

1. Runs ``calibrate --target paper`` with the default settings (unless ``--calibration``),
   printing its wall time and peak memory (median over ``--repeats``).
2. Simulates the paper's campaign (10 frequencies x ``--n-per-frequency``) on fresh seeds with
   the calibrated parameters and with the package defaults, and prints per frequency the
   anomalous percentage, the overall one, the peak, the straight fraction and the elevation fold
   (anomalous rate for |elevation of m0| > 45 deg over <= 45 deg), beside the paper's numbers.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import resource
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from mqr_discover.calibration import CalibrationSettings, calibrate, load_calibration, read_target
from reference_model import CampaignDesign, Label, RollerParameters, simulate

PAPER_OVERALL_PCT, OVERALL_TOLERANCE_PCT = 3.22, 0.30
PAPER_PEAK_HZ, PEAK_BAND_PCT = 1.5, (8.5, 11.5)


def campaign_row(params: RollerParameters, seed: int, n: int) -> pd.Series:
    """Anomalous % per frequency, overall, peak, straight % and elevation fold of one campaign."""
    initial = CampaignDesign(n_per_frequency=n).sample(seed)
    label = simulate(initial, params).label
    anomalous = label == Label.ANOMALOUS
    row = 100.0 * pd.Series(anomalous).groupby(initial.frequency_hz).mean()
    m = initial.m0_Am2
    high = np.abs(m[:, 2]) / np.linalg.norm(m, axis=1) > np.sin(np.radians(45.0))
    row["overall"] = 100.0 * anomalous.mean()
    row["peak_hz"] = float(row.iloc[:-1].idxmax())
    row["straight"] = 100.0 * (label == Label.STRAIGHT).mean()
    row["el_fold"] = anomalous[high].mean() / anomalous[~high].mean()
    return row


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument("--calibration", type=Path, help="existing calibration.json to check")
    parser.add_argument("--repeats", type=int, default=1, help="calibration runs (median wall)")
    parser.add_argument("--seeds", default="7,8", help="fresh campaign seeds")
    parser.add_argument("--n-per-frequency", type=int, default=10_000)
    parser.add_argument("--write-parameters", type=Path, help="write the calibrated parameters")
    args = parser.parse_args()

    path = args.calibration
    if path is None:
        walls = []
        for _ in range(args.repeats):
            out = Path(tempfile.mkdtemp()) / "calibration"
            start = time.perf_counter()
            calibrate(read_target("paper"), CalibrationSettings(), out=out)
            walls.append(time.perf_counter() - start)
        peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        cpu = resource.getrusage(resource.RUSAGE_SELF)
        print(
            f"calibrate --target paper: median wall {statistics.median(walls):.1f} s over "
            f"{len(walls)} run(s); CPU {cpu.ru_utime + cpu.ru_stime:.1f} s; peak RSS {peak_mb:.0f} MB"
        )
        path = out / "calibration.json"
    record = load_calibration(path)
    print(
        f"calibrated: mu_r {record.parameters.mu_r:.4g}, mu_perp {record.parameters.mu_perp:.4g}, "
        f"mu_t {record.parameters.mu_t:.4g} 1/(N m s); undetermined: {', '.join(record.undetermined) or 'none'}"
    )
    rows = {}
    for seed in (int(s) for s in args.seeds.split(",")):
        for name, params in (("calibrated", record.parameters), ("default", RollerParameters())):
            rows[f"{name} seed {seed}"] = campaign_row(params, seed, args.n_per_frequency)
    table = pd.DataFrame(rows).T
    pd.set_option("display.width", 220)
    print(f"anomalous % per frequency [Hz], {args.n_per_frequency} fresh rollers each")
    print(table.round(2).to_string())
    for label, row in table.iterrows():
        overall_ok = abs(row["overall"] - PAPER_OVERALL_PCT) <= OVERALL_TOLERANCE_PCT
        peak_ok = (
            row["peak_hz"] == PAPER_PEAK_HZ
            and PEAK_BAND_PCT[0] <= row[PAPER_PEAK_HZ] <= PEAK_BAND_PCT[1]
        )
        print(
            f"{label}: overall {row['overall']:.2f} % ({'within' if overall_ok else 'outside'} "
            f"{PAPER_OVERALL_PCT} ± {OVERALL_TOLERANCE_PCT}); peak at {row['peak_hz']:g} Hz with "
            f"{row[row['peak_hz']]:.2f} % ({'meets' if peak_ok else 'misses'} 1.5 Hz, "
            f"{PEAK_BAND_PCT[0]}-{PEAK_BAND_PCT[1]} %)"
        )
    if args.write_parameters is not None:
        payload = {
            "parameters": dataclasses.asdict(record.parameters),
            "source": "mqr-discover calibrate --target paper (bench/calibrate.py --write-parameters)",
            "fresh_check": {
                k: {str(c): round(float(v), 4) for c, v in r.items()} for k, r in rows.items()
            },
            "undetermined": list(record.undetermined),
        }
        args.write_parameters.write_text(json.dumps(payload, indent=2) + "\n")
        print(f"-> {args.write_parameters}")


if __name__ == "__main__":
    main()
