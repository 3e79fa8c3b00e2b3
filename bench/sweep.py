"""Sweep throughput, a hand-started Dask cluster, and SIGKILL + resume, on the 10 x 10 grid
(frequency 0.2-2.75 Hz x field 2-20 mT).

    python bench/sweep.py throughput [--rollers-per-point N] [--duration S] [--repeats R]
        2 local workers vs 1 (interleaved repeats, medians), and a plain `generate` of the
        same rollers; checks that all three give the same per-roller rows.
    python bench/sweep.py scaling [--rollers-per-point N] [--repeats R]
        1 vs 2 hand-started workers, each in its own session (see hand_cluster).
    python bench/sweep.py cluster [--rollers-per-point N]
        starts `dask scheduler --host 127.0.0.1` and two `dask worker` processes (loopback
        only), runs `mqr-discover sweep --scheduler`, and compares summary.parquet with a
        local-cluster run and the per-roller rows with a serial run.
    python bench/sweep.py kill [--rollers-per-point N] [--after K]
        SIGKILLs a sweep (CLI process and its workers) once K points are written, checks that
        no partial file counts as finished, reruns it and compares with an uninterrupted run.
    python bench/sweep.py plan [--repeats R]
        time and memory to build and check grids of 5,000 to 100,000 points (medians): the
        bound MAX_POINTS and the claim that planning is linear.
    python bench/sweep.py overhead [--rollers-per-point N] [--repeats R]
        what the checksum ledger costs per point (SHA-256 of the partition, the ledger line
        flushed to disk) beside the point's simulation and its Parquet encoding (medians).
    python bench/sweep.py memory [--repeats R]
        peak memory per roller of one point (simulated, encoded and hashed in one piece, as a
        worker does): the bound MAX_ROLLERS_PER_POINT.

Everything is written to a temporary directory and removed; numbers go to stdout.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pandas as pd

from mqr_discover.campaign import PRESETS, generate
from mqr_discover.sweep import (
    MAX_POINTS,
    MAX_ROLLERS_PER_POINT,
    SweepGrid,
    SweepSettings,
    grid_from_mapping,
    read_sweep_rollers,
    run_sweep,
)
from mqr_discover.sweep._store import LEDGER

CLI = [sys.executable, "-c", "from mqr_discover.cli import main; main()"]


def the_grid(rollers_per_point: int, duration_s: float) -> SweepGrid:
    return grid_from_mapping(
        {
            "rollers_per_point": rollers_per_point,
            "seed": 0,
            "duration_s": duration_s,
            "axes": {
                "frequency_hz": {"start": 0.2, "stop": 2.75, "num": 10},
                "field_mT": {"start": 2.0, "stop": 20.0, "num": 10},
            },
        }
    )


def write_toml(grid: SweepGrid, path: Path) -> Path:
    d = grid.to_dict()
    lines = [
        f"{k} = {str(d[k]).lower() if isinstance(d[k], bool) else d[k]}"
        for k in ("rollers_per_point", "seed", "duration_s")
    ]
    lines.append("[axes]")
    lines += [f"{name} = {values}" for name, values in d["axes"].items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def plain_generate(grid: SweepGrid, out: Path) -> float:
    """Wall time [s] of `generate` (all cores, one process) of the sweep's rollers."""
    preset = PRESETS["paper"].with_overrides(
        frequencies_hz=tuple(grid.values_of("frequency_hz")),  # type: ignore[arg-type]
        fields_mT=tuple(grid.values_of("field_mT")),  # type: ignore[arg-type]
        n_per_frequency=grid.rollers_per_point,
        duration_s=grid.duration_s,
        keep_per_frequency=0,
    )
    start = time.perf_counter()
    generate(out, preset, seed=grid.seed)
    return time.perf_counter() - start


def same_rows(sweep_dir: Path, generate_dir: Path) -> bool:
    rows = read_sweep_rollers(sweep_dir).drop(columns="point_id")
    rows = rows.sort_values("roller_id", ignore_index=True)
    return rows.equals(pd.read_parquet(generate_dir / "rollers.parquet"))


