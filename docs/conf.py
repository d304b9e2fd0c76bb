"""Sphinx configuration of the crestrl documentation (``make docs``).

Sphinx with MyST rather than MkDocs: the docstrings are written in reStructuredText roles
(``:class:``, ``:func:``, ``:mod:``), which Sphinx resolves and, with ``nitpicky``, checks;
MyST keeps the hand-written pages (this guide, docs/model/, docs/results) in Markdown; and
sphinx-gallery runs the tutorial scripts at build time and shows their figures, as py-pde does.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

# The tutorials run while the site builds, with the small budgets their tests use (the full
# budgets are the scripts' defaults when run by hand); their outputs stay in the build folder.
# sphinx-gallery runs each script in its own folder (docs/tutorials), so a relative path there
# keeps the builder's absolute paths out of the printed output on the pages.
os.environ.setdefault("CRESTRL_TUTORIAL_FAST", "1")
os.environ.setdefault("CRESTRL_TUTORIAL_OUT", os.path.join("..", "_build", "tutorial-runs"))
os.environ.setdefault("MPLBACKEND", "Agg")
# CRESTRL_DOCS_TUTORIALS=0 (`make docs-fast`) builds the site without running the tutorials:
# their pages then show the code without outputs. For iterating on the other pages only; the
# full build (`make docs`) always runs them.
RUN_TUTORIALS = os.environ.get("CRESTRL_DOCS_TUTORIALS", "1") != "0"

import crestrl  # noqa: E402  (after the environment above)

project = "crestrl"
author = "the crestrl authors"
release = version = crestrl.__version__
copyright = "crestrl authors"

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx_gallery.gen_gallery",
    "crestrl_docs",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
# The kept maps' own summaries (map.md, written by crestrl map) are read through the page on
# where the claims hold, which is generated from the same directories.
exclude_patterns = ["_build", "_ext", "tutorials/*.py", "tutorials/README.rst", "results/map/**"]
root_doc = "index"

# Warnings are errors (make docs passes -W): every reference into crestrl must resolve. Names
# outside crestrl (NumPy, the standard library, Gymnasium, ...) are not checked: the build is
# offline, so there is no intersphinx inventory to check them against.
nitpicky = True
nitpick_ignore_regex = [(r"py:.*", r"(?!crestrl\b).*")]

myst_enable_extensions = ["colon_fence"]
myst_heading_anchors = 4

napoleon_google_docstring = True
napoleon_numpy_docstring = False
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options = {"show-inheritance": False}
python_use_unqualified_type_names = True

sphinx_gallery_conf = {
    "examples_dirs": "tutorials",
    "gallery_dirs": "generated/tutorials",
    # Every tutorial runs but clients_sb3_torchrl.py, shown unrun: it needs the optional
    # 'clients' extra (its test runs it where the extra is installed).
    "filename_pattern": r"/tutorial_",
    "ignore_pattern": r"__init__\.py",
    "within_subsection_order": "crestrl_docs.tutorial_order",  # by topic, not file name
    "abort_on_example_error": True,
    "download_all_examples": False,
    "write_computation_times": False,
    "show_memory": False,
    "reset_modules": ("matplotlib",),
    "capture_repr": (),
    "min_reported_time": 1e9,
    "plot_gallery": RUN_TUTORIALS,
}

# PyData Sphinx Theme: the theme of NumPy, SciPy, matplotlib and pandas, so the reader knows
# it; a wide article column with the page's contents beside it, every table wrapped in its own
# horizontally scrolling box (pst-scrollable-table-container), light and dark modes, and no
# fonts or scripts fetched from the network. _static/crestrl.css widens the page for the wide
# tables and figures and wraps long code lines instead of hiding their ends.
html_theme = "pydata_sphinx_theme"
html_title = f"crestrl {release}"
html_static_path = ["_static"]
html_css_files = ["crestrl.css"]
html_favicon = "_static/favicon.svg"  # a placode, a leader and a follower
html_context = {"default_mode": "light"}
html_theme_options = {
    "logo": {"text": f"crestrl {release}"},
    "navbar_align": "left",
    "header_links_before_dropdown": 6,
    "show_toc_level": 2,
    "navigation_depth": 3,
    "show_nav_level": 1,
    "secondary_sidebar_items": ["page-toc"],
    "footer_start": ["copyright"],
    "footer_end": ["sphinx-version"],
    "search_bar_text": "Search crestrl ...",
}
# Pages without a section of their own get no (empty) navigation column.
html_sidebars: dict[str, list[str]] = {"index": [], "getting-started": []}
