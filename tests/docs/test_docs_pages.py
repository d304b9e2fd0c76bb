"""The generated docs pages against the code: one page per bundled scenario with every config
key, one per environment with every constructor option and registered id, one API page per
public module, and a docstring on every public name (the docs build fails without one)."""

from __future__ import annotations

import dataclasses
import inspect
import re
from pathlib import Path

import gymnasium
import pytest

import crestrl.envs
from crestrl.config import EnvConfig, bundled_scenarios, field_docs
from crestrl.envs._common import SHORTCUTS

EXT = Path(__file__).resolve().parents[2] / "docs" / "_ext" / "crestrl_docs.py"


@pytest.fixture(scope="module")
def pages(docgen, tmp_path_factory):
    out = tmp_path_factory.mktemp("generated")
    docgen.generate(out)
    return out


def test_one_page_per_bundled_scenario_with_every_key(pages):
    names = {p.stem for p in (pages / "scenarios").glob("*.md")} - {"index"}
    assert names == set(bundled_scenarios())
    index = (pages / "scenarios" / "index.md").read_text()
    keys = field_docs()
    for name in names:
        text = (pages / "scenarios" / f"{name}.md").read_text()
        assert f"crestrl/configs/{name}.toml" in text and f"[`{name}`]({name}.md)" in index
        missing = [k for k in keys if f"| `{k}` |" not in text]
        assert not missing, f"{name}: keys without a row: {missing}"


def _env_classes() -> set[str]:
    out = set()
    for name in crestrl.envs.__all__:
        obj = getattr(crestrl.envs, name)
        if inspect.isclass(obj) and callable(getattr(obj, "step", None)):
            out.add(f"crestrl.envs.{name}")
    return out


def test_every_env_has_a_page_with_every_option_and_id(docgen, pages):
    assert {p.obj for p in docgen.ENV_PAGES} == _env_classes()
    texts = {}
    for page in docgen.ENV_PAGES:
        text = (pages / "envs" / f"{page.slug}.md").read_text()
        texts[page.slug] = text
        options = docgen.env_options(page)
        assert options, page.obj
        for option in options:
            assert f"| `{option}` |" in text or f"| `**{option}` |" in text, (page.obj, option)
        for field in dataclasses.fields(EnvConfig):
            assert f"| `env.{field.name}` |" in text, (page.obj, field.name)
        for shortcut, (section, key) in SHORTCUTS.items():
            if shortcut in options:
                assert f"Shortcut for `{section}.{key}`" in text, (page.obj, shortcut)
    ids = [i for i in gymnasium.registry if i.startswith("crestrl/")]
    assert ids
    for env_id in ids:
        assert any(f"`{env_id}`" in t for t in texts.values()), env_id
    assert "keep_arrived" in docgen.env_options(docgen.ENV_PAGES[2])


def test_an_undocumented_option_fails_the_generation(docgen, tmp_path, monkeypatch):
    monkeypatch.setattr(docgen, "ARG_DOCS", {})
    monkeypatch.setattr(docgen, "docstring_args", lambda obj: {})
    with pytest.raises(ValueError, match="argument 'config' is documented neither"):
        docgen.env_pages(tmp_path)


def test_one_api_page_per_public_module(docgen, pages):
    modules = set(docgen.public_modules())
    assert {"crestrl.config", "crestrl.envs", "crestrl.world", "crestrl.io.trajectory"} <= modules
    assert not any("._" in m for m in modules)
    assert {p.stem for p in (pages / "api").glob("*.md")} - {"index"} == modules
    config_page = (pages / "api" / "crestrl.config.md").read_text()
    assert ".. autoclass:: crestrl.config.Config" in config_page
    # documented once, at the shortest public path
    world_pages = [
        p
        for p in (pages / "api").glob("*.md")
        if "autoclass:: crestrl.world.World\n" in p.read_text()
        or "autoclass:: crestrl.world.world.World\n" in p.read_text()
    ]
    assert [p.stem for p in world_pages] == ["crestrl.world"]


def test_every_public_name_has_a_docstring(docgen):
    assert docgen.missing_docstrings() == []


def test_every_module_page_accounts_for_its_public_names(docgen, pages):
    """A name of a module's ``__all__`` is documented on its page or named there, with a link
    to the page that documents it (the module users import it from); no page is a bare
    summary, and a package's page lists its modules."""
    for module in docgen.public_modules():
        text = (pages / "api" / f"{module}.md").read_text()
        for name in docgen.public_names(module):
            if f"{module}.{name}" in docgen.public_modules():
                assert f"{{py:mod}}`{module}.{name}`" in text, (module, name)
                continue
            documented = f":: {module}.{name}\n" in text
            pointed = re.search(rf"\| \{{py:\w+\}}`{re.escape(name)} <crestrl\.[\w.]+>` \|", text)
            assert documented or pointed, (module, name)
    world = (pages / "api" / "crestrl.world.world.md").read_text()
    assert "{py:class}`World <crestrl.world.World>` | {py:mod}`crestrl.world`" in world


def test_the_tutorials_are_ordered_by_topic(docgen):
    """Every tutorial has its place in the gallery's order (a new one would land last)."""
    scripts = {p.name for p in (EXT.parents[1] / "tutorials").glob("*.py")}
    assert scripts == set(docgen.TUTORIAL_ORDER)
    ranked = sorted(scripts, key=docgen.tutorial_order)
    assert ranked[0] == "tutorial_01_simulate.py" and ranked[-1] == "clients_sb3_torchrl.py"