def one_run(grid: SweepGrid, out: Path, workers: int) -> dict[str, float]:
    """A sweep on a fresh local cluster as `sweep --workers N` starts it, with the CPU time
    its worker processes used (to tell a slow run from a run whose cores were taken)."""
    import logging

    from distributed import Client, LocalCluster

    start = time.perf_counter()
    with (
        LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as client,
    ):
        startup = time.perf_counter() - start
        measured = measured_sweep(client, grid, out, workers)
    return {**measured, "wall": time.perf_counter() - start, "startup": startup}


def measured_sweep(client: Any, grid: SweepGrid, out: Path, workers: int) -> dict[str, float]:
    """Run the sweep on ``client``; rollers/s, compute time, the CPU share the worker
    processes got, and the fraction of the time they were running a task ("busy")."""
    from distributed import get_task_stream

    cpu0 = sum(client.run(time.process_time).values())
    with get_task_stream(client) as stream:
        res = run_sweep(grid, out, SweepSettings(figure=False), client=client)
    cpu = sum(client.run(time.process_time).values()) - cpu0
    busy = sum(
        ss["stop"] - ss["start"]
        for task in stream.data
        for ss in task["startstops"]
        if ss["action"] == "compute" and str(task["key"]).startswith("mqr-sweep-point")
    )
    return {
        "rate": res.rollers_per_s,
        "compute": res.compute_time_s,
        "share": cpu / (workers * res.compute_time_s),
        "busy": busy / (workers * res.compute_time_s),
        "per_cpu_s": res.n_rollers_computed / cpu,
    }


def throughput(args: argparse.Namespace) -> None:
    grid = the_grid(args.rollers_per_point, args.duration)
    print(
        f"grid: {grid.n_points} points x {grid.rollers_per_point} rollers, "
        f"{grid.duration_s:g} s each = {grid.n_rollers:,} rollers"
    )
    runs: dict[int, list[dict[str, float]]] = {1: [], 2: []}
    gen: list[float] = []
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for n in (1, 2) if r % 2 == 0 else (2, 1):
                runs[n].append(one_run(grid, Path(tmp) / f"w{n}-{r}", n))
                m = runs[n][-1]
                print(
                    f"repeat {r + 1}, {n} worker(s): {m['rate']:,.0f} rollers/s, compute "
                    f"{m['compute']:.1f} s, wall {m['wall']:.1f} s (cluster start "
                    f"{m['startup']:.1f} s), workers busy {100 * m['busy']:.0f} % of the time, "
                    f"got {100 * m['share']:.0f} % of a core each, {m['per_cpu_s']:,.0f} "
                    f"rollers per worker CPU-second"
                )
            gen.append(plain_generate(grid, Path(tmp) / f"gen-{r}"))
            print(f"repeat {r + 1}, generate (one process, all cores): wall {gen[-1]:.1f} s")
        last = args.repeats - 1
        equal_workers = pd.read_parquet(Path(tmp) / f"w1-{last}" / "summary.parquet").equals(
            pd.read_parquet(Path(tmp) / f"w2-{last}" / "summary.parquet")
        )
        equal_generate = same_rows(Path(tmp) / f"w2-{last}", Path(tmp) / f"gen-{last}")

    def med(n: int, key: str) -> float:
        return statistics.median(m[key] for m in runs[n])

    ratios = [b["rate"] / a["rate"] for a, b in zip(runs[1], runs[2], strict=True)]
    print(
        f"median rollers/s: 1 worker {med(1, 'rate'):,.0f}, 2 workers {med(2, 'rate'):,.0f}; "
        f"speed-up of the medians {med(2, 'rate') / med(1, 'rate'):.2f}x, median of the "
        f"per-repeat ratios {statistics.median(ratios):.2f}x"
    )
    print(
        f"median CPU share of a core per worker: 1 worker {100 * med(1, 'share'):.0f} %, "
        f"2 workers {100 * med(2, 'share'):.0f} %; busy: {100 * med(1, 'busy'):.0f} %, "
        f"{100 * med(2, 'busy'):.0f} %; rollers per worker CPU-second: {med(1, 'per_cpu_s'):,.0f}, "
        f"{med(2, 'per_cpu_s'):,.0f}"
    )
    print(
        f"median wall time: sweep 1 worker {med(1, 'wall'):.1f} s, sweep 2 workers "
        f"{med(2, 'wall'):.1f} s, generate {statistics.median(gen):.1f} s"
    )
    print(
        f"summary 1 worker == 2 workers: {equal_workers}; "
        f"sweep rows == generate rows: {equal_generate}"
    )


