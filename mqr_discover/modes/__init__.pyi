"""Type stub of :mod:`mqr_discover.modes`: its public names, loaded lazily."""

from ._comparison import MODE_STATEMENTS, compare_modes
from ._figure import plot_modes
from ._planted import PLANTED_MODES, planted_path
from ._prealign import plot_prealign, prealign_curve, prealign_verdict
from ._report import pick_mode_examples, write_mode_outputs
from ._table import format_mode_table, mode_table
from ._tracks import track_mode_columns

__all__ = [
    "MODE_STATEMENTS",
    "PLANTED_MODES",
    "compare_modes",
    "format_mode_table",
    "mode_table",
    "pick_mode_examples",
    "planted_path",
    "plot_modes",
    "plot_prealign",
    "prealign_curve",
    "prealign_verdict",
    "track_mode_columns",
    "write_mode_outputs",
]
