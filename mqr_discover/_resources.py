"""Bounds from the machine: sizes a user asks for are checked against memory before any work."""

from __future__ import annotations

import os

from reference_model import InputError

#: Fraction of the physical memory one run may plan to use.
MEMORY_FRACTION = 0.5


def physical_memory_bytes() -> int:
    """Physical memory of this machine [bytes] (8 GiB where the system does not say)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 8 << 30


def check_memory(count: float, bytes_each: float, *, what: str, option: str) -> None:
    """Refuse ``count`` items of ``bytes_each`` bytes when they exceed :data:`MEMORY_FRACTION`
    of the physical memory.

    Parameters
    ----------
    count : float
        How many items the option asks for (a float, so that huge values do not overflow).
    bytes_each : float
        Memory one item takes [bytes] (an estimate, on the generous side).
    what : str
        What the items are (``"rollers in the search set"``).
    option : str
        The option or setting that sets ``count``, named in the message.

    Raises
    ------
    InputError
        Naming the option, the memory needed and the largest count that fits.
    """
    budget = MEMORY_FRACTION * physical_memory_bytes()
    need = float(count) * float(bytes_each)
    if need > budget:
        most = int(budget // bytes_each)
        raise InputError(
            f"{option}: {float(count):.3g} {what} need about {need / 2**30:.3g} GiB, more than "
            f"{MEMORY_FRACTION:.0%} of this machine's {physical_memory_bytes() / 2**30:.3g} GiB; "
            f"at most {most:,}"
        )


def usable_workers(requested: int | None, n_tasks: int) -> int:
    """Workers worth starting: at most the tasks and the cores (``requested`` default: cores)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cores = max(1, cores or 1)
    wanted = cores if requested is None else requested
    return max(1, min(wanted, n_tasks, cores))
