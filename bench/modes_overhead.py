"""What the trajectory modes cost: ``generate`` with them (this tree) against a revision
without them, side by side.

The revision (default: where this branch left ``main``, ``git merge-base HEAD main``) is exported with ``git archive`` into a temporary directory and
run from there with the same interpreter; the runs alternate (base, this tree, base, ...) so
that a change in the machine's load falls on both. Reported: the median wall time of the whole
command and the median simulation time that the manifest records (``wall_time_s``), and their
ratios. The issue's bar is a ratio of at most 1.15.

    python bench/modes_overhead.py [--preset paper] [--repeats 3] [--base REV] [--threads N]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _export(revision: str, into: Path) -> Path:
    archive = into / "base.tar"
    with archive.open("wb") as out:
        subprocess.run(["git", "-C", str(ROOT), "archive", revision], stdout=out, check=True)
    tree = into / "base"
    tree.mkdir()
    with tarfile.open(archive) as tar:
        tar.extractall(tree, filter="data")
    return tree


def _run(tree: Path, out: Path, preset: str, threads: int | None) -> tuple[float, float]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    command = [
        sys.executable,
        "-c",
        "from mqr_discover.cli import cli; cli()",
        "generate",
        "--preset",
        preset,
        "--quiet",
        "--force",
        "--out",
        str(out),
    ]
    if threads:
        command += ["--threads", str(threads)]
    start = time.perf_counter()
    subprocess.run(command, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    manifest = json.loads((out / "manifest.json").read_text())
    return wall, float(manifest["wall_time_s"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--base", default=None, help="revision without the modes")
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.base is None:
        args.base = subprocess.run(
            ["git", "-C", str(ROOT), "merge-base", "HEAD", "main"],
            check=True,
            capture_output=True,
            text=True,
        ).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        tmpdir = Path(tmp)
        base = _export(args.base, tmpdir)
        trees = {"without modes": base, "with modes": ROOT}
        times: dict[str, list[tuple[float, float]]] = {name: [] for name in trees}
        for tree in trees.values():  # warm-up: Numba compiles and caches the kernels
            _run(tree, tmpdir / "warm", args.preset, args.threads)
        for _ in range(args.repeats):
            for name, tree in trees.items():
                times[name].append(_run(tree, tmpdir / "out", args.preset, args.threads))
    rows = {
        name: (statistics.median(t[0] for t in ts), statistics.median(t[1] for t in ts))
        for name, ts in times.items()
    }
    print(f"preset {args.preset}, {args.repeats} runs each, medians (base: {args.base})")
    print("| | command [s] | simulation [s] |")
    print("|---|---|---|")
    for name, (wall, sim) in rows.items():
        print(f"| {name} | {wall:.2f} | {sim:.2f} |")
    (w0, s0), (w1, s1) = rows["without modes"], rows["with modes"]
    print(f"| ratio | {w1 / w0:.3f} | {s1 / s0:.3f} |")
    print(
        json.dumps(
            {
                "preset": args.preset,
                "repeats": args.repeats,
                "base": args.base,
                "runs": times,
                "command_ratio": w1 / w0,
                "simulation_ratio": s1 / s0,
            }
        )
    )


if __name__ == "__main__":
    main()
