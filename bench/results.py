"""Regenerate the measured blocks of ``docs/results.md`` from the benchmarks that measure them.

    python bench/results.py                 # every block (what ``make bench`` runs)
    python bench/results.py throughput      # only the named blocks
    python bench/results.py --list          # the blocks and their commands

A measured block in ``docs/results.md`` lies between ``<!-- measured: NAME -->`` and
``<!-- end measured -->``. Its content is written here and nowhere else: one line that stamps
the command, the commit (with ``+ local changes`` when the checkout differs from it), the date
and the machine, then the benchmark's standard output, verbatim. The prose around the blocks
explains them and quotes no number of its own. A benchmark that fails leaves its block as it
was and makes this script exit non-zero.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results.md"


#: Each measured block of the page, and the benchmark's arguments (after ``python``).
BLOCKS = {
    "throughput": ("bench/throughput.py",),
    "startup": ("bench/startup.py",),
    "memory": ("bench/memory.py",),
    "calibration": ("bench/calibration.py",),
}

_BLOCK = re.compile(
    r"(<!-- measured: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- end measured -->)", re.S
)


def blocks_in(text: str) -> list[str]:
    """The names of the measured blocks of a page, in order."""
    return [m.group("name") for m in _BLOCK.finditer(text)]


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", *args], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.strip()


def stamp(command: str, wall_s: float, load: float) -> str:
    """The line that says what measured a block, at which commit, when and where (``load``:
    the one-minute load average when it started, as the machine may be shared)."""
    commit = _git("rev-parse", "--short", "HEAD")
    # The page itself is what this script changes: only other changes make the commit wrong.
    if _git(
        "status", "--porcelain", "--untracked-files=no", "--", ".", f":!{PAGE.relative_to(ROOT)}"
    ):
        commit += " + local changes"
    memory_gib = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    machine = (
        f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores, "
        f"{memory_gib:.0f} GiB, Python {platform.python_version()}"
    )
    today = datetime.date.today().isoformat()
    return (
        f"`{command}` at commit `{commit}`, {today}, {machine}, load average {load:.1f} "
        f"at the start; it ran for {wall_s:.0f} s:\n"
    )


def measure(name: str) -> str:
    """Run a block's benchmark and return the block's new content."""
    args = BLOCKS[name]
    load = os.getloadavg()[0]
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, *args], cwd=ROOT, capture_output=True, text=True, check=False
    )
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{name}: exit code {done.returncode}\n{done.stderr[-2000:]}")
    command = " ".join(["python", *args])
    return f"{stamp(command, wall, load)}\n```text\n{done.stdout.rstrip()}\n```\n"


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with the content of block ``name`` replaced by ``body``."""

    def sub(m: re.Match[str]) -> str:
        if m.group("name") != name:
            return m.group(0)
        return m.group(1) + body + m.group(4)

    return _BLOCK.sub(sub, text)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("names", nargs="*", help="blocks to measure (default: every one)")
    parser.add_argument("--list", action="store_true", help="list the blocks and stop")
    opts = parser.parse_args()
    text = PAGE.read_text(encoding="utf-8")
    present = blocks_in(text)
    if opts.list:
        for name, args in BLOCKS.items():
            where = "in the page" if name in present else "NOT in the page"
            print(f"{name:<12} {where:<16} python {' '.join(args)}")
        return 0
    unknown = sorted(set(opts.names) - set(BLOCKS))
    if unknown:
        parser.error(f"unknown block(s): {', '.join(unknown)}; --list shows them")
    names = opts.names or list(BLOCKS)
    failed = 0
    for name in names:
        if name not in present:
            print(f"{name}: no block in {PAGE.relative_to(ROOT)}; skipped", file=sys.stderr)
            failed += 1
            continue
        print(f"measuring {name} ...", file=sys.stderr, flush=True)
        try:
            body = measure(name)
        except RuntimeError as exc:
            print(exc, file=sys.stderr)
            failed += 1
            continue
        text = replace_block(PAGE.read_text(encoding="utf-8"), name, body)
        PAGE.write_text(text, encoding="utf-8")  # after each block: a later failure keeps it
        print(f"{name}: written to {PAGE.relative_to(ROOT)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
