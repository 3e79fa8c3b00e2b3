"""Campaigns: named presets, ``generate`` (simulate and write a dataset) and the Fig. 3 figure."""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
