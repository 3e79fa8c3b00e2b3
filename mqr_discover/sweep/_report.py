"""Text of a sweep run: pure functions of its numbers."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path


def run_lines(
    *,
    n_points: int,
    n_computed: int,
    n_skipped: int,
    n_rollers_computed: int,
    compute_time_s: float,
    executor: str,
    n_anomalous: int,
    n_rollers: int,
    path: Path,
    figure: Path | None,
    rejected: Sequence[tuple[int, str]] = (),
) -> list[str]:
    """What ``mqr-discover sweep`` prints at the end of a run.

    >>> run_lines(n_points=3, n_computed=1, n_skipped=2, n_rollers_computed=10,
    ...           compute_time_s=0.5, executor="serial", n_anomalous=1, n_rollers=30,
    ...           path=Path("s"), figure=None)[0]
    '1 points simulated, 2 skipped (already done); 10 rollers in 0.50 s (20 rollers/s, serial)'
    """
    line = f"{n_computed} points simulated, {n_skipped} skipped (already done)"
    if n_computed:
        rate = n_rollers_computed / compute_time_s if compute_time_s > 0 else 0.0
        line += (
            f"; {n_rollers_computed} rollers in {compute_time_s:.2f} s "
            f"({rate:,.0f} rollers/s, {executor})"
        )
    lines = [line]
    if rejected:
        shown = ", ".join(str(pid) for pid, _ in rejected[:10])
        more = ", ..." if len(rejected) > 10 else ""
        lines.append(
            f"{len(rejected)} partition(s) failed their check and were recomputed "
            f"(points {shown}{more})"
        )
    overall = 100 * n_anomalous / n_rollers if n_rollers else float("nan")
    lines.append(
        f"anomalous overall {overall:.2f} % over {n_points} points -> {path}"
        + (f" (figure: {figure})" if figure else "")
    )
    return lines


def stop_note(notes: Sequence[str] | None) -> str:
    """What a run that stopped early kept: the note :func:`~mqr_discover.sweep.run_sweep`
    attached to the exception, or a generic line."""
    return notes[-1] if notes else "finished points are kept; run the same command to resume"
