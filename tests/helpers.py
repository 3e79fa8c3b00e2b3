"""Helpers shared by the test modules."""

from __future__ import annotations

import contextlib
import unittest.mock
from collections.abc import Iterator

import numpy as np

from mqr_discover.cli import main
from mqr_discover.sindy._library import STATE
from mqr_discover.sindy._model import MQRSindy
from mqr_discover.sindy._truth import true_equations
from reference_model import RollerParameters

#: Bootstrap resamples of the SINDy fits of tests whose subject is not the bootstrap. The
#: default (``SindySettings.n_bootstrap``, 100) is half of such a fit's time; the selected
#: model (``coef_``) does not depend on it, the bootstrap being seeded apart from the folds.
FEW_RESAMPLES = 5


def run_cli(*args: str) -> int:
    """Run ``mqr-discover ARGS`` in-process; return its exit code."""
    try:
        main(list(args))
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def truth_rows(model: MQRSindy) -> np.ndarray:
    """The true coefficients of the default parameters, aligned with ``model.coef_``."""
    truth = true_equations(RollerParameters())
    out = np.zeros_like(model.coef_)
    for i, eq in enumerate(STATE):
        for term, value in truth[eq].items():
            out[i, model.feature_names_.index(term)] = value
    return out


@contextlib.contextmanager
def forbidden_kernels() -> Iterator[None]:
    """Within the block any simulation raises: for inputs that must be refused first."""
    import reference_model._kernels as kernels

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("simulated although the input should have been refused first")

    with (
        unittest.mock.patch.object(kernels, "labels", forbidden),
        unittest.mock.patch.object(kernels, "record", forbidden),
    ):
        yield
