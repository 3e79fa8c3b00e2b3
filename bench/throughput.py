"""Kernel throughput (roller-steps per second), paper-campaign wall time and peak memory.

    python bench/throughput.py            # all of it (≈ 1 min)
    python bench/throughput.py --no-campaign

Numbers go to stdout; nothing is written.
"""

from __future__ import annotations

import argparse
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from reference_model import CampaignDesign, SimulationSettings, default_threads, simulate


def throughput(scheme: str, n: int, duration_s: float, threads: int) -> float:
    initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=n).sample(0)
    settings = SimulationSettings(scheme=scheme, duration_s=duration_s)  # type: ignore[arg-type]
    simulate(initial.take(slice(0, 16)), settings=settings)  # compile or load the cache
    start = time.perf_counter()
    simulate(initial, settings=settings, n_threads=threads)
    wall = time.perf_counter() - start
    steps = round(duration_s / settings.dt)
    return n * steps / wall


def campaign(repeats: int) -> None:
    exe = Path(sys.executable).with_name("mqr-discover")
    for i in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            subprocess.run(
                [str(exe), "generate", "--preset", "paper", "--quiet", "--out", f"{tmp}/paper"],
                check=True,
                stdout=subprocess.DEVNULL,
            )
            wall = time.perf_counter() - start
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
        print(
            f"paper campaign run {i + 1}: {wall:.2f} s wall (process start and files included), "
            f"peak RSS so far {peak:.0f} MB"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--no-campaign", action="store_true")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    cores = default_threads()
    print(f"cores: {cores}")
    for scheme, n, duration in (("rk4", 20_000, 10.0), ("paper", 400, 2.0)):
        for threads in sorted({1, cores}):
            rate = throughput(scheme, n, duration, threads)
            print(f"{scheme:6s} threads={threads}: {rate / 1e6:8.1f} M roller-steps/s")
    if not args.no_campaign:
        campaign(args.repeats)


if __name__ == "__main__":
    main()
