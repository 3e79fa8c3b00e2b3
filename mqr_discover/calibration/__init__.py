"""Calibration of the model's unknown parameters (the three mobilities; optionally the field) to
observed label statistics, with a binomial likelihood, and the combinations the data leave open.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
