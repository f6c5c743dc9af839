"""Sphinx configuration of the mas_quant_env documentation site (``sphinx-build -W docs docs/_build/html``)."""

from __future__ import annotations

import sys
from pathlib import Path

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE / "_ext"))  # mqe_docgen: task cards and model figures generated from the code

import mas_quant_env  # noqa: E402  (the version comes from the package)

project = "mas_quant_env"
author = "The mas_quant_env developers"
copyright = "2026, The mas_quant_env developers"
release = mas_quant_env.__version__
version = release

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "mqe_docgen",
]
myst_enable_extensions = ["dollarmath", "colon_fence", "deflist"]
myst_heading_anchors = 3
source_suffix = {".md": "markdown"}
root_doc = "index"
# generated tables shown through {include} on a page of their own, or not shown at all
exclude_patterns = ["_build", "results.md", "stability_boundary.md", "ablation_v1", "observation_v1", "figures"]

autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_mock_imports = ["torch", "stable_baselines3", "sb3_contrib", "ray"]
napoleon_numpy_docstring = True
napoleon_google_docstring = False
napoleon_use_ivar = True  # "Attributes" sections as fields: no second entry beside autodoc's
autodoc_inherit_docstrings = False  # Gymnasium's and PettingZoo's docstrings are not ours
# napoleon's "Attributes" fields cross-reference their names; a name used by two classes
# (n_agents) is then ambiguous, which is not an error in the documentation
suppress_warnings = ["ref.python"]

html_theme = "furo"
html_title = f"mas_quant_env {release}"
html_static_path = []
