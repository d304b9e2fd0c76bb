"""The glossary's terms, linked on first use on every page by the build.

docs/glossary.md is the one list of terms; the docs build (``GlossaryLinks`` in
docs/_ext/crestrl_docs.py) makes the first use of each in a page's prose a link to its entry,
as ``{term}`` does, on every page but the glossary itself and the API pages. These check the
rule on small doctrees and a small site, and, on a built site, that the pages got the links.
"""

from __future__ import annotations

import io
import re
from html.parser import HTMLParser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
EXT = DOCS / "_ext" / "crestrl_docs.py"


def _glossary() -> str:
    return (DOCS / "glossary.md").read_text(encoding="utf-8")


# ----------------------------------------------------------------------------- the terms


def test_the_terms_are_those_of_the_glossary_page(docgen):
    terms = docgen.glossary_terms(_glossary())
    block = _glossary().partition("```{glossary}\n")[2].partition("\n```")[0]
    # each entry: its term, then its definition indented below it
    entries = re.findall(r"(?:^|\n\n)([^\s].*)\n  ", block)
    assert terms == entries
    assert len(terms) == 20, terms
    assert {"CIL", "CoA", "FTCS", "stage", "leader-front index", "w_local"} <= set(terms)
    assert docgen.UNLINKED_TERMS <= set(terms), docgen.UNLINKED_TERMS - set(terms)


def test_the_extension_does_not_list_the_terms_again(docgen):
    """One source: a term added to the glossary is linked without touching the extension."""
    source = EXT.read_text(encoding="utf-8")
    linked = docgen.linked_terms(docgen.glossary_terms(_glossary()))
    assert len(linked) == 16, linked
    named = [t for t in linked if f'"{t}"' in source or f"'{t}'" in source]
    assert not named, named


# ----------------------------------------------------------------------------- the rule


@pytest.mark.parametrize(
    ("term", "text", "found"),
    [
        ("CoA", "with CoA and without", "CoA"),
        ("CoA", "the CoA's leaders", "CoA"),
        ("CoA", "(CoA)", "CoA"),
        ("CoA", "no coa here", None),  # acronyms: case as written
        ("CIL", "two CILs", None),  # not inside a longer word: no plural of an acronym
        ("CIL", "the no-CIL case", None),  # nor inside a hyphenated one
        ("CIL", "runs/CIL/x", None),  # nor a path
        ("stage", "the first stage.", "stage"),
        ("stage", "Stages train", "Stages"),
        ("stage", "backstage", None),
        ("stage", "multi-stage", None),
        ("stage", "the stage_name key", None),
        ("stage", "train.stage = 1", None),  # a dotted name
        ("NC cell", "all NC\n   cells move", "NC\n   cells"),
        ("NC cell", "the nc cell", None),
        ("training seed", "three training seeds", "training seeds"),
        ("leader-front index", "the leader-front index is 1", "leader-front index"),
        ("leader-front index", "the leader-front indices", None),
        ("paired episodes", "Paired episodes start", "Paired episodes"),
        ("w_local", "with w_local = 0.3", "w_local"),
        ("w_local", "leaders.w_local", None),
        ("agent-based model", "the agent-based models", "agent-based models"),
        ("Sdf1", "the Sdf1 field", "Sdf1"),
        ("Sdf1", "Sdf10", None),
    ],
)
def test_a_term_is_matched_as_whole_words(docgen, term, text, found):
    m = re.search(docgen.term_pattern(term), text)
    assert (m.group(0) if m else None) == found


def _doctree(rst: str):
    pytest.importorskip("sphinx", reason="needs the 'docs' extra (make docs installs it)")
    from docutils.core import publish_doctree

    return publish_doctree(rst, settings_overrides={"report_level": 5})


def _links(document):
    """``(reftarget, shown text, added by the rule)`` of each term link, in order."""
    from sphinx import addnodes

    return [
        (n["reftarget"], n.astext(), "crestrl-term" in n.children[0]["classes"])
        for n in document.findall(addnodes.pending_xref)
        if n.get("reftype") == "term"
    ]


_PAGE = """\
A page about CoA
================

``CoA`` is code and *CoA* is stressed, so the first use is this CoA; this CoA is
the second. Two CILs are no CIL of the glossary's, which this CIL is, and backstage
is no term. The "early stage" is a quotation, and a
Stage is one. World
steps are written over two lines.

- a list's NC cells and `a link about FTCS <https://example.org>`_

.. note:: An FTCS note.

=========== ==========
DDPG        w_local
=========== ==========
DDPG        w_local
=========== ==========
"""