@contextmanager
def hand_cluster(tmp: Path, workers: int, own_sessions: bool = False) -> Iterator[str]:
    """`dask scheduler --host 127.0.0.1` and ``workers`` x `dask worker --nthreads 1`, as one
    would start them by hand (loopback only); yields the scheduler address.

    ``own_sessions`` starts each worker in its own session: on a Linux desktop or shared host
    with autogroup scheduling, CPU time is shared fairly between sessions, so workers in one
    session share one session's CPU; in their own sessions they compete like separate machines.
    """
    import json

    sched_file = tmp / f"scheduler-{workers}.json"
    sched_file.unlink(missing_ok=True)
    procs = [
        subprocess.Popen(
            [
                "dask",
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(sched_file),
            ],
            stderr=subprocess.DEVNULL,
        )
    ]
    try:
        while not sched_file.exists():
            time.sleep(0.1)
        time.sleep(0.3)
        address = json.loads(sched_file.read_text())["address"]
        for _ in range(workers):
            procs.append(
                subprocess.Popen(
                    [
                        "dask",
                        "worker",
                        address,
                        "--nthreads",
                        "1",
                        "--host",
                        "127.0.0.1",
                        "--no-dashboard",
                    ],
                    stderr=subprocess.DEVNULL,
                    start_new_session=own_sessions,
                )
            )
        from distributed import Client

        with Client(address) as client:
            client.wait_for_workers(workers, timeout=120)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            p.wait(timeout=60)


