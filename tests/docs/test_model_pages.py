"""The model pages (docs/model/, one page per theme) and every reference to their sections.

Docstrings, comments, help strings, scenario files and config field docs name a section as text,
``docs/model/PAGE.md N.M``, so that a reader of a terminal or a source file finds it; the docs
build makes each such text a link (``ModelReferences`` in docs/_ext/crestrl_docs.py), and the
hand-written pages link it themselves. These check that every reference names a page that has
that section, that the one long model page of before is named nowhere, that a reference to a
section that does not exist fails the build, and, on a built site, that the references are links.
"""

from __future__ import annotations

import io
import re
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
MODEL = DOCS / "model"
EXT = DOCS / "_ext" / "crestrl_docs.py"

#: Every numbered section of the model: part 1, part 2 and its sections, part 3.
SECTIONS = {"1", "2", *(f"2.{i}" for i in range(1, 20)), "3", "3.1"}
#: The folders of build outputs, never committed.
_BUILT = ("docs/_build/", "docs/generated/")
_TEXT = {".py", ".md", ".toml", ".rst", ".txt", ".cfg", ".ini", ".yaml", ".yml", ".sh", ".css"}
#: A Markdown link: its text and its target.
_LINK = re.compile(r"(?<!!)\[((?:[^\[\]]|\[[^\[\]]*\])*)\]\(([^)\s]+)\)")
#: The one model page there was before the split, by file name or as a Sphinx document
#: (written so that this file does not name it itself).
_OLD_PAGE = re.compile(r"(?<![\w-])model" + r"\.md|[:}]`(?:/|\.\./)*model" + "`")


def _sections() -> dict[str, dict[str, str]]:
    """``page -> {section number: its heading}`` of the model pages, read from their labels."""
    out: dict[str, dict[str, str]] = {}
    label = re.compile(r"^\(model-([\d.]+)\)=\n(#+ (\d+(?:\.\d+)?)\.? .*)$", re.M)
    for page in sorted(MODEL.glob("*.md")):
        out[page.stem] = {}
        for m in label.finditer(page.read_text(encoding="utf-8")):
            assert m.group(1) == m.group(3), f"{page.name}: label {m.group(1)} on {m.group(2)!r}"
            out[page.stem][m.group(1)] = m.group(2)
    return out


