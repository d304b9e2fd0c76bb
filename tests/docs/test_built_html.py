"""The built site, as a reader gets it: no markup left raw and no prose shown as a type.

These read the HTML of a finished build (``make docs`` or ``make docs-fast``, or the folder in
``$CRESTRL_DOCS_HTML``) and are skipped, with the reason, where there is none. ``make
docs-check`` builds the site and runs them with the browser checks.
"""

from __future__ import annotations

import os
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SITE = Path(os.environ.get("CRESTRL_DOCS_HTML", ROOT / "docs" / "_build" / "html"))

_NO_SITE = f"no built site in {SITE} (make docs or make docs-fast; or set CRESTRL_DOCS_HTML)"


@pytest.fixture(autouse=True)
def _site() -> None:
    """Skip without a built site; under ``make docs-check`` (CRESTRL_DOCS_CHECK=1) fail."""
    if not (SITE / "index.html").is_file():
        if os.environ.get("CRESTRL_DOCS_CHECK") == "1":
            pytest.fail(f"make docs-check: {_NO_SITE}")
        pytest.skip(_NO_SITE)


#: Elements whose text is shown as typed: a backtick there is the reader's to see.
_VERBATIM = {"pre", "script", "style", "textarea"}
_CODE = {"code", "kbd", "samp", "tt"}
_VOID = {"area", "base", "br", "col", "embed", "hr", "img", "input", "link", "meta", "source",
         "track", "wbr"}  # fmt: skip


class _Text(HTMLParser):
    """The text of a page in three parts: verbatim blocks (ignored), inline code and prose.

    A signature (``<dt class="sig ...">``) counts as verbatim: it shows a constant's value as
    written, backticks inside a string included."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[str] = []
        self.prose: list[str] = []
        self.code: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        if tag in _VOID:
            return
        classes = (dict(attrs).get("class") or "").split()
        self.stack.append("pre" if tag == "dt" and "sig" in classes else tag)

    def handle_endtag(self, tag: str) -> None:
        names = ["dt" if t == "pre" and tag == "dt" else t for t in self.stack]
        if tag in names:
            while names.pop() != tag:
                self.stack.pop()
            self.stack.pop()

    def handle_data(self, data: str) -> None:
        if any(t in _VERBATIM for t in self.stack):
            return
        (self.code if any(t in _CODE for t in self.stack) else self.prose).append(data)


def _pages() -> list[Path]:
    return sorted(
        p
        for p in SITE.rglob("*.html")
        if not {"_static", "_sources", "_images", "_downloads"} & set(p.relative_to(SITE).parts)
        and p.name not in ("genindex.html", "search.html", "py-modindex.html")
    )


def _context(text: str, i: int) -> str:
    return " ".join(text[max(0, i - 50) : i + 50].split())


def test_no_raw_backticks_in_the_built_pages():
    """Prose never shows a backtick, and inline code never holds a doubled one: both are
    markup that was not read (a literal glued to a word, a literal wrapped across lines)."""
    found = []
    for page in _pages():
        parser = _Text()
        parser.feed(page.read_text(encoding="utf-8"))
        prose, code = "".join(parser.prose), "\x00".join(parser.code)
        for m in re.finditer("`", prose):
            found.append(f"{page.relative_to(SITE)}: ...{_context(prose, m.start())}...")
        for m in re.finditer("``", code):
            found.append(f"{page.relative_to(SITE)} (code): ...{_context(code, m.start())}...")
    assert not found, "\n".join(found[:30])


#: A type as autodoc and napoleon write one: names, dots, brackets, commas, bars, ellipses.
_TYPE = re.compile(r"^[\w.]+(?:\s*[\[\],|]\s*[\w.…]*|\s*\.\.\.)*$")


def test_no_prose_shown_as_a_type():
    """A "Type:" field holds a type; prose there is an attribute docstring ``X: Y`` that
    napoleon read as ``type: description`` (the docs extension keeps it as prose)."""
    field = re.compile(
        r'<dt class="field-\w+">Type<span class="colon">:</span></dt>\s*<dd[^>]*>(.*?)</dd>',
        re.S,
    )
    found = []
    for page in _pages():
        for m in field.finditer(page.read_text(encoding="utf-8")):
            text = " ".join(re.sub(r"<[^>]+>", "", m.group(1)).split())
            if not _TYPE.match(text.replace(" | ", "|").replace(", ", ",")):
                found.append(f"{page.relative_to(SITE)}: Type: {text}")
    assert not found, "\n".join(found[:30])


def test_the_built_site_names_no_path_of_this_machine():
    """Every file of the site, hidden ones and Sphinx's caches included, is free of the
    checkout's absolute path: the site can be published as it is (the doctrees, which hold
    source paths, are built outside it, into build/doctrees)."""
    here = str(ROOT.resolve()).encode()
    found = [
        str(p.relative_to(SITE)) for p in SITE.rglob("*") if p.is_file() and here in p.read_bytes()
    ]
    assert not (SITE / ".doctrees").exists() and not found, found[:20]
