"""Sphinx configuration of the fingersim API reference (``make docs``)."""

import fingersim

project = "fingersim"
author = "the fingersim authors"
release = version = fingersim.__version__
extensions = ["sphinx.ext.autodoc", "sphinx.ext.autosummary", "numpydoc"]
autosummary_generate = False
autodoc_default_options = {"members": False}
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
exclude_patterns = ["_build"]
html_theme = "alabaster"
nitpicky = False
