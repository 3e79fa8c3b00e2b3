"""Sphinx configuration of the mqr-discover documentation: the pages of ``docs/`` (Markdown,
through MyST) and the API reference built from the numpydoc docstrings.

The build is nitpicky and turns warnings into errors (``make docs``, run by CI), so a
cross-reference to a function, class or module that no longer exists fails it.
"""

from __future__ import annotations

import reference_model

project = "mqr-discover"
author = "the mqr-discover authors"
release = version = reference_model.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]
templates_path = ["_templates"]

# Every cross-reference must resolve; external libraries are named, not linked (the build
# must not depend on fetching other projects' inventories).
nitpicky = True
nitpick_ignore_regex = [
    (
        r"py:.*",
        r"(numpy|np|pandas|pd|scipy|sklearn|pyarrow|pa|pq|matplotlib|click|dask|"
        r"distributed|pysindy|ps|skops|numba|collections|typing|os|pathlib|datetime|enum|"
        r"contextvars|concurrent)(\..*)?",
    ),
    (
        r"py:.*",
        r"(NDArray|ArrayLike|FloatArray|IntArray|BoolArray|Path|PathLike|DataFrame|"
        r"Series|ndarray|Generator|Callable|Iterator|Iterable|Mapping|Sequence|Any|Self|"
        r"Literal|ContextVar|OptimizeResult|Figure|Axes|T|F)",
    ),
]

autosummary_generate = True
autosummary_ignore_module_all = False  # document what each package exports (__all__)
autosummary_imported_members = True
autodoc_typehints = "none"  # the numpydoc sections state types, shapes and units
autodoc_member_order = "bysource"
numpydoc_show_class_members = False
numpydoc_xref_param_type = False  # types are plain text; explicit roles are checked
myst_heading_anchors = 3
suppress_warnings = ["myst.header"]

html_theme = "alabaster"


def _skip_inherited_sklearn_api(app, what, name, obj, skip, options):
    """scikit-learn's generated ``set_*_request`` methods document its own metadata routing,
    with references into its documentation: they are not this package's API."""
    if name.startswith("set_") and name.endswith("_request"):
        return True
    return None


def setup(app):
    app.connect("autodoc-skip-member", _skip_inherited_sklearn_api)


html_title = "mqr-discover"