def _tracked() -> list[str]:
    """The repository's files (``git ls-files``; without git every file outside the build
    outputs), text files only."""
    try:
        names = subprocess.run(
            ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.split("\n")
    except (OSError, subprocess.CalledProcessError):
        names = [str(p.relative_to(ROOT)) for p in ROOT.rglob("*") if ".git" not in p.parts]
    return sorted(
        n
        for n in names
        if n
        and not n.startswith(_BUILT)
        and (Path(n).suffix in _TEXT or Path(n).name in ("Makefile", "README"))
        and (ROOT / n).is_file()
    )


def _read(name: str) -> str:
    return (ROOT / name).read_text(encoding="utf-8", errors="replace")


def _prose(markdown: str) -> str:
    """A Markdown page without its fenced code blocks and inline code (text shown as typed)."""
    text = re.sub(r"(?ms)^(\s*)(```|~~~).*?^\1\2\s*$", "", markdown)
    return re.sub(r"`[^`\n]*`", "", text)


def test_every_numbered_section_of_the_model_has_its_label():
    sections = _sections()
    assert not (DOCS / f"{MODEL.name}.md").exists(), "the model is docs/model/, one page a theme"
    assert "index" in sections, "docs/model/index.md is the model's first page"
    seen: dict[str, list[str]] = {}
    for page, numbered in sections.items():
        text = (MODEL / f"{page}.md").read_text(encoding="utf-8")
        headings = re.findall(r"^#+ (\d+(?:\.\d+)?)\.? ", text, re.M)
        assert sorted(headings) == sorted(numbered), f"{page}.md: a numbered heading lacks a label"
        for section in numbered:
            seen.setdefault(section, []).append(page)
    assert set(seen) == SECTIONS, sorted(set(seen) ^ SECTIONS)
    assert all(len(pages) == 1 for pages in seen.values()), seen
    index = (MODEL / "index.md").read_text(encoding="utf-8")
    toctree = re.search(r"```\{toctree\}\n(.*?)```", index, re.S)
    assert toctree is not None
    listed = [line for line in toctree.group(1).splitlines() if line and not line.startswith(":")]
    assert sorted(listed) == sorted(set(sections) - {"index"})
    for page in listed:
        assert f"]({page}.md)" in index, f"index.md's contents do not link {page}.md"


def test_every_model_reference_names_an_existing_section(docgen):
    sections = _sections()
    bad, count = [], 0
    for name in _tracked():
        text = _read(name)
        for m in docgen.MODEL_REF.finditer(text):
            count += 1
            page, section = m.group("page"), m.group("section")
            line = text.count("\n", 0, m.start()) + 1
            if page not in sections:
                bad.append(f"{name}:{line}: {m.group(0)!r}: no page docs/model/{page}.md")
            elif section is not None and section not in sections[page]:
                bad.append(f"{name}:{line}: {m.group(0)!r}: {page}.md has no section {section}")
        if not name.endswith(".md"):
            continue
        for m in _LINK.finditer(text):
            file, _, fragment = m.group(2).partition("#")
            target = (ROOT / name).parent / file if file else ROOT / name
            if target.resolve().parent != MODEL or target.suffix != ".md":
                continue
            count += 1
            line = text.count("\n", 0, m.start()) + 1
            if target.stem not in sections:
                bad.append(f"{name}:{line}: link {m.group(2)} to no model page")
            elif fragment and fragment.removeprefix("model-") not in sections[target.stem]:
                bad.append(f"{name}:{line}: link {m.group(2)}: no such section there")
    assert not bad, "\n".join(bad)
    assert count > 200, count  # the scan found the references (about 270 when written)


def test_the_single_model_page_of_before_is_named_nowhere():
    found = []
    for name in _tracked():
        for i, line in enumerate(_read(name).splitlines(), 1):
            if _OLD_PAGE.search(line):
                found.append(f"{name}:{i}: {line.strip()}")
    assert not found, "name a page of docs/model/ instead:\n" + "\n".join(found)


def test_hand_written_pages_link_their_model_references(docgen):
    """A page written in Markdown links its references itself, so that they are links on the
    repository's own view of the file too; the link text names the section it leads to."""
    bad = []
    for name in _tracked():
        if not name.endswith(".md") or not (name.startswith("docs/") or "/" not in name):
            continue
        text = _prose(_read(name))
        for m in _LINK.finditer(text):
            ref = docgen.MODEL_REF.fullmatch(" ".join(m.group(1).split()))
            if ref is None:
                continue
            page, section = ref.group("page"), ref.group("section")
            want = f"model/{page}.md" + (f"#{docgen.model_label(section)}" if section else "")
            if not m.group(2).endswith(want):
                bad.append(f"{name}: [{m.group(1)}]({m.group(2)}) does not lead to {want}")
        for ref in docgen.MODEL_REF.finditer(_LINK.sub("", text)):
            bad.append(f"{name}: {ref.group(0)!r} is not a link")
    assert not bad, "\n".join(bad)


def test_each_scenario_page_names_the_sections_its_file_cites(docgen, tmp_path):
    """The file is shown as code (no links there); the page lists what it cites below it, as
    text the build links."""
    from crestrl.config import bundled_scenarios

    docgen.scenario_pages(tmp_path)
    for name in bundled_scenarios():
        page = (tmp_path / f"{name}.md").read_text(encoding="utf-8")
        text = (ROOT / "src" / "crestrl" / "configs" / f"{name}.toml").read_text(encoding="utf-8")
        cited = docgen.model_references(text)
        after = page.partition("```toml")[2].partition("\n```\n")[2]
        assert docgen.model_references(after.partition("## Every key")[0]) == cited, name


_SITE_CONF = """
import sys
sys.path.insert(0, {ext!r})
import crestrl_docs

extensions = ["myst_parser"]
exclude_patterns = ["_build"]


def setup(app):
    crestrl_docs.setup_model_references(app)
"""


# (page, section) of a reference, and the warning it gives (written apart, so that the scan
# of the repository's references above does not read these as references)
@pytest.mark.parametrize(
    ("page", "section", "fails"),
    [
        ("physics", "2.5", False),
        ("physics", "2.99", "the model pages have no section 2.99"),
        ("agents", "2.5", "section 2.5 is on docs/model/physics.md, not agents"),
        ("nowhere", None, "there is no such model page"),
    ],
)
def test_a_reference_to_a_missing_section_fails_the_build(docgen, tmp_path, page, section, fails):
    pytest.importorskip("myst_parser")
    from sphinx.application import Sphinx
    from sphinx.util.docutils import docutils_namespace

    reference = docgen.model_reference_text(page, section)

    src = tmp_path / "src"
    (src / "model").mkdir(parents=True)
    (src / "conf.py").write_text(_SITE_CONF.format(ext=str(EXT.parent)), encoding="utf-8")
    (src / "index.md").write_text(
        f"# Top\n\nA docstring's text, {reference}, as the build sees it.\n\n"
        "```{toctree}\nmodel/index\nmodel/physics\nmodel/agents\n```\n",
        encoding="utf-8",
    )
    (src / "model" / "index.md").write_text("(model-1)=\n# 1. Parameters\n", encoding="utf-8")
    (src / "model" / "physics.md").write_text(
        "# Physics\n\n(model-2.5)=\n## 2.5 Arrival\n\nText.\n", encoding="utf-8"
    )
    (src / "model" / "agents.md").write_text(
        "(model-2.9)=\n# 2.9 The agents\n\nText.\n", encoding="utf-8"
    )
    warnings = io.StringIO()
    with docutils_namespace():  # docutils' registries as they were after, for other builds
        app = Sphinx(src, src, tmp_path / "html", tmp_path / "doctrees", "html",
                     status=None, warning=warnings, freshenv=True)  # fmt: skip
        app.build()
    html = (tmp_path / "html" / "index.html").read_text(encoding="utf-8")
    if fails:
        assert fails in warnings.getvalue(), warnings.getvalue()
    else:
        assert not warnings.getvalue(), warnings.getvalue()
        assert f'href="model/physics.html#model-2-5"><span class="std std-ref">{reference}' in html


# ----------------------------------------------------------------------------- the built site


class _Links(HTMLParser):
    """The text of a page outside verbatim blocks, each piece with the link it lies in."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.stack: list[tuple[str, str | None]] = []
        self.pieces: list[tuple[str, str | None]] = []
        self.ids: set[str] = set()
        self.verbatim: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if a.get("id"):
            self.ids.add(a["id"] or "")
        if tag in ("br", "img", "hr", "meta", "link", "input", "col", "wbr", "source"):
            return
        self.stack.append((tag, a.get("href") if tag == "a" else None))

    def handle_endtag(self, tag: str) -> None:
        tags = [t for t, _ in self.stack]
        if tag in tags:
            while self.stack.pop()[0] != tag:
                pass

    def handle_data(self, data: str) -> None:
        tags = [t for t, _ in self.stack]
        if any(t in ("script", "style", "textarea") for t in tags):
            return
        if "pre" in tags:
            self.verbatim.append(data)
            return
        href = next((h for t, h in reversed(self.stack) if t == "a"), None)
        self.pieces.append((data, href))


def _parsed(page: Path) -> _Links:
    parser = _Links()
    parser.feed(page.read_text(encoding="utf-8"))
    return parser


def test_built_pages_link_every_model_reference(docgen, site):
    """On every built page each text ``docs/model/PAGE.md N.M`` outside code blocks is a link
    to that section's anchor on that page, and the anchor exists there."""
    bad, count, ids = [], 0, {}
    for page in sorted(site.rglob("*.html")):
        rel = page.relative_to(site)
        if {"_static", "_sources", "_images", "_downloads"} & set(rel.parts):
            continue
        parsed = _parsed(page)
        for m in docgen.MODEL_REF.finditer("".join(t for t, h in parsed.pieces if h is None)):
            bad.append(f"{rel}: {' '.join(m.group(0).split())!r} is not a link")
        for text, href in parsed.pieces:
            m = docgen.MODEL_REF.fullmatch(" ".join(text.split()))
            if m is None or href is None:
                continue
            count += 1
            file, _, anchor = href.partition("#")
            target = (page.parent / file).resolve()
            want = site / "model" / f"{m.group('page')}.html"
            section = m.group("section")
            if target != want.resolve():
                bad.append(f"{rel}: {text!r} links {href}, not {want.relative_to(site)}")
                continue
            if section is None:
                continue
            if anchor != "model-" + section.replace(".", "-"):
                bad.append(f"{rel}: {text!r} links #{anchor}")
            if target not in ids:
                ids[target] = _parsed(target).ids
            if anchor not in ids[target]:
                bad.append(f"{rel}: {text!r}: no #{anchor} in {want.relative_to(site)}")
    assert not bad, "\n".join(bad[:40])
    assert count > 200, count  # the config docs alone give about 20 on each scenario page


def test_built_scenario_pages_link_what_their_files_cite(docgen, site):
    for page in sorted((site / "generated" / "scenarios").glob("*.html")):
        parsed = _parsed(page)
        cited = docgen.model_references("".join(parsed.verbatim))
        linked = {
            (m.group("page"), m.group("section"))
            for text, href in parsed.pieces
            if href and (m := docgen.MODEL_REF.fullmatch(" ".join(text.split())))
        }
        assert set(cited) <= linked, f"{page.name}: {sorted(set(cited) - linked)}"