def test_the_first_use_of_each_term_is_linked(docgen):
    document = _doctree(_PAGE)
    terms = ["CoA", "CIL", "stage", "world step", "NC cell", "FTCS", "DDPG", "w_local", "Sdf1"]
    added = docgen.link_glossary_terms(document, terms, "page")
    assert added == [
        ("CoA", "CoA"),
        ("CIL", "CIL"),
        ("stage", "Stage"),
        ("world step", "World steps"),
        ("NC cell", "NC cells"),
        ("FTCS", "FTCS"),
        ("DDPG", "DDPG"),  # the table's body, not its header
        ("w_local", "w_local"),
    ]
    assert [(t, s) for t, s, _ in _links(document)] == [(t.lower(), s) for t, s in added]
    text = document.astext()
    assert "this CoA; this CoA is\nthe second" in text  # the text is unchanged
    assert "A page about CoA" in document[0].astext()  # the heading is not a link
    paragraph = document[1]
    assert paragraph[0].astext() == "CoA" and paragraph[0].tagname == "literal"
    assert paragraph[2].tagname == "emphasis"
    first = next(i for i, n in enumerate(paragraph.children) if n.tagname == "pending_xref")
    assert paragraph[first].astext() == "CoA" and "this " in paragraph[first - 1].astext()
    assert "and backstage\nis no term" in paragraph.astext()
    # the links of the page are in the note, not in the link about FTCS
    ftcs = [n for n in document.findall() if n.tagname == "pending_xref" and n.astext() == "FTCS"]
    assert ftcs[0].parent.parent.tagname == "note"


def test_a_term_the_page_links_itself_is_not_linked_again(docgen):
    pytest.importorskip("sphinx", reason="needs the 'docs' extra (make docs installs it)")
    from docutils import nodes
    from sphinx import addnodes

    document = _doctree("First {CoA}, then CoA and CIL.\n\nAgain CoA and CIL.\n")
    paragraph = document[0]
    own = addnodes.pending_xref("", refdomain="std", reftype="term", reftarget="coa")
    own += nodes.inline("co-attraction", "co-attraction", classes=["xref", "std", "std-term"])
    _replace(paragraph, "First {CoA}, then ", ["First ", own, ", then "])
    added = docgen.link_glossary_terms(document, ["CoA", "CIL"], "page")
    assert added == [("CIL", "CIL")]
    assert _links(document) == [("coa", "co-attraction", False), ("cil", "CIL", True)]


def _replace(paragraph, start: str, pieces) -> None:
    from docutils import nodes

    text = paragraph[0].astext()
    assert text.startswith(start)
    rest = text[len(start) :]
    new = [nodes.Text(p) if isinstance(p, str) else p for p in pieces] + [nodes.Text(rest)]
    paragraph.children[0:1] = new
    for n in new:
        n.parent = paragraph


def test_the_pages_the_rule_leaves(docgen):
    assert not docgen.links_terms_on("glossary")
    assert not docgen.links_terms_on("generated/api/crestrl.world")
    assert docgen.links_terms_on("glossary-old")  # a page named like it is not it
    assert docgen.links_terms_on("model/physics")
    assert docgen.links_terms_on("generated/scenarios/leaders_coa")


def test_no_terms_no_links(docgen):
    document = _doctree("CoA and CIL.\n")
    assert docgen.link_glossary_terms(document, [], "page") == []
    assert not _links(document)


# ----------------------------------------------------------------------------- a small site

_SITE_CONF = """
import sys
sys.path.insert(0, {ext!r})
import crestrl_docs

extensions = ["myst_parser"]
exclude_patterns = ["_build"]
nitpicky = True


def setup(app):
    crestrl_docs.setup_glossary_links(app)
"""

_SITE_GLOSSARY = """\
# Glossary

```{glossary}
CoA
  Co-attraction: cells follow the C3a of the others; {term}`CIL` is the other.

CIL
  Contact inhibition of locomotion.

leader
  A cell that leads; not linked by the build.
```
"""


