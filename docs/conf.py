"""Sphinx configuration of the sb3-marl documentation: ``sphinx-build -W --keep-going -b html docs /tmp/sb3-marl-docs``."""

from __future__ import annotations

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
# The checkout first, so that the pages document the code next to them even without an install.
sys.path[:0] = [str(DOCS.parent), str(DOCS / "_ext")]

import sb3_marl  # noqa: E402  (after the path is set)

project = "sb3-marl"
author = "sb3-marl contributors"
copyright = "sb3-marl contributors, MIT license"
release = sb3_marl.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinxarg.ext",
    "sb3_marl_docs",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]

myst_enable_extensions = ["colon_fence", "deflist"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_typehints_description_target = "documented"
autodoc_class_signature = "separated"
autodoc_default_options = {"exclude-members": "__init__, __new__"}

html_theme = "furo"
html_title = f"sb3-marl {release}"
