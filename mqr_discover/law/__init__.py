"""The moment law from tracked positions alone: latent-state sparse regression by shooting.

A microscope records positions and the field, never the moment. The moment law is a sparse sum
of covariant, norm-preserving candidate terms (rolling, spin, alignment, precession, z-spin),
fitted jointly with each roller's hidden initial state on the positions and selected by
likelihood-ratio tests at a family-wise level.

>>> from mqr_discover.law import MomentLawSettings, fit_moment_law
>>> result = fit_moment_law(["tracks_1hz", "tracks_2hz"], MomentLawSettings())  # doctest: +SKIP
>>> result.save("law_out")  # doctest: +SKIP

The names are loaded when first used.
"""

import lazy_loader as _lazy

__getattr__, __dir__, __all__ = _lazy.attach_stub(__name__, __file__)
