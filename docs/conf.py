"""Sphinx configuration of the smcde documentation.

Build: ``python -m sphinx docs docs/_build/html`` (``-W`` turns warnings into errors, as
``tests/test_docs.py`` does). The pages are Markdown (MyST) and own their text (the
README is the project's front page and links to them); the CLI reference is
generated from the argparse parser and the API reference from the docstrings
(``_ext/``); the tutorial is ``examples/tutorial.ipynb``, rendered without executing it
(``tests/test_notebook.py`` executes it).
"""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

import smcde  # noqa: E402  (the installed package: pip install ".[docs]")

project = "smcde"
author = "the smcde developers"
copyright = "the smcde developers"
version = release = smcde.__version__

extensions = [
    "myst_nb",               # Markdown pages (MyST) and the notebook
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",              # the docstrings are numpydoc
    "cli_reference",         # _ext/: the CLI reference from smcde.cli.main._parser()
    "api_reference",         # _ext/: the API pages from __all__ and the subpackages
    "plain_maths",           # _ext/: |y - y_d| in docstrings is text, not a substitution
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store", "**/.ipynb_checkpoints"]
root_doc = "index"

# -- MyST and the notebook ------------------------------------------------------------
myst_enable_extensions = ["colon_fence", "dollarmath"]  # dollarmath: the formulas of observers.md
myst_heading_anchors = 3
nb_execution_mode = "off"   # rendered as committed (without outputs); CI executes it
nb_merge_streams = True

# -- API reference --------------------------------------------------------------------
autosummary_generate = False      # the api_reference directives write the entries
autodoc_member_order = "bysource"
autodoc_typehints = "none"        # numpydoc's Parameters say the types, with shapes
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# -- HTML -----------------------------------------------------------------------------
html_theme = "alabaster"
html_title = f"smcde {release}"
html_static_path: list[str] = []
