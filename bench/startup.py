"""Fixed costs: how long the command line takes to start, and what a paper campaign spends
besides simulating.

    python bench/startup.py               # 7 runs of each, medians (≈ 1 min)
    python bench/startup.py --repeats 11

Prints, as medians over the runs:

- ``mqr-discover --help`` against ``python -c "import numpy"`` (the ratio is the start-up cost
  of the command line beyond NumPy's own);
- ``generate --preset paper`` as a whole process, its simulation (the manifest's
  ``wall_time_s``: the kernels, including the kept trajectories) and the rest — process start,
  imports, kernel load, Parquet, figure — with that rest as a fraction of the simulation;
- the parts of that rest measured alone: importing what ``generate`` uses, loading the
  compiled kernels, writing ``rollers.parquet`` and drawing ``trajectories.png``.

Nothing is written outside temporary directories.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

EXE = Path(sys.executable).with_name("mqr-discover")


def _wall(args: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(args, check=True, capture_output=True)
    return time.perf_counter() - start


def _in_fresh_process(code: str) -> float:
    """Seconds a fresh interpreter reports for ``code`` (which prints one number)."""
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    return float(out.stdout.strip().splitlines()[-1])


IMPORTS = (
    "import time; t = time.perf_counter()\n"
    "import mqr_discover.cli, mqr_discover.campaign._run, mqr_discover._dataset\n"
    "import reference_model._simulate\n"
    "print(time.perf_counter() - t)\n"
)
KERNEL_LOAD = (
    "import time\n"
    "from reference_model import CampaignDesign, SimulationSettings, simulate\n"
    "initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=8).sample(0)\n"
    "t = time.perf_counter(); simulate(initial, settings=SimulationSettings(duration_s=0.01))\n"
    "print(time.perf_counter() - t)\n"
)


def _parquet_and_figure(dataset: Path) -> tuple[float, float]:
    import pandas as pd

    from mqr_discover._dataset import Dataset, load_dataset
    from mqr_discover.campaign._figure import plot_example_trajectories
    from mqr_discover.campaign._run import _examples

    data: Dataset = load_dataset(dataset)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        data.save(Path(tmp) / "copy")
        parquet = time.perf_counter() - start
        assert data.trajectories is not None
        kept = data.rollers[data.rollers["roller_id"].isin(data.trajectories["roller_id"])]
        start = time.perf_counter()
        plot_example_trajectories(data.trajectories, kept, Path(tmp) / "t.png")
        figure = time.perf_counter() - start
    del pd, _examples
    return parquet, figure


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    n = args.repeats

    help_s = [_wall([str(EXE), "--help"]) for _ in range(n)]
    numpy_s = [_wall([sys.executable, "-c", "import numpy"]) for _ in range(n)]
    h, p = statistics.median(help_s), statistics.median(numpy_s)
    print(f"mqr-discover --help           median {h:.3f} s ({min(help_s):.3f}-{max(help_s):.3f})")
    print(f'python -c "import numpy"      median {p:.3f} s ({min(numpy_s):.3f}-{max(numpy_s):.3f})')
    print(f"ratio                         {h / p:.2f}x")

    totals, sims, rests = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(n):
            out = Path(tmp) / f"paper{i}"
            totals.append(
                _wall([str(EXE), "generate", "--preset", "paper", "--quiet", "--out", str(out)])
            )
            sims.append(json.loads((out / "manifest.json").read_text())["wall_time_s"])
            rests.append(totals[-1] - sims[-1])
        parts = [_parquet_and_figure(Path(tmp) / "paper0") for _ in range(n)]
    total, sim, rest = (statistics.median(x) for x in (totals, sims, rests))
    print(f"generate --preset paper       median {total:.2f} s as a process")
    print(f"  simulation (manifest)       median {sim:.2f} s")
    print(
        f"  everything else             median {rest:.2f} s = {100 * rest / sim:.0f} % of the "
        "simulation (median of the per-run differences)"
    )
    imports = statistics.median(_in_fresh_process(IMPORTS) for _ in range(n))
    kernels = statistics.median(_in_fresh_process(KERNEL_LOAD) for _ in range(n))
    parquet = statistics.median(a for a, _ in parts)
    figure = statistics.median(b for _, b in parts)
    print(
        f"  alone: imports {imports:.2f} s, kernel load {kernels:.2f} s, "
        f"Parquet (save of the dataset) {parquet:.2f} s, figure {figure:.2f} s"
    )


if __name__ == "__main__":
    main()
