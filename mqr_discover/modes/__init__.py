"""Trajectory modes (Figs. 1, 3, S1–S4), speed events (Fig. 2) and the pre-aligned moment
(Discussion): tables, the paper's statements as verdicts, and figures."""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
