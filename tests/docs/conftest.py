"""Shared by the docs tests: the docs extension loaded as a module, and the built site."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[2] / "docs"
EXT = DOCS / "_ext" / "crestrl_docs.py"
SITE = Path(os.environ.get("CRESTRL_DOCS_HTML", DOCS / "_build" / "html"))


@pytest.fixture(scope="module")
def docgen():
    """docs/_ext/crestrl_docs.py as the module ``crestrl_docs`` (its dataclasses look it up)."""
    spec = importlib.util.spec_from_file_location("crestrl_docs", EXT)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["crestrl_docs"] = module
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop("crestrl_docs", None)


@pytest.fixture(scope="module")
def site() -> Path:
    """The built site; skipped without one, and a failure under ``make docs-check``."""
    if not (SITE / "index.html").is_file():
        if os.environ.get("CRESTRL_DOCS_CHECK") == "1":
            pytest.fail(f"make docs-check: no built site in {SITE}")
        pytest.skip(f"no built site in {SITE} (make docs or make docs-fast)")
    return SITE
