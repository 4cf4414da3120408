"""Sphinx configuration: the concept pages (Markdown, through MyST), the API reference
generated from the docstrings at build time (autosummary + numpydoc, nothing committed) and
examples/ as a gallery (sphinx-gallery).

    pip install ".[docs]"
    sphinx-build -W --keep-going -n docs docs/_build/html
"""

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # _gallery.py

import spacp  # noqa: E402

project = "spacp"
author = "The spacp developers"
copyright = "2026, The spacp developers"
release = spacp.__version__
version = ".".join(release.split(".")[:2])

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "generated/*.examples", "auto_examples/*.ipynb",
                    "auto_examples/*.py", "auto_examples/*.zip", "auto_examples/*.json",
                    "auto_examples/*.md5", "sg_execution_times.rst"]
templates_path = ["_templates"]

# --- the API reference: one page per public class and function, generated at build time
autosummary_generate = True
autosummary_ignore_module_all = False  # a module's __all__ says what is public
autodoc_default_options = {"inherited-members": False}
autodoc_typehints = "none"


def _documented_elsewhere():
    """{module: names}: the classes a module of the reference re-exports from another module
    that ``spacp`` exports too (``spacp.segmentation.Segmentation`` is
    ``spacp.types.Segmentation`` and ``spacp.Segmentation``), left off its page: Sphinx
    describes an object under its own module's name and one more, not a third."""
    import importlib
    import re

    listed = re.findall(r"^   (spacp[\w.]*)$", (HERE / "api.rst").read_text(), re.M)
    out = {}
    for name in listed[1:] if listed[:1] == ["spacp"] else listed:
        module = importlib.import_module(name)
        classes = {attr: getattr(module, attr) for attr in module.__all__
                   if isinstance(getattr(module, attr), type)}
        out[name] = [attr for attr, cls in classes.items()
                     if cls.__module__ != name and attr in spacp.__all__]
    return out


autosummary_context = {"documented_elsewhere": _documented_elsewhere()}

# --- numpydoc: the docstring format, and the checks every public docstring must pass.
# Kept (every class, function, method and property in the reference):
#   GL01 GL03 GL05 GL06 GL07 GL08 GL09 GL10  general layout: a docstring exists, sections known,
#                                            in order, underlined right, no stray whitespace
#   SS01 SS02 SS03 SS04                     a summary, capitalised, ending with a period
#   PR02 PR05 PR06 PR08 PR09 PR10           parameters that exist, spelled as numpydoc
#                                            reads them, described as sentences
#   RT02 RT04 RT05 YD01                     Returns / Yields well formed
#   SA02 SA03 SA04                          See Also well formed
# Left out: ES01 (an extended summary), SA01 (a See Also section), PR04 and PR07 (a type and
# a description for every parameter: spacp documents them where they say something),
# RT01 and RT03 (a Returns section with a description on every method), SS05 (infinitive
# verbs: scikit-learn's inherited get_params says "Get"), SS06 (a one-line summary: spacp's
# summaries may wrap), GL02 (closing quotes on a line of their own), PR03 (parameters in
# the signature's order: spacp groups related ones). EX01 (an Examples
# section) and PR01 (every parameter documented) hold for every public class and function
# and are checked by tests/test_docstrings.py (not for methods, as before).
numpydoc_validation_checks = {
    "GL01", "GL03", "GL05", "GL06", "GL07", "GL08", "GL09", "GL10",
    "SS01", "SS02", "SS03", "SS04",
    "PR02", "PR05", "PR06", "PR08", "PR09", "PR10",
    "RT02", "RT04", "RT05", "YD01",
    "SA02", "SA03", "SA04",
}
numpydoc_show_class_members = False  # the class template lists them (with autosummary)
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# --- the pages: Markdown through MyST
myst_heading_anchors = 3
myst_enable_extensions = ["dollarmath"]
# pages start at "#" and skip levels in places; docs/model-format.md shows JSON with "..."
suppress_warnings = ["myst.header", "misc.highlighting_failure"]

# --- the gallery: examples/ with their output; the quick ones run in every build
sphinx_gallery_conf = {
    "examples_dirs": ["../examples"],
    "gallery_dirs": ["auto_examples"],
    # executed: only the quick ones; the others are shown with their code (they need the
    # shared Nordland frames, or minutes of fitting)
    "filename_pattern": r"/route_montage\.py$",
    "ignore_pattern": r"__init__\.py",
    "reset_argv": "_gallery.reset_argv",
    "download_all_examples": False,
    "remove_config_comments": True,
    "plot_gallery": os.environ.get("SPACP_DOCS_RUN_EXAMPLES", "True"),
    "abort_on_example_error": True,
}

# --- nitpicky: every reference resolves. The libraries spacp builds on are named in plain
# text (the build reaches no other site), so references to them are not checked.
nitpicky = True
nitpick_ignore_regex = [
    (r"py:.*", r"(numpy|np|scipy|sklearn|joblib|cv2|matplotlib|dask|pandas|pathlib|os|"
               r"collections|typing)\..*"),
]


def _skip_member(app, what, name, obj, skip, options):
    """Leave out what spacp does not write: scikit-learn's generated metadata-routing
    methods (``set_fit_request`` ...) and the fields' accessors of a NamedTuple."""
    if name.startswith("set_") and name.endswith("_request"):
        return True
    if (getattr(obj, "__doc__", None) or "").startswith("Alias for field number"):
        return True
    return None


def setup(app):
    app.connect("autodoc-skip-member", _skip_member)

html_theme = "pydata_sphinx_theme"
html_title = f"spacp {release}"
html_theme_options = {"navigation_with_keys": False, "show_toc_level": 2}
