"""How a sweep runs (:class:`SweepSettings`), and the bounds every grid is checked against
before anything is built or simulated."""

from __future__ import annotations

from dataclasses import dataclass

from reference_model import InputError
from reference_model._initial import MAX_CAMPAIGN_ROLLERS

#: Axes a grid may sweep, with their unit and meaning. Points are numbered with the axes in
#: this order (the last varying fastest), whatever their order in the grid file.
AXES: dict[str, str] = {
    "frequency_hz": "field frequency f [Hz]",
    "field_mT": "field magnitude B0 [mT]",
    "mobility": "common value of the three mobilities mu_r = mu_perp = mu_t [1/(N m s)]",
    "mu_r": "rolling mobility [1/(N m s)]",
    "mu_perp": "sliding mobility [1/(N m s)]",
    "mu_t": "tangential mobility [1/(N m s)]",
    "moment_range_Am2": "range [low, high] of the initial moment magnitude |m0| [A m^2]",
    "speed_range_um_s": "range [low, high] of the initial speed v0 [um/s]",
    "dt_s": "time step [s]",
    "prealign_s": "pre-alignment: the field turns alone for this long before E is on [s]",
}

#: Axes whose values are ranges ``[low, high]``; the others are numbers.
RANGE_AXES = ("moment_range_Am2", "speed_range_um_s")


#: Most points in one grid. Each point is a task, a partition file, a ledger line and a
#: summary row; building, numbering and step-checking a grid take about 0.8 kB and 20 µs per
#: point (``python bench/sweep.py plan``), so 10^5 points are planned in about 2 s and under
#: 0.1 GB, before the first task starts.
MAX_POINTS = 100_000
#: Most rollers at one point. A point is simulated and encoded in one piece in one worker's
#: memory, 0.4-0.5 kB per roller at its peak (``python bench/sweep.py memory``): 10^7
#: rollers need about 5 GB on that worker.
MAX_ROLLERS_PER_POINT = 10_000_000
#: Most rollers in one sweep, as in one ``generate`` campaign: 10^9 rollers take hours, and
#: their partitions (about 100 bytes per roller, ``python bench/sweep.py memory``) 100 GB.
MAX_SWEEP_ROLLERS = MAX_CAMPAIGN_ROLLERS


@dataclass(frozen=True)
class SweepSettings:
    """Where and how the points of a sweep are simulated; the results never depend on it.

    Attributes
    ----------
    scheduler : str or None
        Address of a running Dask scheduler (``tcp://host:port``); ``None`` starts a local
        cluster (or runs serially with ``serial``).
    workers : int or None
        Worker processes of the local cluster, one thread each; ``None`` is one per core.
        Never more than the points to simulate nor the cores are started.
    serial : bool
        Simulate the points one after the other in this process, without Dask.
    figure : bool
        Draw ``phase_diagram.png``.
    connect_timeout_s : float
        How long to wait for the scheduler to answer [s].
    """

    scheduler: str | None = None
    workers: int | None = None
    serial: bool = False
    figure: bool = True
    connect_timeout_s: float = 20.0

    def __post_init__(self) -> None:
        if self.workers is not None and self.workers < 1:
            raise InputError(f"workers must be >= 1, got {self.workers}")
        if self.scheduler is not None and not self.scheduler.strip():
            raise InputError("the scheduler address is empty; give e.g. tcp://10.0.0.5:8786")
        if self.scheduler is not None and (self.workers is not None or self.serial):
            raise InputError("a scheduler cannot be combined with workers or serial")
        if not self.connect_timeout_s > 0:
            raise InputError(f"connect_timeout_s must be positive, got {self.connect_timeout_s}")
