"""Peak memory of ``generate``: it must not grow with the size of one (field, frequency) block.

    python bench/memory.py                                  # 10^7 rollers in one block
    python bench/memory.py --frequencies 1,1.5 --n 1000000  # other shapes
    python bench/memory.py --repeats 3

Runs ``mqr-discover generate --frequencies F --n-per-frequency N --duration 0.01 --quiet`` in a
fresh subprocess (the shared Numba cache is warm after the first run) and prints its peak
resident memory (``ru_maxrss`` of the waited-for child, via ``resource.getrusage``) and wall
time; with repeats, each run is its own subprocess and the median is printed.
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_once(frequencies: str, n: int, duration: float) -> tuple[float, float]:
    """(peak RSS [MB], wall [s]) of one generate run in a child process."""
    code = (
        "import resource, sys\n"
        "from mqr_discover.cli import main\n"
        "try:\n"
        "    main(sys.argv[1:])\n"
        "finally:\n"
        "    print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with tempfile.TemporaryDirectory() as tmp:
        args = [
            sys.executable,
            "-c",
            code,
            "generate",
            "--frequencies",
            frequencies,
            "--n-per-frequency",
            str(n),
            "--duration",
            str(duration),
            "--quiet",
            "--out",
            str(Path(tmp) / "data"),
        ]
        start = time.perf_counter()
        done = subprocess.run(args, env=env, capture_output=True, text=True, check=False)
        wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"generate failed ({done.returncode}): {done.stderr.strip()}")
    peak_kb = int(done.stderr.strip().splitlines()[-1])  # ru_maxrss is in KiB on Linux
    return peak_kb / 1024.0, wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--frequencies", default="1")
    parser.add_argument("--n", type=int, default=10_000_000, help="rollers per frequency")
    parser.add_argument("--duration", type=float, default=0.01)
    parser.add_argument("--repeats", type=int, default=1)
    args = parser.parse_args()
    peaks, walls = [], []
    for _ in range(args.repeats):
        peak, wall = run_once(args.frequencies, args.n, args.duration)
        peaks.append(peak)
        walls.append(wall)
        print(f"  run: peak RSS {peak:.0f} MB, wall {wall:.1f} s", flush=True)
    n_freq = len(args.frequencies.split(","))
    print(
        f"generate --frequencies {args.frequencies} --n-per-frequency {args.n} --duration "
        f"{args.duration:g}: {n_freq * args.n} rollers, median peak RSS "
        f"{statistics.median(peaks):.0f} MB, median wall {statistics.median(walls):.1f} s "
        f"over {args.repeats} run(s)"
    )
    children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
    print(f"largest child peak RSS (RUSAGE_CHILDREN): {children:.0f} MB")


if __name__ == "__main__":
    main()
