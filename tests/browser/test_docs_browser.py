"""The built site in headless Chromium, as a reader at 1280 px sees it: no script error, and no
table or code block wider than the text column (a wide table scrolls inside its own box; a code
block wraps, it does not hide its line ends behind a scrollbar).

Needs a built site (``make docs`` or ``make docs-fast``, or ``$CRESTRL_DOCS_HTML``); ``make
docs-check`` builds it and runs these."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

pytestmark = pytest.mark.browser

ROOT = Path(__file__).resolve().parents[2]
SITE = Path(os.environ.get("CRESTRL_DOCS_HTML", ROOT / "docs" / "_build" / "html"))

#: The pages checked: the first a new user reads and the widest.
PAGES = (
    "getting-started.html",
    "results/report.html",
    "results/where_claims_hold.html",
    "results/viewers.html",
)
WIDTHS = (1280, 820)

#: For every table and code block of the article: its own box (a table's scrolling wrapper),
#: how far it reaches past the column, and how much of its content is hidden to the side.
_MEASURE = """
const column = document.querySelector('article.bd-article') ||
  document.querySelector('[role=main]') || document.body;
const edge = column.getBoundingClientRect();
const found = [];
function scroller(el) {
  for (let p = el.parentElement; p && p !== column; p = p.parentElement) {
    const x = getComputedStyle(p).overflowX;
    if (x === 'auto' || x === 'scroll') return p;
  }
  return null;
}
for (const el of column.querySelectorAll('table, pre')) {
  if (el.closest('.sphx-glr-thumbnails')) continue;
  const box = el.tagName === 'TABLE' ? (scroller(el) || el) : el;
  const r = box.getBoundingClientRect();
  if (r.width === 0) continue;
  const past = Math.max(r.right - edge.right, edge.left - r.left);
  const hidden = el.tagName === 'PRE' ? el.scrollWidth - el.clientWidth : 0;
  const text = (el.innerText || '').trim().split('\\n')[0].slice(0, 70);
  found.push({tag: el.tagName, past: past, hidden: hidden, text: text});
}
return {column: edge.width, page: document.documentElement.scrollWidth,
        window: window.innerWidth, items: found};
"""


@pytest.fixture(scope="module")
def site(serve, unavailable) -> str:
    if not (SITE / "index.html").is_file():
        unavailable(f"no built site in {SITE} (make docs or make docs-fast)")
    return serve(SITE)


@pytest.mark.parametrize("width", WIDTHS)
@pytest.mark.parametrize("page", PAGES)
def test_a_page_fits_its_column_without_script_errors(browser, site, unavailable, page, width):
    if not (SITE / page).is_file():
        unavailable(f"{page} is not in the built site")
    errors = browser.open(f"{site}/{page}", width=width)
    assert errors == [], errors
    found = browser.run(_MEASURE)
    assert found["items"], f"{page}: no table or code block found (wrong column selector?)"
    wide = [f"{i['tag']} {i['past']:.0f} px past the column: {i['text']!r}"
            for i in found["items"] if i["past"] > 1]  # fmt: skip
    hidden = [f"{i['tag']} hides {i['hidden']:.0f} px of its lines: {i['text']!r}"
              for i in found["items"] if i["hidden"] > 1]  # fmt: skip
    assert not wide and not hidden, "\n".join([f"{page} at {width} px", *wide, *hidden])
    assert found["page"] <= found["window"], f"{page}: the page itself scrolls sideways"
    browser.screenshot(f"docs_{page.replace('/', '_')[:-5]}_{width}", full=True)
    assert browser.errors() == []
