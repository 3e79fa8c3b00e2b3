"""Reference simulator of individual magnetic Quincke rollers in a clockwise rotating field.

The model is the seed paper's Eqs. 1–2 (Cenev, Havu & Timonen), integrated either with the
paper's rotate–project update (``scheme="paper"``) or with a converged fourth-order scheme on its
continuous-time limit (``scheme="rk4"``, the default). Everything is in SI units.

>>> from reference_model import CampaignDesign, simulate
>>> initial = CampaignDesign(frequencies_hz=(1.5,), n_per_frequency=100).sample(seed=0)
>>> result = simulate(initial)
>>> result.label_names[:3]  # doctest: +SKIP
"""

__version__ = "0.1.0"

from ._atomic import MARKER, atomic_directory, atomic_file, check_output, remove_stale_staging
from ._dataset import (
    DatasetWriter,
    count_labels,
    initial_conditions_from_frame,
    label_counts,
    merge_label_counts,
    read_initial_conditions,
    rollers_frame,
    trajectories_frame,
    write_dataset,
)
from ._errors import InputError
from ._field import rotating_field
from ._initial import CampaignDesign, InitialConditions
from ._labels import classify, mean_turning_angle
from ._manifest import Manifest, Provenance, environment, new_manifest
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
    read_parameters,
)
from ._robustness import label_flip_rate
from ._schema import (
    INITIAL_CONDITION_COLUMNS,
    MT_PER_T,
    PAM2_PER_AM2,
    ROLLER_COLUMNS,
    SCHEMA_VERSION,
    SUPPORTED_SCHEMA_VERSIONS,
    TRAJECTORY_COLUMNS,
    TRAJECTORY_FILE_COLUMNS,
    UM_PER_M,
    moment_angles,
    wrap_degrees,
)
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

__all__ = [
    "CALIBRATED_MOBILITY",
    "DEFAULT_DT_S",
    "DEFAULT_FIELD_T",
    "INITIAL_CONDITION_COLUMNS",
    "LABEL_NAMES",
    "MARKER",
    "MT_PER_T",
    "PAM2_PER_AM2",
    "ROLLER_COLUMNS",
    "SCHEMA_VERSION",
    "SCHEMES",
    "SUPPORTED_SCHEMA_VERSIONS",
    "TRAJECTORY_COLUMNS",
    "TRAJECTORY_FILE_COLUMNS",
    "UM_PER_M",
    "CampaignDesign",
    "DatasetWriter",
    "InitialConditions",
    "InputError",
    "Label",
    "Manifest",
    "Provenance",
    "RollerParameters",
    "Scheme",
    "SimulationResult",
    "SimulationSettings",
    "Trajectories",
    "__version__",
    "atomic_directory",
    "atomic_file",
    "check_field",
    "check_output",
    "check_step",
    "classify",
    "count_labels",
    "default_threads",
    "environment",
    "initial_conditions_from_frame",
    "label_counts",
    "label_flip_rate",
    "largest_stable_dt",
    "mean_turning_angle",
    "merge_label_counts",
    "moment_angles",
    "new_manifest",
    "read_initial_conditions",
    "read_parameters",
    "remove_stale_staging",
    "rollers_frame",
    "rotating_field",
    "simulate",
    "simulate_trajectories",
    "stable_settings",
    "trajectories_frame",
    "wrap_degrees",
    "write_dataset",
]
