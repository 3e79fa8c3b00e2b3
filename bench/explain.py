"""The measurements behind ``mqr-discover explain``: which mobility belongs in Π_ω, the paper
campaign explained and transferred to 6 and 16 mT, and gradient boosting's threads.

Usage::

    .venv/bin/python bench/explain.py [--work DIR] [--repeats N]

Simulates into ``--work`` (default: a temporary directory; an existing dataset there is
reused): the paper campaign (``--preset paper``, seed 0), fresh campaigns at 6 mT (seed 11) and
16 mT (seed 12) with 5,000 rollers per frequency, and five campaigns at 6, 11.2 and 16 mT
(1,500 rollers per frequency and field, seeds 21–25) with the mobilities equal, μ_r doubled,
μ_⊥ doubled, μ_t doubled and μ_⊥ halved. Prints the collapse of those five campaigns with each
candidate mobility in Π_ω (for three grids), runs ``explain`` on paper + 6 mT + 16 mT (wall time,
peak memory, the report's numbers) and times gradient boosting with one and two OpenMP threads.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import tempfile
import time
from pathlib import Path

from mqr_discover._dataset import load_dataset
from mqr_discover.cli import main as cli
from mqr_discover.explanation import explain
from mqr_discover.explanation._groups import choose_mobility

MOBILITY_CAMPAIGNS = (
    ("mob-equal", 21, ()),
    ("mob-roll2", 22, ("--mobility-roll", "1e14")),
    ("mob-slide2", 23, ("--mobility-slide", "1e14")),
    ("mob-translate2", 24, ("--mobility-translate", "1e14")),
    ("mob-slide05", 25, ("--mobility-slide", "2.5e13")),
)


def _generate(out: Path, *args: str) -> Path:
    if not (out / "rollers.parquet").is_file():
        cli(["generate", "--quiet", "--keep-trajectories", "0", *args, "--out", str(out)])
    return out


def _mobility(work: Path) -> None:
    paths = [
        _generate(
            work / name,
            "--field-mT",
            "6,11.2,16",
            "--n-per-frequency",
            "1500",
            "--seed",
            str(seed),
            *extra,
        )
        for name, seed, extra in MOBILITY_CAMPAIGNS
    ]
    datasets = [load_dataset(p) for p in paths]
    for grid in ((8, 6, 2), (10, 8, 2), (12, 10, 3)):
        choice = choose_mobility(datasets, grid)
        cells = ", ".join(
            f"{c} {s.dispersion:.2f}"
            for c, s in zip(choice.candidates, choice.spreads, strict=True)
        )
        print(f"grid {grid}: dispersion between campaigns: {cells}")
        print(
            f"  best {choice.best}; with Π_v = v0/(a ω) instead: {choice.plain_pi_v.dispersion:.2f}"
        )


def _boosting_threads(work: Path, repeats: int) -> None:
    from sklearn.ensemble import HistGradientBoostingClassifier
    from threadpoolctl import threadpool_limits

    from mqr_discover.features import features_from_rollers

    r = load_dataset(work / "paper").rollers
    r = r[r["label"] != "straight"].iloc[:80_000]
    X, y = features_from_rollers(r), (r["label"] == "anomalous").to_numpy()
    for threads in (1, 2):
        times = []
        for _ in range(repeats):
            with threadpool_limits(threads, user_api="openmp"):
                t0 = time.perf_counter()
                HistGradientBoostingClassifier(random_state=0).fit(X, y)
                times.append(time.perf_counter() - t0)
        print(
            f"gradient boosting, {len(y)} rows, {threads} OpenMP thread(s): "
            f"median {statistics.median(times):.2f} s over {repeats}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, help="directory for the campaigns and the report")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        _mobility(work)
        paper = _generate(work / "paper", "--preset", "paper", "--seed", "0")
        f6 = _generate(work / "f6", "--field-mT", "6", "--n-per-frequency", "5000", "--seed", "11")
        f16 = _generate(
            work / "f16", "--field-mT", "16", "--n-per-frequency", "5000", "--seed", "12"
        )
        t0 = time.perf_counter()
        result = explain([paper, f6, f16], seed=0)
        wall = time.perf_counter() - t0
        result.save(work / "explain-paper", force=True)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        print(result.summary())
        s = result.scores
        print(
            s.pivot_table(
                index="evaluation",
                columns="model",
                values=["roc_auc", "average_precision"],
                sort=False,
            )
            .round(4)
            .to_string()
        )
        print(f"rule:\n{result.rule.formula()}")
        print(
            f"explain wall time {wall:.1f} s, peak memory {peak:.0f} MB (fit times: "
            + ", ".join(
                f"{m} {t:.1f} s" for m, t in s.groupby("model", sort=False)["fit_s"].first().items()
            )
            + f"); report {work / 'explain-paper' / 'explain.md'}"
        )
        _boosting_threads(work, args.repeats)


if __name__ == "__main__":
    main()