def test_a_small_site_links_the_first_use(docgen, tmp_path):
    pytest.importorskip("myst_parser")
    from sphinx.application import Sphinx
    from sphinx.util.docutils import docutils_namespace

    src = tmp_path / "src"
    src.mkdir()
    (src / "conf.py").write_text(_SITE_CONF.format(ext=str(EXT.parent)), encoding="utf-8")
    (src / "glossary.md").write_text(_SITE_GLOSSARY, encoding="utf-8")
    (src / "index.md").write_text(
        "# CoA and CIL\n\nThe leader with CoA, `CIL` as code, then CIL\nand CoA again.\n\n"
        "```{toctree}\nglossary\n```\n",
        encoding="utf-8",
    )
    warnings = io.StringIO()
    with docutils_namespace():  # docutils' registries as they were after, for other builds
        app = Sphinx(src, src, tmp_path / "html", tmp_path / "doctrees", "html",
                     status=None, warning=warnings, freshenv=True)  # fmt: skip
        app.build()
    assert not warnings.getvalue(), warnings.getvalue()
    html = (tmp_path / "html" / "index.html").read_text(encoding="utf-8")
    link = '<a class="reference internal" href="glossary.html#term-{0}"><span class="xref std std-term crestrl-term">{0}</span></a>'  # noqa: E501
    assert html.count(link.format("CoA")) == 1 and html.count(link.format("CIL")) == 1
    assert html.index(link.format("CoA")) < html.index(link.format("CIL"))
    assert "term-leader" not in html  # an unlinked term (UNLINKED_TERMS)
    assert "crestrl-term" not in (tmp_path / "html" / "glossary.html").read_text("utf-8")


# ----------------------------------------------------------------------------- the built site


class _Prose(HTMLParser):
    """The text of a page's article, each piece with the link it lies in, outside code,
    headings and stressed text."""

    _SKIP = frozenset({"pre", "code", "h1", "h2", "h3", "h4", "h5", "h6", "em", "strong", "script",
             "style", "caption", "figcaption", "th", "dt"})  # fmt: skip
    _VOID = frozenset({"br", "img", "hr", "meta", "link", "input", "col", "wbr", "source"})

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[tuple[str, str | None, str]] = []
        self.pieces: list[tuple[str, str | None, str]] = []  # text, href, class of its <a>
        self.article = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "article":
            self.article = True
        if tag not in self._VOID:
            self.stack.append((tag, a.get("href"), a.get("class") or ""))

    def handle_endtag(self, tag: str) -> None:
        if tag in [t for t, _, _ in self.stack]:
            while self.stack.pop()[0] != tag:
                pass
        if tag == "article":
            self.article = False

    def handle_data(self, data: str) -> None:
        if not self.article or any(t in self._SKIP for t, _, _ in self.stack):
            return
        link = next(((h, c) for t, h, c in reversed(self.stack) if t == "a"), (None, ""))
        inner = self.stack[-1][2] if self.stack else ""
        self.pieces.append((data, link[0], inner))


def _prose(page: Path) -> _Prose:
    parser = _Prose()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


@pytest.mark.parametrize(
    ("page", "term"),
    [
        ("model/physics.html", "FTCS"),
        ("model/physics.html", "CoA"),
        ("model/physics.html", "Sdf1"),
        ("results/report.html", "CoA"),  # its own {term} links further down stay
        ("results/report.html", "stage"),
        ("results/report.html", "training seed"),
    ],
)
def test_built_pages_link_the_first_use_of_a_term(site, page, term):
    pieces = _prose(site / page).pieces
    word = re.compile(rf"(?<![\w-]){term}s?(?![\w-])", re.I if term.islower() else 0)
    first = next(i for i, (text, _, _) in enumerate(pieces) if word.search(text))
    text, href, inner = pieces[first]
    assert href is not None, f"{page}: the first {term!r} is not a link: {text!r}"
    anchor = "term-" + term.replace(" ", "-")
    assert href.endswith(f"glossary.html#{anchor}"), href
    assert "std-term" in inner
    again = [
        t
        for t, h, c in pieces[first + 1 :]
        if h and h.endswith(f"#{anchor}") and "crestrl-term" in c
    ]
    assert not again, f"{page}: the build links {term!r} again: {again}"


def test_built_pages_link_each_term_once(docgen, site):
    ids = set(re.findall(r'id="(term-[^"]+)"', (site / "glossary.html").read_text("utf-8")))
    count, pages, bad = 0, 0, []
    for page in sorted(site.rglob("*.html")):
        rel = page.relative_to(site).as_posix()
        if rel.startswith("_"):
            continue  # _static, _sources, ...
        added = [
            h for _, h, c in _prose(page).pieces if h and docgen.GLOSSARY_LINK_CLASS in c.split()
        ]
        if rel == "glossary.html" or rel.startswith("generated/api/"):
            if added:
                bad.append(f"{rel}: {len(added)} links added, on a page the rule leaves")
            continue
        pages += bool(added)
        count += len(added)
        anchors = [h.partition("#")[2] for h in added]
        if len(set(anchors)) != len(anchors):
            bad.append(f"{rel}: a term linked twice: {sorted(anchors)}")
        bad += [f"{rel}: no #{a} in glossary.html" for a in anchors if a not in ids]
    assert not bad, "\n".join(bad)
    assert pages > 30 and count > 150, (pages, count)
