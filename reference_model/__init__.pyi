"""Type stub of :mod:`reference_model`: its public names, loaded lazily (SPEC 1)."""

from ._errors import InputError
from ._field import rotating_field
from ._frames import (
    count_labels,
    initial_conditions_from_frame,
    label_counts,
    merge_label_counts,
    numeric_values,
    rollers_frame,
    trajectories_frame,
)
from ._initial import ORIENTATIONS, CampaignDesign, InitialConditions
from ._labels import classify, mean_turning_angle
from ._manifest import Manifest, Provenance
from ._parameters import (
    CALIBRATED_MOBILITY,
    DEFAULT_DT_S,
    DEFAULT_FIELD_T,
    LABEL_NAMES,
    SCHEMES,
    Label,
    RollerParameters,
    Scheme,
    SimulationSettings,
)
from ._robustness import label_flip_rate
from ._schema import (
    INITIAL_CONDITION_COLUMNS,
    MT_PER_T,
    PAM2_PER_AM2,
    PARAMETER_SYMBOLS,
    PARAMETER_UNITS,
    ROLLER_COLUMNS,
    SCHEMA_VERSION,
    SUPPORTED_SCHEMA_VERSIONS,
    TRAJECTORY_COLUMNS,
    TRAJECTORY_FILE_COLUMNS,
    UM_PER_M,
    moment_angles,
    wrap_degrees,
)
from ._shooting import Shooter
from ._simulate import (
    SimulationResult,
    Trajectories,
    check_field,
    check_step,
    default_threads,
    largest_stable_dt,
    simulate,
    simulate_trajectories,
    stable_settings,
)

__version__: str

__all__ = [
    "CALIBRATED_MOBILITY",
    "DEFAULT_DT_S",
    "DEFAULT_FIELD_T",
    "INITIAL_CONDITION_COLUMNS",
    "LABEL_NAMES",
    "MT_PER_T",
    "ORIENTATIONS",
    "PAM2_PER_AM2",
    "PARAMETER_SYMBOLS",
    "PARAMETER_UNITS",
    "ROLLER_COLUMNS",
    "SCHEMA_VERSION",
    "SCHEMES",
    "SUPPORTED_SCHEMA_VERSIONS",
    "TRAJECTORY_COLUMNS",
    "TRAJECTORY_FILE_COLUMNS",
    "UM_PER_M",
    "CampaignDesign",
    "InitialConditions",
    "InputError",
    "Label",
    "Manifest",
    "Provenance",
    "RollerParameters",
    "Scheme",
    "Shooter",
    "SimulationResult",
    "SimulationSettings",
    "Trajectories",
    "__version__",
    "check_field",
    "check_step",
    "classify",
    "count_labels",
    "default_threads",
    "initial_conditions_from_frame",
    "label_counts",
    "label_flip_rate",
    "largest_stable_dt",
    "mean_turning_angle",
    "merge_label_counts",
    "moment_angles",
    "numeric_values",
    "rollers_frame",
    "rotating_field",
    "simulate",
    "simulate_trajectories",
    "stable_settings",
    "trajectories_frame",
    "wrap_degrees",
]