def cluster(args: argparse.Namespace) -> None:
    grid = the_grid(args.rollers_per_point, args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        toml = write_toml(grid, Path(tmp) / "grid.toml")
        with hand_cluster(Path(tmp), 2) as address:
            start = time.perf_counter()
            subprocess.run(
                [
                    *CLI,
                    "sweep",
                    "--grid",
                    str(toml),
                    "--out",
                    f"{tmp}/remote",
                    "--scheduler",
                    address,
                    "--quiet",
                ],
                check=True,
            )
            print(
                f"`mqr-discover sweep --scheduler {address}`, 2 hand-started workers: "
                f"{time.perf_counter() - start:.1f} s"
            )
        run_sweep(grid, Path(tmp) / "local", SweepSettings(workers=2, figure=False))
        run_sweep(grid, Path(tmp) / "serial", SweepSettings(serial=True, figure=False))
        remote, local, serial = (Path(tmp) / n for n in ("remote", "local", "serial"))
        print(
            "summary.parquet hand-started cluster == local cluster:",
            pd.read_parquet(remote / "summary.parquet").equals(
                pd.read_parquet(local / "summary.parquet")
            ),
        )
        print(
            "per-roller rows hand-started cluster == serial run:",
            read_sweep_rollers(remote).equals(read_sweep_rollers(serial)),
        )


def scaling(args: argparse.Namespace) -> None:
    """1 vs 2 hand-started workers, each in its own session (see :func:`hand_cluster`)."""
    from distributed import Client

    grid = the_grid(args.rollers_per_point, args.duration)
    print(
        f"grid: {grid.n_points} points x {grid.rollers_per_point} rollers, "
        f"{grid.duration_s:g} s each; workers in their own sessions"
    )
    rates: dict[int, list[float]] = {1: [], 2: []}
    per_cpu: dict[int, list[float]] = {1: [], 2: []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for n in (1, 2) if r % 2 == 0 else (2, 1):
                with hand_cluster(Path(tmp), n, own_sessions=True) as address, Client(address) as c:
                    m = measured_sweep(c, grid, Path(tmp) / f"s{n}-{r}", n)
                rates[n].append(m["rate"])
                per_cpu[n].append(m["per_cpu_s"])
                print(
                    f"repeat {r + 1}, {n} worker(s): {m['rate']:,.0f} rollers/s, busy "
                    f"{100 * m['busy']:.0f} %, {100 * m['share']:.0f} % of a core each, "
                    f"{m['per_cpu_s']:,.0f} rollers per worker CPU-second"
                )
    ratios = [b / a for a, b in zip(rates[1], rates[2], strict=True)]
    print(
        f"median rollers/s: 1 worker {statistics.median(rates[1]):,.0f}, 2 workers "
        f"{statistics.median(rates[2]):,.0f}; median per-repeat speed-up "
        f"{statistics.median(ratios):.2f}x"
    )
    print(
        f"median rollers per worker CPU-second: 1 worker {statistics.median(per_cpu[1]):,.0f}, "
        f"2 workers {statistics.median(per_cpu[2]):,.0f}"
    )


def kill(args: argparse.Namespace) -> None:
    grid = the_grid(args.rollers_per_point, args.duration)
    with tempfile.TemporaryDirectory() as tmp:
        toml = write_toml(grid, Path(tmp) / "grid.toml")
        out = Path(tmp) / "killed"
        cmd = [*CLI, "sweep", "--grid", str(toml), "--out", str(out), "--workers", "2", "--quiet"]
        proc = subprocess.Popen(cmd, start_new_session=True, stderr=subprocess.DEVNULL)
        points = out / "points"
        while not points.exists() or len(list(points.glob("point-*.parquet"))) < args.after:
            time.sleep(0.05)
        deadline = time.monotonic() + 30  # then wait for a write in progress, if one shows up
        while not list(points.glob(".*.partial")) and time.monotonic() < deadline:
            time.sleep(0.001)
        os.killpg(proc.pid, signal.SIGKILL)  # the CLI and its worker processes, at once
        proc.wait()
        written = len(list(points.glob("point-*.parquet")))
        temps = len(list(points.glob(".*.partial")))
        done = (out / LEDGER).read_bytes().count(b"\n")
        print(
            f"SIGKILL after {written} partitions ({temps} temporary files left); "
            f"finished points found on restart: {done}; summary written: "
            f"{(out / 'summary.parquet').exists()}"
        )
        rerun = subprocess.run(cmd, capture_output=True, text=True, check=True)
        print("rerun:", rerun.stdout.splitlines()[0])
        run_sweep(grid, Path(tmp) / "whole", SweepSettings(workers=2, figure=False))
        print(
            "summary killed+rerun == uninterrupted:",
            pd.read_parquet(out / "summary.parquet").equals(
                pd.read_parquet(Path(tmp) / "whole" / "summary.parquet")
            ),
        )
        print(
            "per-roller rows killed+rerun == uninterrupted:",
            read_sweep_rollers(out).equals(read_sweep_rollers(Path(tmp) / "whole")),
        )


def _peak_rss_mb(code: str) -> float:
    """Peak resident memory [MB] of a fresh Python process running ``code``."""
    wrapper = f"{code}\nimport resource; print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
    out = subprocess.run(
        [sys.executable, "-c", wrapper], capture_output=True, text=True, check=True
    )
    return int(out.stdout.split()[-1]) / 1024


def plan(args: argparse.Namespace) -> None:
    """Build, validate and step-check grids of growing size (one frequency axis, so that each
    point has its own field value: the worst case for the step check)."""
    from mqr_discover.sweep._points import check_steps

    base = _peak_rss_mb("import mqr_discover.sweep._points")
    print(f"MAX_POINTS = {MAX_POINTS:,}")
    for n in (5_000, 10_000, 20_000, MAX_POINTS):
        spec = {
            "rollers_per_point": 10,
            "axes": {
                "frequency_hz": {"start": 0.1, "stop": 3.0, "num": 10},
                "field_mT": {"start": 1.0, "stop": 20.0, "num": n // 10},
            },
        }
        times, check = [], []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            grid = grid_from_mapping(spec)
            points = grid.points()
            times.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            check_steps(grid, points)
            check.append(time.perf_counter() - t0)
        peak = _peak_rss_mb(
            "from mqr_discover.sweep import grid_from_mapping\n"
            f"from mqr_discover.sweep._points import check_steps\ng = grid_from_mapping({spec!r})\n"
            "p = g.points(); check_steps(g, p)"
        )
        t, c = statistics.median(times), statistics.median(check)
        print(
            f"{n:>7,} points: build + points() {t:.3f} s ({1e6 * t / n:.1f} us/point), step "
            f"check {c:.3f} s ({1e6 * c / n:.1f} us/point), peak memory +{peak - base:.0f} MB "
            f"({1024 * (peak - base) / n:.2f} kB/point)"
        )


def overhead(args: argparse.Namespace) -> None:
    """Per point: simulation, Parquet encoding, SHA-256, partition write, ledger line."""
    import hashlib
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    from mqr_discover._io import append_line, replace_file
    from mqr_discover.sweep import simulate_point
    from mqr_discover.sweep._execute import warm_up

    grid = grid_from_mapping(
        {
            "rollers_per_point": args.rollers_per_point,
            "seed": 0,
            "duration_s": args.duration,
            "axes": {"frequency_hz": [1.5]},
        }
    )
    point = grid.points()[0]
    warm_up(grid.scheme)
    parts: dict[str, list[float]] = {
        k: [] for k in ("simulate", "encode", "sha256", "write", "ledger")
    }
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            t = [time.perf_counter()]
            frame = simulate_point(grid, point)
            t.append(time.perf_counter())
            buffer = io.BytesIO()
            pq.write_table(pa.Table.from_pandas(frame, preserve_index=False), buffer)
            data = buffer.getvalue()
            t.append(time.perf_counter())
            line = hashlib.sha256(data).hexdigest()
            t.append(time.perf_counter())
            replace_file(Path(tmp) / f"p{r}.parquet", data)
            t.append(time.perf_counter())
            append_line(Path(tmp) / "ledger.jsonl", line)
            t.append(time.perf_counter())
            for key, a, b in zip(parts, t, t[1:], strict=False):
                parts[key].append(b - a)
    med = {k: statistics.median(v) for k, v in parts.items()}
    print(
        f"one point of {grid.rollers_per_point:,} rollers, {grid.duration_s:g} s, one thread, "
        f"medians of {args.repeats}:"
    )
    for key, value in med.items():
        print(
            f"  {key:<8} {1e3 * value:8.2f} ms ({100 * value / med['simulate']:.2f} % of the "
            f"simulation)"
        )
    added = med["sha256"] + med["ledger"]
    print(
        f"the checksum ledger adds {1e3 * added:.2f} ms per point, "
        f"{100 * added / sum(med.values()):.2f} % of the point's time"
    )


def memory(args: argparse.Namespace) -> None:
    """Peak memory of one point of N rollers, as a worker simulates, encodes and hashes it."""
    print(f"MAX_ROLLERS_PER_POINT = {MAX_ROLLERS_PER_POINT:,}")
    code = (
        "from mqr_discover.sweep import grid_from_mapping\n"
        "from mqr_discover.sweep._execute import compute_point\n"
        "g = grid_from_mapping({{'rollers_per_point': {n}, 'duration_s': 0.02, "
        "'axes': {{'frequency_hz': [1.0]}}}})\n"
        "{run}"
    )
    base = statistics.median(
        _peak_rss_mb(code.format(n=1, run="compute_point(g, g.points()[0], None)"))
        for _ in range(args.repeats)
    )
    for n in (300_000, 1_000_000, 3_000_000):
        peak = statistics.median(
            _peak_rss_mb(code.format(n=n, run="compute_point(g, g.points()[0], None)"))
            for _ in range(args.repeats)
        )
        print(
            f"{n:>9,} rollers: peak +{peak - base:,.0f} MiB = "
            f"{1e6 * (peak - base) / n * 1.048576:,.0f} bytes per roller"
        )
    from mqr_discover.sweep._execute import compute_point

    grid = grid_from_mapping({"rollers_per_point": 100_000, "axes": {"frequency_hz": [1.0]}})
    record, data = compute_point(grid, grid.points()[0], None)
    print(f"partition file: {len(data) / record.rows:.0f} bytes per roller (100,000 rollers, 10 s)")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawTextHelpFormatter
    )
    parser.add_argument(
        "what",
        choices=("throughput", "scaling", "cluster", "kill", "plan", "overhead", "memory"),
    )
    parser.add_argument("--rollers-per-point", type=int, default=10_000)
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time [s]")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--after", type=int, default=30, help="kill: partitions before SIGKILL")
    args = parser.parse_args()
    commands = {
        "throughput": throughput,
        "scaling": scaling,
        "cluster": cluster,
        "kill": kill,
        "plan": plan,
        "overhead": overhead,
        "memory": memory,
    }
    commands[args.what](args)


if __name__ == "__main__":
    main()
