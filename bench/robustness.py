"""How fast SIGTERM stops a command: the time from the signal to the process's exit, with its
staging directory removed, while ``generate`` is simulating and writing its Parquet files.

    python bench/robustness.py              # 5 runs, median (about 1 min)
    python bench/robustness.py --repeats 9

Each run starts a large campaign (the paper's design, 200,000 rollers per block, 5 s), waits
until its hidden staging directory holds ``rollers.parquet`` (the writing has begun), sends
SIGTERM, and measures until the process has exited. It checks that the exit code is 143, that
the one line printed says the partial output was removed, and that nothing is left behind.
Nothing is written outside temporary directories.
"""

from __future__ import annotations

import argparse
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

EXE = Path(sys.executable).with_name("mqr-discover")
LARGE = ["--preset", "paper", "--n-per-frequency", "200000", "--duration", "5", "--quiet"]


def _staging_has_begun(parent: Path, proc: subprocess.Popen[str]) -> None:
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if any((p / "rollers.parquet").exists() for p in parent.glob(".*.partial")):
            return
        if proc.poll() is not None:
            raise RuntimeError(f"the run ended before writing: {proc.communicate()}")
        time.sleep(0.01)
    raise RuntimeError("no staging directory appeared within 300 s")


def one_run() -> float:
    """Seconds from SIGTERM to the exit of a ``generate`` that is writing its output."""
    with tempfile.TemporaryDirectory() as tmp:
        parent = Path(tmp)
        proc = subprocess.Popen(
            [str(EXE), "generate", *LARGE, "--out", str(parent / "d")],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        _staging_has_begun(parent, proc)
        start = time.perf_counter()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=60)
        elapsed = time.perf_counter() - start
        err = proc.stderr.read() if proc.stderr else ""
        if proc.returncode != 128 + signal.SIGTERM or "partial output removed" not in err:
            raise RuntimeError(f"exit {proc.returncode}: {err!r}")
        left = list(parent.iterdir())
        if left:
            raise RuntimeError(f"left behind: {left}")
        return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    times = [one_run() for _ in range(args.repeats)]
    print(
        f"SIGTERM to exit, staging removed: median {statistics.median(times):.3f} s over "
        f"{len(times)} runs (min {min(times):.3f}, max {max(times):.3f})"
    )


if __name__ == "__main__":
    main()
