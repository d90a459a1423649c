"""Sphinx configuration of mfsmc's documentation: ``python -m sphinx -W --keep-going -b html docs docs/_build/html``."""

from __future__ import annotations

import os
import warnings

import mfsmc

project = "mfsmc"
author = "the mfsmc developers"
copyright = "the mfsmc developers"  # noqa: A001
version = release = mfsmc.__version__

extensions = [
    "myst_parser",
    "numpydoc",
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "matplotlib.sphinxext.plot_directive",
    "sphinx_gallery.gen_gallery",
    "sphinx_click",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
exclude_patterns = ["_build", "**/_build", "gallery/*.ipynb", "gallery/*.py", "gallery/*.zip", "gallery/*.json"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

# the API reference: one page per public name, from the docstrings (numpydoc style)
autosummary_generate = True
autodoc_typehints = "none"  # numpydoc lists the types
autodoc_default_options = {"inherited-members": False}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# the guide's examples run at every build: a failing one is a warning, and the build treats warnings as errors
plot_include_source = True
plot_html_show_source_link = False
plot_html_show_formats = False
plot_formats = [("png", 100)]
plot_pre_code = "import numpy as np\nimport mfsmc\n"
plot_rcparams = {"figure.figsize": (6.6, 3.6)}

sphinx_gallery_conf = {
    "examples_dirs": "../examples",
    "gallery_dirs": "gallery",
    "filename_pattern": r"/plot_",  # every plot_*.py runs at build
    "ignore_pattern": r"mujoco_arms\.py",  # a minute of MuJoCo: run by the tests instead
    "download_all_examples": False,
    "remove_config_comments": True,
    "abort_on_example_error": True,
    "only_warn_on_example_error": False,
    "write_computation_times": False,
}

html_theme = "furo"
html_title = f"mfsmc {release}"
html_static_path: list[str] = []

os.environ.setdefault("MPLBACKEND", "Agg")
warnings.filterwarnings("ignore", message="Matplotlib is currently using agg")
warnings.filterwarnings("ignore", message="Unknown section Keys")  # functools.cached_property's own docstring


def escape_bars(app, what, name, obj, options, lines):  # type: ignore[no-untyped-def]
    """The docstrings write |x| for an absolute value, as in print; reStructuredText reads |x| as a substitution.

    Escape the bars outside code: doctest blocks, literal and directive blocks, and ``inline literals``.
    """
    literal_indent = None  # inside a block that follows "::", until the text dedents to this
    doctest = False
    for i, line in enumerate(lines):
        stripped = line.lstrip()
        indent = len(line) - len(stripped)
        if literal_indent is not None:
            if stripped and indent <= literal_indent:
                literal_indent = None
            else:
                continue
        if stripped.startswith(">>>"):
            doctest = True
        elif not stripped:
            doctest = False
        if doctest:
            continue
        if stripped.endswith("::"):
            literal_indent = indent
        parts = line.split("``")
        lines[i] = "``".join(p.replace("|", "\\|") if k % 2 == 0 else p for k, p in enumerate(parts))


def setup(app):  # type: ignore[no-untyped-def]
    app.connect("autodoc-process-docstring", escape_bars, priority=600)  # after numpydoc has made it RST
