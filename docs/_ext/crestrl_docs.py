"""The generated pages of the crestrl docs, and the build's checks.

Pages written at build time into ``docs/generated/`` (never committed), from the code itself so
that they cannot drift from it:

* one page per bundled scenario (``crestrl/configs/*.toml``): the file and every config key with
  its value there, its default and its meaning (the field docs of :mod:`crestrl.config`);
* one page per environment: its docstring, its constructor arguments, the config keys it reads,
  and the spaces of every bundled scenario it accepts;
* one API page per public module, with one autodoc directive per public name (the module's
  ``__all__``), each documented once, where its shortest public path puts it.

Checks (Sphinx warnings, which ``make docs`` turns into errors): a public module, class,
function, method or constant without a docstring; a reference into ``crestrl`` that resolves to
nothing. References to the long path of a re-exported name (``crestrl.world.world.World``)
resolve to where it is documented (``crestrl.world.World``).

References to the model pages, written as text (``docs/model/PAGE.md N.M`` in a docstring, a
comment of a scenario file or a config field's doc, so that a reader of a terminal finds the
section), become links to that section on every page (:class:`ModelReferences`); one to a page
or section that does not exist fails the build.

The terms of the glossary (``docs/glossary.md``, the one list of them) become links to their
entries where a page first uses each in its prose, as ``{term}`` links them
(:class:`GlossaryLinks`; not on the glossary itself nor the API pages).

:func:`generate` needs no Sphinx; the tests call it to compare the pages with the code.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import importlib
import inspect
import pkgutil
import re
import shutil
import tomllib
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

PACKAGE = "crestrl"

# ----------------------------------------------------------------------------- public names


@functools.cache
def public_modules() -> list[str]:
    """Every importable module of crestrl whose dotted name has no part starting with '_'."""
    pkg = importlib.import_module(PACKAGE)
    names = [PACKAGE]
    for info in pkgutil.walk_packages(pkg.__path__, prefix=f"{PACKAGE}."):
        if any(part.startswith("_") for part in info.name.split(".")):
            continue
        names.append(info.name)
    return sorted(names)


@functools.cache
def _defined_names(module: str) -> dict[str, tuple[str, str]]:
    """Top-level names of a module's source: ``name -> (module, name)`` where it is defined,
    following ``from X import name`` to the module that assigns it."""
    mod = importlib.import_module(module)
    try:
        source = inspect.getsource(mod)
    except (OSError, TypeError):
        return {}
    out: dict[str, tuple[str, str]] = {}
    for node in ast.parse(source).body:
        targets: list[ast.expr] = []
        if isinstance(node, ast.Assign):
            targets = list(node.targets)
        elif isinstance(node, ast.AnnAssign):
            targets = [node.target]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for alias in node.names:
                out[alias.asname or alias.name] = (node.module, alias.name)
            continue
        for t in targets:
            if isinstance(t, ast.Name):
                out[t.id] = (module, t.id)
    return out


def data_origin(module: str, name: str, _depth: int = 0) -> tuple[str, str]:
    """The ``(module, name)`` that assigns a module-level constant, through re-exports."""
    where = _defined_names(module).get(name, (module, name))
    if where == (module, name) or _depth > 10 or not where[0].startswith(PACKAGE):
        return where
    return data_origin(*where, _depth=_depth + 1)


def _is_code(obj: Any) -> bool:
    """A class or function (numba's compiled functions included, by their ``py_func``)."""
    return (
        inspect.isclass(obj)
        or inspect.isfunction(obj)
        or inspect.isbuiltin(obj)
        or inspect.isfunction(getattr(obj, "py_func", None))
        or (callable(obj) and inspect.isfunction(inspect.unwrap(obj)))
    )


@dataclass(frozen=True)
class Entry:
    """One public name, documented once: at ``module`` as ``name``; ``kind`` is the autodoc
    directive (class, function or data)."""

    module: str
    name: str
    kind: str

    @property
    def target(self) -> str:
        return f"{self.module}.{self.name}"


@functools.cache
def public_names(module: str) -> list[str]:
    """A module's ``__all__``; without one, its classes and functions not starting with '_',
    and its constants with a ``#:`` comment, in source order."""
    mod = importlib.import_module(module)
    if hasattr(mod, "__all__"):
        return list(mod.__all__)
    defined = _defined_names(module)
    names = []
    for name, where in defined.items():
        if name.startswith("_") or where[0] != module:
            continue
        names.append(name)
    for name, obj in vars(mod).items():
        if (
            not name.startswith("_")
            and _is_code(obj)
            and getattr(obj, "__module__", None) == module
            and name not in names
        ):
            names.append(name)
    documented = documented_constants(module)
    return [n for n in names if _is_code(getattr(mod, n, None)) or n in documented]


@functools.cache
def documented_constants(module: str) -> frozenset[str]:
    """Top-level names of a module assigned just below a ``#:`` comment or followed by a
    docstring (the two forms autodoc reads), without importing Sphinx."""
    try:
        source = inspect.getsource(importlib.import_module(module))
    except (OSError, TypeError):
        return frozenset()
    lines = source.splitlines()
    body = ast.parse(source).body
    out = set()
    for i, node in enumerate(body):
        if isinstance(node, ast.Assign):
            targets = [t for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            targets = [node.target]
        else:
            continue
        above = lines[node.lineno - 2].strip() if node.lineno >= 2 else ""
        nxt = body[i + 1] if i + 1 < len(body) else None
        after = (
            isinstance(nxt, ast.Expr)
            and isinstance(nxt.value, ast.Constant)
            and isinstance(nxt.value.value, str)
        )
        if above.startswith("#:") or after:
            out.update(t.id for t in targets)
    return frozenset(out)


@functools.cache
def public_entries() -> dict[str, list[Entry]]:
    """``module -> entries`` it documents: each name of an ``__all__`` goes to the shortest
    public module listing it (for a class or function) or to the module assigning it (data)."""
    modules = public_modules()
    seen_code: dict[int, Entry] = {}
    seen_data: dict[tuple[str, str], Entry] = {}
    for module in sorted(modules, key=lambda m: (m.count("."), m)):
        mod = importlib.import_module(module)
        for name in public_names(module):
            obj = getattr(mod, name)
            if inspect.ismodule(obj) or f"{module}.{name}" in modules:
                continue  # a name that is also a submodule's is documented in that module
            if _is_code(obj):
                if id(obj) not in seen_code:
                    kind = "class" if inspect.isclass(obj) else "function"
                    seen_code[id(obj)] = Entry(module, name, kind)
            else:
                origin = data_origin(module, name)
                if origin not in seen_data and origin[0] in modules:
                    seen_data[origin] = Entry(origin[0], origin[1], "data")
    out: dict[str, list[Entry]] = {m: [] for m in modules}
    for e in [*seen_code.values(), *seen_data.values()]:
        out[e.module].append(e)
    for m in out:
        order = public_names(m)
        out[m].sort(key=lambda e: order.index(e.name) if e.name in order else len(order))
    return out


@functools.cache
def canonical_target(target: str) -> str | None:
    """Where the crestrl object named by ``target`` is documented, or None if it names none.

    ``crestrl.world.world.World`` -> ``crestrl.world.World``; attributes follow their class.
    """
    parts = target.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        module, rest = ".".join(parts[:cut]), parts[cut:]
        break
    else:
        return None
    if not rest:
        return module
    try:
        head = getattr(obj, rest[0])
    except AttributeError:
        return None
    if not _is_code(head):
        origin = data_origin(module, rest[0])
        return ".".join([*origin, *rest[1:]])
    for entries in public_entries().values():
        for e in entries:
            if e.kind != "data" and getattr(importlib.import_module(e.module), e.name) is head:
                return ".".join([e.target, *rest[1:]])
    return None


def _own_doc(obj: Any) -> str:
    doc = obj.__dict__.get("__doc__") if inspect.isclass(obj) else getattr(obj, "__doc__", None)
    doc = (doc or "").strip()
    if (
        inspect.isclass(obj)
        and dataclasses.is_dataclass(obj)
        and doc.startswith(f"{obj.__name__}(")
    ):
        return ""  # the signature dataclasses write when a class has no docstring
    return doc


def missing_docstrings() -> list[str]:
    """Public modules, classes, functions, methods and constants without a docstring."""
    missing: list[str] = []
    for module, entries in public_entries().items():
        mod = importlib.import_module(module)
        if not (mod.__doc__ or "").strip():
            missing.append(f"module {module}")
        for e in entries:
            obj = getattr(mod, e.name)
            if e.kind == "data":
                if e.name not in documented_constants(module):
                    missing.append(f"constant {e.target} (give it a '#:' comment)")
                continue
            if not _own_doc(obj):
                missing.append(f"{e.kind} {e.target}")
            if inspect.isclass(obj):
                for name, member in _public_members(obj):
                    if not (inspect.getdoc(getattr(obj, name)) or "").strip():
                        missing.append(f"member {e.target}.{name}")
                    del member
    return missing


def _public_members(cls: type) -> Iterator[tuple[str, Any]]:
    for name, member in vars(cls).items():
        if name.startswith("_"):
            continue
        if isinstance(member, staticmethod | classmethod | property) or inspect.isfunction(member):
            yield name, member


# ----------------------------------------------------------------------------- model references

#: A reference to the model pages as text: ``docs/model/PAGE.md`` and, usually, the number of
#: one of its sections (``docs/model/physics.md 2.5``; ``docs/model/index.md 1`` for part 1).
#: Each numbered section carries the label ``model-N.M`` (:func:`model_label`).
MODEL_REF = re.compile(
    r"docs/model/(?P<page>[a-z0-9][a-z0-9-]*)\.md"
    r"(?:(?:[ \t]+|[ \t]*\n[ \t]*)(?P<section>\d+(?:\.\d+)?)(?!\d))?"
)


def model_label(section: str) -> str:
    """The label of a numbered section of the model pages, as ``(model-2.5)=`` sets it."""
    return f"model-{section}"


def model_references(text: str) -> list[tuple[str, str | None]]:
    """The ``(page, section)`` of every model reference in ``text``, in order, each once
    (``section`` None for a bare page)."""
    out: list[tuple[str, str | None]] = []
    for m in MODEL_REF.finditer(text):
        ref = (m.group("page"), m.group("section"))
        if ref not in out:
            out.append(ref)
    return out


def model_reference_text(page: str, section: str | None) -> str:
    """A model reference written out, ``docs/model/PAGE.md N.M``."""
    return f"docs/model/{page}.md" + (f" {section}" if section else "")


# ----------------------------------------------------------------------------- markdown helpers


def md_escape(text: str) -> str:
    """Text for one cell of a Markdown table."""
    return text.replace("|", "\\|").replace("\n", " ")


def rst_roles_to_myst(text: str) -> str:
    """``:class:`x``` (reST, as in docstrings) as MyST's ``{class}`x```."""
    return re.sub(r":(\w+):`([^`]+)`", r"{py:\1}`\2`", text)


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, tuple | list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return repr(v)


def _code(v: Any) -> str:
    text = _value(v)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"`{md_escape(text)}`"


def config_rows(cfg: Any, default: Any, prefix: str = "") -> Iterator[tuple[str, Any, Any]]:
    """``(section.key, value, default)`` of every leaf of a config, in declaration order."""
    for f in dataclasses.fields(cfg):
        value, dflt = getattr(cfg, f.name), getattr(default, f.name)
        if dataclasses.is_dataclass(value):
            yield from config_rows(value, dflt, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", value, dflt


def _features(features: tuple[str, ...]) -> str:
    """Observed features with the bounds of their components, e.g. ``position [-0.5, 0.5]``."""
    from crestrl.envs import task

    out = []
    for f in features:
        low, high = task.feature_bounds([f])
        out.append(f"{f} [{low.min():g}, {high.max():g}]")
    return ", ".join(out)


def _write(path: Path, text: str, written: list[Path]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")
    written.append(path)


# ----------------------------------------------------------------------------- scenarios


def scenario_pages(out: Path) -> list[Path]:
    """One page per bundled scenario and an index; returns the paths written."""
    from importlib import resources

    from crestrl.config import Config, bundled_scenarios, field_docs, load_config
    from crestrl.envs import task

    docs, default = field_docs(), Config()
    written: list[Path] = []
    index = [
        "# Scenarios\n",
        "Every bundled scenario, generated from its file in `crestrl/configs/` and the field "
        "docs of {py:mod}`crestrl.config`. Give the name wherever a `CONFIG` is asked for "
        '(`crestrl simulate NAME`, `load_config("NAME")`, `parallel_env("NAME")`); '
        "{doc}`the last tutorial </generated/tutorials/tutorial_05_scenario>` shows how to "
        "write your own.\n",
        "| scenario | NC cells | what it models |",
        "|---|---|---|",
    ]
    for name in bundled_scenarios():
        text = (resources.files(PACKAGE) / "configs" / f"{name}.toml").read_text("utf-8")
        raw = tomllib.loads(text)
        cfg = load_config(name)
        given = {
            f"{s}.{k}" if isinstance(v, dict) else s
            for s, t in raw.items()
            for k, v in (t.items() if isinstance(t, dict) else [(s, t)])
        }
        groups = task.feature_groups(cfg)
        dim = task.action_dim(cfg.env.action)
        lines = [
            f"# `{name}`\n",
            f"{cfg.scenario.description}\n",
            f"{cfg.leaders.count} leader(s), {cfg.followers.count} follower(s), "
            f"{len(cfg.placode_positions())} placode cell(s); C3a "
            f"{'on' if cfg.c3a.enabled else 'off'}; episodes of at most "
            f"{cfg.episode.max_steps} steps.\n",
            "```sh",
            f"crestrl scenarios --show {name}      # the resolved config below, as TOML",
            f"crestrl simulate {name} --episodes 10 --out runs/{name}",
            "```\n",
            "## Spaces of its environments\n",
            "| agent group | cells | observation (float32 Box) | action |",
            "|---|---|---|---|",
        ]
        for g in groups:
            lines.append(
                f"| `{g.name}` | {g.count} | {_features(g.features)}: shape ({g.dim},) "
                f"| `{cfg.env.action}`: Box(-1, 1, ({dim},)) |"
            )
        env_page = "single-leader" if cfg.n_cells == 1 else "cells-parallel"
        lines += [
            "",
            f"See [the environment page](../envs/{env_page}.md) for what they mean.\n",
            "## The file\n",
            f"`crestrl/configs/{name}.toml`; every key it does not set keeps its default.\n",
            "```toml",
            text.rstrip(),
            "```\n",
        ]
        cited = model_references(text)
        if cited:
            lines.append(
                "The file cites "
                + ", ".join(model_reference_text(*ref) for ref in cited)
                + " (the sections of the model that give the reasons).\n"
            )
        lines += [
            "## Every key\n",
            "Bold: set by the file (values differing from the default only by the file's "
            "choice of another section default are also bold).\n",
            "| key | value here | default | meaning |",
            "|---|---|---|---|",
        ]
        for key, value, dflt in config_rows(cfg, default):
            shown = _code(value)
            if key in given or value != dflt:
                shown = f"**{shown}**"
            lines.append(f"| `{key}` | {shown} | {_code(dflt)} | {md_escape(docs.get(key, ''))} |")
        _write(out / f"{name}.md", "\n".join(lines) + "\n", written)
        index.append(
            f"| [`{name}`]({name}.md) | {cfg.n_cells} | {md_escape(cfg.scenario.description)} |"
        )
    index += ["", "```{toctree}", ":hidden:", "", *bundled_scenarios(), "```", ""]
    _write(out / "index.md", "\n".join(index), written)
    return written


# ----------------------------------------------------------------------------- environments


@dataclass(frozen=True)
class EnvPage:
    """One environment page: ``obj`` the class, ``make`` how it is built, ``ids`` the Gymnasium
    ids registered for it, ``factory`` a function building it (documented beside it)."""

    slug: str
    title: str
    obj: str
    make: str
    ids: tuple[str, ...] = ()
    factory: str = ""
    single_cell: bool | None = None


ENV_PAGES = (
    EnvPage(
        "single-leader",
        "Gymnasium: crestrl/SingleLeader-v0",
        "crestrl.envs.SingleLeaderEnv",
        'gymnasium.make("crestrl/SingleLeader-v0")',
        ids=("crestrl/SingleLeader-v0",),
        single_cell=True,
    ),
    EnvPage(
        "single-leader-vector",
        "Gymnasium vector env: crestrl/SingleLeader-v0 batched",
        "crestrl.envs.SingleLeaderVectorEnv",
        'gymnasium.make_vec("crestrl/SingleLeader-v0", num_envs=64, '
        'vectorization_mode="vector_entry_point")',
        ids=("crestrl/SingleLeader-v0",),
        single_cell=True,
    ),
    EnvPage(
        "cells-parallel",
        "PettingZoo: every cell an agent",
        "crestrl.envs.CellsParallelEnv",
        'crestrl.envs.parallel_env("leaders_coa")',
        factory="crestrl.envs.parallel_env",
        single_cell=False,
    ),
    EnvPage(
        "batch",
        "BatchEnv: the native batched view",
        "crestrl.envs.BatchEnv",
        'crestrl.envs.BatchEnv(load_config("leaders_coa"), 64)',
    ),
)

#: Meaning of the constructor arguments that are not config shortcuts.
ARG_DOCS = {
    "config": "A {py:class}`~crestrl.config.Config`, a mapping of its sections, a TOML path or "
    "a bundled scenario name (see [the scenarios](../scenarios/index.md)).",
    "scenario_or_config": "As `config`.",
    "overrides": "`section.key=value` strings, as `crestrl --set`; applied before the shortcuts.",
    "render_mode": "None or one of `metadata['render_modes']`.",
    "keep_arrived": "Keep arrived agents in `agents` until the episode ends (black death).",
    "num_envs": "Number of boxes stepped together.",
    "n_worlds": "Number of boxes B stepped together.",
    "autoreset_mode": "`AutoresetMode.NEXT_STEP` or `AutoresetMode.SAME_STEP` (or their "
    "values); see above.",
    "shortcuts": "Keyword shortcuts for config keys: `max_steps`, `observation`, `action`, "
    "`action_repeat` (table below).",
}


def _resolve(dotted: str) -> Any:
    module, _, name = dotted.rpartition(".")
    return getattr(importlib.import_module(module), name)


def env_options(page: EnvPage) -> list[str]:
    """The constructor arguments of a page's env (and of its factory), in order."""
    names: list[str] = []
    for dotted in filter(None, (page.obj, page.factory)):
        for p in inspect.signature(_resolve(dotted)).parameters.values():
            if p.name != "self" and p.name not in names:
                names.append(p.name)
    return names


def docstring_args(obj: Any) -> dict[str, str]:
    """The ``Args:`` section of a Google-style docstring, ``name -> text``."""
    doc = inspect.cleandoc(_own_doc(obj))
    out: dict[str, str] = {}
    inside, current = False, ""
    for line in doc.splitlines():
        if line.strip() == "Args:":
            inside = True
            continue
        if not inside:
            continue
        item = re.match(r"^ {4}(\w+): (.*)$", line)
        if item:
            current = item.group(1)
            out[current] = item.group(2)
        elif line.startswith("      ") and current:
            out[current] += " " + line.strip()
        elif line.strip():
            break
    return out


def _docstring_markdown(obj: Any) -> str:
    """A docstring as the Markdown of a generated page. A wrapped line that starts with ``>``
    (``x\n> 0``) would open a block quote there, so its ``>`` is escaped."""
    doc = inspect.cleandoc(_own_doc(obj))
    doc = re.sub(r"(?m)^(\s*)>", r"\1\\>", doc)
    first, _, rest = doc.partition("\n")
    return rst_roles_to_myst(f"{first}\n{rest}").strip()


def env_pages(out: Path) -> list[Path]:
    """One page per environment and an index; returns the paths written."""
    from crestrl.config import Config, EnvConfig, bundled_scenarios, field_docs, load_config
    from crestrl.envs import task
    from crestrl.envs._common import SHORTCUTS

    docs, default = field_docs(), Config()
    written: list[Path] = []
    index = [
        "# Environments\n",
        "Generated from the env classes' docstrings and signatures and the config field docs. "
        "All of them wrap one {py:class}`crestrl.world.World` and share "
        "{py:mod}`crestrl.envs.task` (observations, actions, rewards).\n",
        "| environment | built by |",
        "|---|---|",
    ]
    for page in ENV_PAGES:
        cls = _resolve(page.obj)
        lines = [f"# {page.title}\n", "```python", page.make, "```\n"]
        if page.ids:
            lines.append("Registered Gymnasium id(s): " + ", ".join(f"`{i}`" for i in page.ids))
            lines.append("")
        lines += [f"Class: {{py:class}}`{page.obj}`.\n", _docstring_markdown(cls), ""]
        if page.factory:
            lines += [
                f"### `{page.factory.rpartition('.')[2]}()`\n",
                _docstring_markdown(_resolve(page.factory)),
                "",
            ]
        lines += ["## Every option\n", "| argument | default | meaning |", "|---|---|---|"]
        params: dict[str, inspect.Parameter] = {}
        documented: dict[str, str] = {}
        for dotted in filter(None, (page.obj, page.factory)):
            documented = {**docstring_args(_resolve(dotted)), **documented}
            for p in inspect.signature(_resolve(dotted)).parameters.values():
                params.setdefault(p.name, p)
        for name in env_options(page):
            p = params[name]
            if name in SHORTCUTS:
                section, key = SHORTCUTS[name]
                meaning = f"Shortcut for `{section}.{key}`: {docs[f'{section}.{key}']}"
            elif name in documented:
                meaning = rst_roles_to_myst(documented[name])
            elif name in ARG_DOCS:
                meaning = ARG_DOCS[name]
            else:
                raise ValueError(
                    f"{page.obj}: argument {name!r} is documented neither in its docstring's "
                    "Args: section nor in ARG_DOCS"
                )
            dflt = "" if p.default is inspect.Parameter.empty else _code(p.default)
            if p.kind is inspect.Parameter.VAR_KEYWORD:
                name, dflt = f"**{name}", ""
            lines.append(f"| `{md_escape(name)}` | {dflt} | {md_escape(meaning)} |")
        lines += [
            "",
            "### Config keys it reads\n",
            "Set them in the scenario TOML, with `overrides=['section.key=value']` or, where "
            "there is one, with the shortcut above.\n",
            "| key | default | meaning |",
            "|---|---|---|",
        ]
        for f in dataclasses.fields(EnvConfig):
            lines.append(
                f"| `env.{f.name}` | {_code(getattr(default.env, f.name))} | "
                f"{md_escape(docs['env.' + f.name])} |"
            )
        for key in ("episode.max_steps", "arrival.rule", "arrival.required"):
            if key in docs:
                section, k = key.split(".")
                value = getattr(getattr(default, section), k)
                lines.append(f"| `{key}` | {_code(value)} | {md_escape(docs[key])} |")
        for kind in ("leaders", "followers"):
            lines.append(
                f"| `{kind}.w_local` | {_code(getattr(default, kind).w_local)} | "
                f"{md_escape(docs[kind + '.w_local'])} |"
            )
        lines += [
            "",
            "## Spaces of the bundled scenarios\n",
            "| scenario | agent group | cells | observation (float32 Box) | action |",
            "|---|---|---|---|---|",
        ]
        for name in bundled_scenarios():
            cfg = load_config(name)
            if page.single_cell is not None and (cfg.n_cells == 1) != page.single_cell:
                continue
            dim = task.action_dim(cfg.env.action)
            for g in task.feature_groups(cfg):
                lines.append(
                    f"| [`{name}`](../scenarios/{name}.md) | `{g.name}` | {g.count} | "
                    f"{_features(g.features)}: ({g.dim},) | "
                    f"`{cfg.env.action}`: Box(-1, 1, ({dim},)) |"
                )
        _write(out / f"{page.slug}.md", "\n".join(lines) + "\n", written)
        index.append(f"| [{page.title}]({page.slug}.md) | `{md_escape(page.make)}` |")
    index += ["", "```{toctree}", ":hidden:", "", *(p.slug for p in ENV_PAGES), "```", ""]
    _write(out / "index.md", "\n".join(index), written)
    return written


# ----------------------------------------------------------------------------- API reference


def api_pages(out: Path) -> list[Path]:
    """One autodoc page per public module and an index; returns the paths written."""
    written: list[Path] = []
    entries = public_entries()
    index = [
        "# API reference\n",
        "Generated from the docstrings of every public module (each name of a module's "
        "`__all__` is documented once, under its shortest public path).\n",
        "```{toctree}",
        ":maxdepth: 1",
        "",
        *entries,
        "```",
        "",
    ]
    for module, items in entries.items():
        lines = [f"# `{module}`\n", "```{eval-rst}", f".. automodule:: {module}", ""]
        for e in items:
            options = "   :members:\n" if e.kind == "class" else ""
            if e.kind == "data" and isinstance(_named(e.target), Path):
                options = "   :no-value:\n"  # an install path: the builder's, not the reader's
            lines.append(f".. auto{e.kind}:: {e.target}\n{options}")
        lines += ["```", ""]
        lines += documented_elsewhere(module, items)
        lines += submodule_table(module)
        _write(out / f"{module}.md", "\n".join(lines), written)
    _write(out / "index.md", "\n".join(index), written)
    return written


def _summary(obj: Any, module: str = "", name: str = "") -> str:
    """The first sentence of an object's docstring (of a constant's ``#:`` comment), as the
    Markdown of one table cell."""
    if _is_code(obj) or inspect.ismodule(obj):
        text = _own_doc(obj)
    else:
        text = _constant_comment(module, name)
    para = " ".join(inspect.cleandoc(text).split("\n\n")[0].split())
    m = re.match(r"(.+?[.!?])(\s+[A-Z(`]|$)", para)  # not at "e.g. each"
    first = m.group(1) if m else para
    return md_escape(rst_roles_to_myst(first.replace("``", "`")))


def _constant_comment(module: str, name: str) -> str:
    """The ``#:`` comment above a module-level constant (empty when it has none)."""
    try:
        source = inspect.getsource(importlib.import_module(module))
    except (OSError, TypeError):
        return ""
    lines = source.splitlines()
    for node in ast.parse(source).body:
        targets = node.targets if isinstance(node, ast.Assign) else []
        if isinstance(node, ast.AnnAssign):
            targets = [node.target]
        if any(isinstance(t, ast.Name) and t.id == name for t in targets):
            comment = []
            i = node.lineno - 2
            while i >= 0 and lines[i].strip().startswith("#:"):
                comment.insert(0, lines[i].strip()[2:].strip())
                i -= 1
            return " ".join(comment)
    return ""


def documented_elsewhere(module: str, items: list[Entry]) -> list[str]:
    """The Markdown section of a module page that names, with a link and a summary, the public
    names of the module documented on another page (the one of the module users import them
    from), so that no module page leaves its names unaccounted for."""
    here = {e.name for e in items}
    mod = importlib.import_module(module)
    rows = []
    for name in public_names(module):
        if name in here or f"{module}.{name}" in public_modules():
            continue
        obj = getattr(mod, name, None)
        target = canonical_target(f"{module}.{name}")
        if target is None or target == f"{module}.{name}":
            continue
        role = "class" if inspect.isclass(obj) else "func" if _is_code(obj) else "data"
        where = target.rpartition(".")[0]
        origin = data_origin(module, name) if role == "data" else (module, name)
        rows.append(
            f"| {{py:{role}}}`{name} <{target}>` | {{py:mod}}`{where}` | {_summary(obj, *origin)} |"
        )
    if not rows:
        return []
    return [
        "## Documented on another page\n",
        f"These public names of `{module}` are documented once, on the page of the module "
        "you import them from:\n",
        "| name | documented in | summary |",
        "|---|---|---|",
        *rows,
        "",
    ]


def submodule_table(module: str) -> list[str]:
    """The Markdown table of a package page listing its public submodules with a summary."""
    children = [
        m
        for m in public_modules()
        if m.startswith(module + ".") and "." not in m[len(module) + 1 :]
    ]
    if not children:
        return []
    rows = [f"| {{py:mod}}`{m}` | {_summary(importlib.import_module(m))} |" for m in children]
    return ["## Modules\n", "| module | summary |", "|---|---|", *rows, ""]


def _named(target: str) -> Any:
    """The object ``module.name`` names."""
    module, _, name = target.rpartition(".")
    return getattr(importlib.import_module(module), name)


#: The tutorials in the order of their topics (sphinx-gallery's ``within_subsection_order``):
#: the model (run it, your own scenario, the collective cases), then learning (train,
#: compare, your own learner). A tutorial not listed comes last, by file name.
TUTORIAL_ORDER = (
    "tutorial_01_simulate.py",
    "tutorial_05_scenario.py",
    "tutorial_03_collective.py",
    "tutorial_02_train.py",
    "tutorial_04_compare.py",
    "clients_sb3_torchrl.py",
)


def tutorial_order(filename: str) -> tuple[int, str]:
    """The sort key of a tutorial file: its place in :data:`TUTORIAL_ORDER`."""
    name = Path(filename).name
    rank = TUTORIAL_ORDER.index(name) if name in TUTORIAL_ORDER else len(TUTORIAL_ORDER)
    return rank, name


def generate(out: Path) -> list[Path]:
    """Write every generated page under ``out``; remove stale ones; return the pages."""
    written = [
        *scenario_pages(out / "scenarios"),
        *env_pages(out / "envs"),
        *api_pages(out / "api"),
    ]
    keep = {p.resolve() for p in written}
    for old in out.rglob("*.md"):
        if old.resolve() not in keep:
            old.unlink()
    return written


# ----------------------------------------------------------------------------- Sphinx


def escape_bars(line: str) -> str:
    """``|x|`` (an absolute value in a docstring) escaped, so reST does not read a substitution;
    literals and table rows stay as they are."""
    if line.lstrip().startswith("|"):
        return line
    parts = re.split(r"(``.*?``)", line)
    return "".join(p if p.startswith("``") else p.replace("|", "\\|") for p in parts)


def rst_text(text: str) -> str:
    """Plain text (a config field's doc) safe inside reST."""
    return text.replace("\\", "\\\\").replace("*", "\\*").replace("|", "\\|")


def unkept_links(text: str, folder: Path) -> str:
    """Links of a kept results page to files the repository does not keep (the large GIFs a
    report links) as plain text saying so; every other link stays and is checked."""

    def replace(m: re.Match[str]) -> str:
        target = m.group(2)
        file = target.partition("#")[0]
        if re.match(r"^[a-z]+:", target) or target.startswith("#") or (folder / file).exists():
            return m.group(0)
        return f"{m.group(1)} (not kept in the repository)"

    return re.sub(r"(?<!!)\[([^\]]+)\]\(([^)\s]+)\)", replace, text)


# An inline literal glued to the text around it, as budget_study's ``m`` followed by "x" or
# mapping's "..``high``": reST starts a literal only after a space or an opening mark and ends it
# only before a space or a punctuation mark, so the page would show the backticks as typed.
_LITERAL = re.compile(r"``[^`\s](?:[^`]*?[^`\s])?``")
_MAY_PRECEDE = set(" \t-:/'\"<([{")
_MAY_FOLLOW = set(" \t-.,:;!?\\/'\")]}>")


def glued_literals(line: str) -> str:
    """Inline literals glued to the text before or after them, set off by an escaped space
    (which reST reads as nothing), so they are shown as literals and no backtick is left."""
    out, last = [], 0
    for m in _LITERAL.finditer(line):
        a, b = m.span()
        before = line[a - 1] if a else " "
        after = line[b] if b < len(line) else " "
        out.append(line[last:a])
        out.append(("\\ " if before not in _MAY_PRECEDE else "") + m.group(0))
        out.append("\\ " if after not in _MAY_FOLLOW else "")
        last = b
    out.append(line[last:])
    return "".join(out)


# A colon napoleon would split an attribute's first line on (outside ``literals`` and roles).
_CODE_OR_ROLE = re.compile(
    r"((?::(?:[a-zA-Z0-9]+[\-_+:.])*[a-zA-Z0-9]+:`.+?`)|(?:``.+?``)|(?::meta .+:.*)|(?:`.+?`))"
)
_SINGLE_COLON = re.compile(r"(?<!:):(?!:)")
#: Stands for those colons while napoleon reads the docstring (a private-use character).
PROSE_COLON = "\ue000"


def keep_inline_prose(what: str, lines: list[str]) -> None:
    """Hide from napoleon the colons of an attribute's or constant's first line, in place.

    Napoleon reads the first line of such a docstring as ``type: description`` (Google style),
    so ``#: The training runs behind it: "seed{i}"`` would show "Type: The training runs
    behind it". crestrl never gives an attribute's type that way (the annotation gives it):
    the colons become :data:`PROSE_COLON` until :func:`restore_colons`, after napoleon."""
    if what not in ("attribute", "data", "property") or not lines:
        return
    parts = _CODE_OR_ROLE.split(lines[0])
    lines[0] = "".join(
        p if i % 2 else _SINGLE_COLON.sub(PROSE_COLON, p) for i, p in enumerate(parts)
    )


def restore_colons(lines: list[str]) -> None:
    """The colons :func:`keep_inline_prose` hid, back in place."""
    lines[:] = [line.replace(PROSE_COLON, ":") for line in lines]


def _markdown_docstring(lines: list[str]) -> None:
    """Gymnasium-style docstrings (``## Heading``, pipe tables) as reST, in place."""
    out: list[str] = []
    i = 0
    while i < len(lines):
        line = lines[i]
        heading = re.match(r"^(\s*)#{2,4} (.+)$", line)
        if heading:
            out += [f"{heading.group(1)}.. rubric:: {heading.group(2)}", ""]
            i += 1
            continue
        if line.lstrip().startswith("|") and line.rstrip().endswith("|"):
            rows = []
            while i < len(lines) and lines[i].lstrip().startswith("|"):
                cells = [c.strip() for c in lines[i].strip().strip("|").split("|")]
                if not all(re.fullmatch(r":?-+:?", c) for c in cells):
                    rows.append(cells)
                i += 1
            out += [".. list-table::", "   :header-rows: 1", ""]
            for row in rows:
                out.append(f"   * - {row[0]}")
                out += [f"     - {c}" for c in row[1:]]
            out.append("")
            continue
        out.append(line)
        i += 1
    lines[:] = out


def _config_fields(obj: Any, lines: list[str]) -> None:
    """Append a config dataclass's fields with their docs (the TOML keys of its section)."""
    if not (
        inspect.isclass(obj)
        and dataclasses.is_dataclass(obj)
        and obj.__module__ == f"{PACKAGE}.config"
    ):
        return
    hints = typing.get_type_hints(obj)
    lines += ["", ".. rubric:: Keys", ""]
    for f in dataclasses.fields(obj):
        doc = f.metadata.get("doc") or f"The ``[{f.name}]`` table."
        hint = hints[f.name]
        typ = hint.__name__ if isinstance(hint, type) else str(hint).replace("typing.", "")
        lines.append(f"* ``{f.name}`` ({rst_text(typ)}): {rst_text(doc)}")
    lines.append("")


def model_reference_node(text: str, page: str, section: str | None, docname: str) -> Any:
    """A cross-reference to a model section (its label, :func:`model_label`) or, for a bare
    page, to the page, shown as ``text``. Sphinx resolves it when it writes the page and warns
    where the label or page does not exist (``-W``: the build fails)."""
    from docutils import nodes

    if section is None:
        reftype, target = "doc", f"/model/{page}"
    else:
        reftype, target = "ref", model_label(section)
    ref = _std_reference(reftype, target, docname)
    ref += nodes.Text(text)
    return ref


def _std_reference(reftype: str, target: str, docname: str) -> Any:
    """An explicit cross-reference of Sphinx's std domain from ``docname``, which warns when it
    resolves to nothing (the links the rules below add)."""
    from sphinx import addnodes

    return addnodes.pending_xref(
        "",
        refdomain="std",
        reftype=reftype,
        reftarget=target,
        refexplicit=True,
        refwarn=True,
        refdoc=docname,
    )


def _as_written() -> tuple[type, ...]:
    """Nodes whose text no rule here turns into a link: text shown as written (code, maths,
    raw, comments), headings, targets, signatures and toctrees (:func:`_inside` adds links)."""
    from docutils import nodes
    from sphinx import addnodes

    return (
        nodes.FixedTextElement,
        nodes.literal,
        nodes.math,
        nodes.raw,
        nodes.comment,
        nodes.title,
        nodes.target,
        addnodes.desc_signature,
        addnodes.toctree,
    )


def _model_transform() -> type:
    """The transform :class:`ModelReferences` (built here, so that importing this module needs
    no Sphinx)."""
    from docutils import nodes
    from sphinx.transforms import SphinxTransform

    skip = _as_written()

    class ModelReferences(SphinxTransform):
        """Every text ``docs/model/PAGE.md N.M`` (:data:`MODEL_REF`) outside code, headings
        and links becomes a link to that section, on every page: the generated ones (scenario
        files' comments, config field docs, docstrings through autodoc) and the hand-written
        ones alike. An inline literal that is one whole reference becomes a link too."""

        default_priority = 700

        def apply(self, **kwargs: Any) -> None:
            docname = self.env.docname
            found = _model_refs(self.env)

            def link(text: str, m: re.Match[str], where: Any) -> Any:
                found.append((docname, where.line, m.group("page"), m.group("section")))
                return model_reference_node(text, m.group("page"), m.group("section"), docname)

            for node in list(self.document.findall(nodes.Text)):
                parent = node.parent
                if parent is None or not MODEL_REF.search(node.astext()):
                    continue
                if isinstance(parent, nodes.literal):
                    m = MODEL_REF.fullmatch(node.astext().strip())
                    if m and not _inside(parent.parent, skip):
                        parent.replace_self(link(m.group(0), m, parent))
                    continue
                if _inside(parent, skip):
                    continue
                text, new, last = node.astext(), [], 0
                for m in MODEL_REF.finditer(text):
                    new.append(nodes.Text(text[last : m.start()]))
                    new.append(link(" ".join(m.group(0).split()), m, parent))
                    last = m.end()
                new.append(nodes.Text(text[last:]))
                parent.replace(node, [n for n in new if not isinstance(n, nodes.Text) or n])

    return ModelReferences


def _model_refs(env: Any) -> list[tuple[str, int | None, str, str | None]]:
    """The model references linked so far, ``(docname, line, page, section)``, kept in the
    build environment (so that they are checked once every page is read)."""
    if not hasattr(env, "crestrl_model_refs"):
        env.crestrl_model_refs = []
    return env.crestrl_model_refs


def model_reference_problems(
    refs: list[tuple[str, int | None, str, str | None]],
    labels: dict[str, tuple[str, ...]],
    docs: set[str],
) -> list[tuple[str, int | None, str]]:
    """``(docname, line, message)`` for each reference naming a page that does not exist or
    a section that is not on the page it names (``labels``: label -> (docname, ...))."""
    out = []
    for docname, line, page, section in refs:
        shown = model_reference_text(page, section)
        if section is None:
            if f"model/{page}" not in docs:
                out.append((docname, line, f"{shown}: there is no such model page"))
            continue
        where = labels.get(model_label(section))
        if where is None:
            out.append((docname, line, f"{shown}: the model pages have no section {section}"))
        elif where[0] != f"model/{page}":
            out.append(
                (docname, line, f"{shown}: section {section} is on docs/{where[0]}.md, not {page}")
            )
    return out


def _inside(node: Any, kinds: tuple[type, ...]) -> bool:
    """Whether ``node`` or one of its ancestors is of one of ``kinds`` (a link, code, ...)."""
    from docutils import nodes
    from sphinx import addnodes

    while node is not None:
        if isinstance(node, (*kinds, nodes.reference, addnodes.pending_xref)):
            return True
        node = node.parent
    return False


def setup_model_references(app: Any) -> None:
    """Link the model references of every page (:class:`ModelReferences`) and, once every page
    is read, warn for each that names no such page or section (a Sphinx app's set-up; the
    tests build a small site with it alone)."""
    from sphinx.util import logging

    logger = logging.getLogger(__name__)

    def on_purge(app: Any, env: Any, docname: str) -> None:
        env.crestrl_model_refs = [r for r in _model_refs(env) if r[0] != docname]

    def on_merge(app: Any, env: Any, docnames: set[str], other: Any) -> None:
        _model_refs(env).extend(r for r in _model_refs(other) if r[0] in docnames)

    def on_consistency(app: Any, env: Any) -> None:
        labels = env.get_domain("std").labels
        for docname, line, message in model_reference_problems(
            _model_refs(env), labels, set(env.found_docs)
        ):
            logger.warning(message, location=(docname, line), type="crestrl", subtype="model")

    app.add_transform(_model_transform())
    app.connect("env-purge-doc", on_purge)
    app.connect("env-merge-info", on_merge)
    app.connect("env-check-consistency", on_consistency)


# ----------------------------------------------------------------------------- glossary links

#: The glossary page (``docs/glossary.md``): its ``{glossary}`` block is the one list of terms.
GLOSSARY_DOC = "glossary"

#: Glossary terms the build does not link by itself: words of every paragraph ("the leaders",
#: "each episode"), whose everyday meaning is the glossary's, so that a link on each page's
#: first one would be noise. A page links them where it wants to, with ``{term}``.
UNLINKED_TERMS = frozenset({"arrival", "episode", "follower", "leader"})

#: Pages the build does not link terms on (a page, or a folder ending with "/"): the glossary
#: itself, and the API pages, whose docstrings are written for a terminal and use some terms'
#: words in other senses ("commands that work before they stage").
UNLINKED_PAGES = (GLOSSARY_DOC, "generated/api/")


def links_terms_on(docname: str) -> bool:
    """Whether the build links glossary terms on the page ``docname`` (:data:`UNLINKED_PAGES`)."""
    return not any(
        docname == page or (page.endswith("/") and docname.startswith(page))
        for page in UNLINKED_PAGES
    )


#: Quotation marks: text between two of them in a paragraph (most often the paper's words,
#: which do not carry crestrl's definitions: "the early stage of migration") is not linked.
_QUOTES = re.compile('["\u201c\u201d]')

#: The class of the links :class:`GlossaryLinks` adds (the ``{term}`` role's are without it).
GLOSSARY_LINK_CLASS = "crestrl-term"


def glossary_terms(markdown: str) -> list[str]:
    """The terms of the ``{glossary}`` block of a MyST page, in order: each line of the block
    that starts at its left margin (the definitions are indented below their terms)."""
    m = re.search(r"^(`{3,}|~{3,})\{glossary\}[^\n]*\n(.*?)^\1[ \t]*$", markdown, re.M | re.S)
    if m is None:
        return []
    return [
        line.strip()
        for line in m.group(2).splitlines()
        if line.strip() and not line[0].isspace() and not line.startswith(":")
    ]


def term_pattern(term: str) -> str:
    """The regular expression of a term used in prose: whole words (not inside a longer word,
    a hyphenated word, a dotted name or a path), its words apart by any white space (a line
    break included), its first letter either case where the glossary writes it lower case
    ("Stage"), and with a plural "s" where its last word is a plain lower-case noun ("NC
    cells", "training seeds"; not "CILs", not an index or a plural already)."""
    words = term.split()
    parts = [re.escape(w) for w in words]
    if term[0].islower():
        parts[0] = f"[{term[0]}{term[0].upper()}]" + re.escape(words[0][1:])
    last = words[-1]
    if re.fullmatch(r"[a-z]+", last) and not last.endswith(("s", "x")):
        parts[-1] += "s?"
    return r"(?<![\w./-])" + r"\s+".join(parts) + r"(?![\w-]|[./]\w)"


def linked_terms(terms: list[str]) -> list[str]:
    """The terms the build links by itself: all but :data:`UNLINKED_TERMS`."""
    return [t for t in terms if t not in UNLINKED_TERMS]


def term_regex(terms: list[str]) -> re.Pattern[str]:
    """One expression for all ``terms``, the longest first (so that a term inside another
    gives way to it, a one-word term to a two-word one ending with it); group ``tN`` is
    ``terms[N]``."""
    order = sorted(range(len(terms)), key=lambda i: -len(terms[i]))
    return re.compile("|".join(f"(?P<t{i}>{term_pattern(terms[i])})" for i in order))


def term_reference_node(text: str, term: str, docname: str) -> Any:
    """A link to a glossary entry shown as ``text``, the node the ``{term}`` role makes (Sphinx
    resolves it to ``glossary.html#term-...`` and warns where there is no such term)."""
    from docutils import nodes

    ref = _std_reference("term", term.lower(), docname)
    ref += nodes.inline(text, text, classes=["xref", "std", "std-term", GLOSSARY_LINK_CLASS])
    return ref


def _glossary_skip() -> tuple[type, ...]:
    """Where a term is not linked: text shown as written, headings and captions, the names of
    lists and tables, text the page stresses (``*agent-based model*``: it names it there) and
    links (:func:`_inside` adds those)."""
    from docutils import nodes

    return (
        *_as_written(),
        nodes.subtitle,
        nodes.rubric,
        nodes.caption,
        nodes.thead,
        nodes.term,
        nodes.field_name,
        nodes.emphasis,
        nodes.strong,
    )


def link_glossary_terms(document: Any, terms: list[str], docname: str) -> list[tuple[str, str]]:
    """Link the first use of each of ``terms`` in the prose of ``document`` (a doctree) to its
    glossary entry, in place; returns ``(term, text)`` of each link added.

    A term the page links already with ``{term}`` before its first use here is not linked
    again. Not prose, and not counted as a use: code, headings, captions, table headers,
    stressed text, links and quoted text (:data:`_QUOTES`)."""
    from docutils import nodes
    from sphinx import addnodes

    if not terms:
        return []
    regex, skip = term_regex(terms), _glossary_skip()
    wanted = {t.lower() for t in terms}
    # a line break of a paragraph is a Text node of its own: join the pieces, so that a term
    # written over two lines is seen
    for element in list(document.findall(nodes.Element)):
        i = 0
        while i < len(element.children) - 1:
            a, b = element.children[i], element.children[i + 1]
            if isinstance(a, nodes.Text) and isinstance(b, nodes.Text):
                _replace_child(element, i, [nodes.Text(a.astext() + b.astext())])
                del element.children[i + 1]
            else:
                i += 1
    done: set[str] = set()
    added: list[tuple[str, str]] = []
    quoted: dict[int, bool] = {}  # per paragraph: whether a quotation is open
    for node in list(document.findall()):
        if isinstance(node, addnodes.pending_xref):
            if node.get("refdomain") == "std" and node.get("reftype") == "term":
                done.add(node.get("reftarget", "").lower())
            continue
        if not isinstance(node, nodes.Text) or node.parent is None:
            continue
        parent = node.parent
        if isinstance(parent, nodes.literal) or _inside(parent, (nodes.FixedTextElement,)):
            continue  # code: its quotation marks are no quotations either
        block = parent
        while isinstance(block, nodes.Inline) and block.parent is not None:
            block = block.parent
        text = node.astext()
        pieces = _QUOTES.split(text)
        opened = quoted.get(id(block), False)
        quoted[id(block)] = opened ^ (len(pieces) % 2 == 0)
        if _inside(parent, skip) or not (wanted - done):
            continue
        new, last, offset = [], 0, 0
        for k, piece in enumerate(pieces):
            if not (opened ^ (k % 2 == 1)):
                for m in regex.finditer(piece):
                    term = terms[int(str(m.lastgroup)[1:])]
                    if term.lower() in done:
                        continue
                    done.add(term.lower())
                    start, end = offset + m.start(), offset + m.end()
                    shown = " ".join(m.group(0).split())
                    new += [nodes.Text(text[last:start]), term_reference_node(shown, term, docname)]
                    added.append((term, shown))
                    last = end
            offset += len(piece) + 1
        if new:
            new.append(nodes.Text(text[last:]))
            index = next(i for i, child in enumerate(parent.children) if child is node)
            _replace_child(parent, index, [n for n in new if not isinstance(n, nodes.Text) or n])
    return added


def _replace_child(parent: Any, index: int, new: list[Any]) -> None:
    """``parent``'s child at ``index`` replaced by ``new`` (by position: Text nodes are
    strings, and ``Element.replace`` finds the first child equal to the one replaced)."""
    for child in new:
        child.parent, child.document = parent, parent.document
        if child.line is None:  # where a warning about it points
            child.source, child.line = parent.source, parent.line
    parent.children[index : index + 1] = new


@functools.cache
def _glossary_file(path: str, mtime: float) -> tuple[str, ...]:
    return tuple(glossary_terms(Path(path).read_text(encoding="utf-8")))


def _glossary_transform() -> type:
    """The transform :class:`GlossaryLinks` (built here, so that importing this module needs
    no Sphinx)."""
    from sphinx.transforms import SphinxTransform

    class GlossaryLinks(SphinxTransform):
        """On every page but :data:`UNLINKED_PAGES`, the first use of each glossary term
        (:func:`linked_terms` of the terms of ``glossary.md``) becomes a link to its entry,
        as ``{term}`` makes (:func:`link_glossary_terms`)."""

        default_priority = 710  # after ModelReferences, before the smart quotes (750)

        def apply(self, **kwargs: Any) -> None:
            docname = self.env.docname
            if not links_terms_on(docname):
                return
            path = Path(self.env.srcdir) / f"{GLOSSARY_DOC}.md"
            if not path.is_file():
                return
            self.env.note_dependency(str(path))
            terms = linked_terms(list(_glossary_file(str(path), path.stat().st_mtime)))
            link_glossary_terms(self.document, terms, docname)

    return GlossaryLinks


def setup_glossary_links(app: Any) -> None:
    """Link the first use of each glossary term on every page (:class:`GlossaryLinks`; a Sphinx
    app's set-up, which the tests give a small site alone)."""
    app.add_transform(_glossary_transform())


def setup(app: Any) -> dict[str, Any]:
    """Sphinx entry point: generate the pages, check docstrings, resolve re-exported names,
    link the model references."""
    from sphinx.util import logging

    logger = logging.getLogger(__name__)

    def on_init(app: Any) -> None:
        generate(Path(app.srcdir) / "generated")
        for what in missing_docstrings():
            logger.warning("missing docstring: %s", what, type="crestrl", subtype="docstring")

    def before_napoleon(
        app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]
    ) -> None:
        lines[:] = [glued_literals(line) for line in lines]
        keep_inline_prose(what, lines)

    def on_docstring(app: Any, what: str, name: str, obj: Any, options: Any, lines: list[str]):
        restore_colons(lines)
        lines[:] = [escape_bars(line) for line in lines]
        _markdown_docstring(lines)
        _config_fields(obj, lines)

    def on_missing(app: Any, env: Any, node: Any, contnode: Any) -> Any:
        if node.get("refdomain") != "py":
            return None
        target = node.get("reftarget", "")
        module, cls = node.get("py:module") or "", node.get("py:class") or ""
        candidates = [target]
        if module:
            candidates.append(f"{module}.{target}")
            if cls:
                candidates.append(f"{module}.{cls}.{target}")
        domain = env.get_domain("py")
        for candidate in candidates:
            if not candidate.startswith(PACKAGE + "."):
                continue
            found = canonical_target(candidate)
            if found is None:
                continue
            obj = _object_at(found)
            if obj is not None and not (_is_code(obj) or inspect.ismodule(obj)) and _is_alias(obj):
                return contnode  # a typing alias in a signature: shown as written
            if found == target:
                continue
            ref = domain.resolve_xref(
                env, node["refdoc"], app.builder, node["reftype"], found, node, contnode
            )
            if ref is None:
                ref = domain.resolve_any_xref(
                    env, node["refdoc"], app.builder, found, node, contnode
                )
                ref = ref[0][1] if ref else None
            if ref is not None:
                return ref
        if not target.startswith(PACKAGE + "."):
            # nitpick_ignore_regex lets unqualified names pass (they may be NumPy's); one that
            # names a crestrl object nothing documents must still fail
            for candidate in candidates[1:]:
                obj = _object_at(candidate)
                home = getattr(obj, "__module__", "") if _is_code(obj) else ""
                if home.startswith(PACKAGE):
                    logger.warning(
                        "py reference %r names %s, which is not documented",
                        target,
                        candidate,
                        location=node,
                        type="crestrl",
                        subtype="reference",
                    )
                    break
        return None

    def on_source(app: Any, docname: str, source: list[str]) -> None:
        if docname.startswith("results/"):
            source[0] = unkept_links(source[0], Path(app.srcdir) / Path(docname).parent)

    def copy_viewers(app: Any, exception: Exception | None) -> None:
        # The kept `crestrl view` pages, which results/viewers.md embeds, beside it in the site
        # (Sphinx copies images and downloads, not pages an iframe loads).
        if exception is not None or app.builder.format != "html":
            return
        for page in sorted((Path(app.srcdir) / "results" / "viewers").glob("*.html")):
            dest = Path(app.outdir) / "results" / "viewers" / page.name
            dest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(page, dest)

    app.connect("builder-inited", on_init)
    app.connect("build-finished", copy_viewers)
    app.connect("source-read", on_source)
    # napoleon (Google docstrings) listens at the default priority, 500
    app.connect("autodoc-process-docstring", before_napoleon, priority=400)
    app.connect("autodoc-process-docstring", on_docstring)

    app.connect("missing-reference", on_missing)
    setup_model_references(app)
    setup_glossary_links(app)
    return {"parallel_read_safe": True, "parallel_write_safe": True}


def _object_at(dotted: str) -> Any:
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        try:
            for p in parts[cut:]:
                obj = getattr(obj, p)
        except AttributeError:
            return None
        return obj
    return None


def _is_alias(obj: Any) -> bool:
    origin = typing.get_origin(obj)
    return origin is not None or isinstance(obj, typing.TypeVar | type(typing.Any))
