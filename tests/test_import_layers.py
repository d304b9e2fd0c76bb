"""Imports go one way (docs/guide/layout.md): every ``crestrl`` import of a module, lazy ones
included, names a layer at or below its own; and the learner does not know the environment."""

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "crestrl"

# Lowest first, as layout.md lists them; the bottom modules first of all.
LAYERS = [
    ("errors", "kinds", "seeding", "threads", "actions", "_numba_setup", "numerics"),
    ("physics",),
    ("fields",),
    ("config",),
    ("io",),
    ("metrics",),
    ("world",),
    ("drawing",),
    ("envs",),
    ("integrations",),  # third-party frameworks over the envs; nothing in crestrl imports them
    ("agents",),
    ("policies",),
    ("training",),
    ("experiments",),
    ("reproduce",),
    ("bench",),
    ("commands", "cli"),  # the commands use the shared options of cli
    ("__main__", "__init__"),
]
RANK = {name: rank for rank, names in enumerate(LAYERS) for name in names}


def _entry(module: str) -> str:
    """``crestrl.fields.grid`` -> ``fields``; the package itself -> ``__init__``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _is_entry(name: str) -> bool:
    """Whether ``from crestrl import name`` imports a module or package of crestrl."""
    return (SRC / name).is_dir() or (SRC / f"{name}.py").is_file()


def _imports() -> list[tuple[str, int, str]]:
    """(importing module, line, imported crestrl entry) of every import in src/crestrl."""
    out = []
    for path in sorted(SRC.rglob("*.py")):
        parts = path.relative_to(SRC.parent).with_suffix("").parts
        module = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                if node.module == "crestrl":  # submodules; __version__ is no layer
                    out += [(module, node.lineno, a.name) for a in node.names if _is_entry(a.name)]
                elif node.module.startswith("crestrl."):
                    out.append((module, node.lineno, _entry(node.module)))
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("crestrl."):
                        out.append((module, node.lineno, _entry(a.name)))
    return out


def test_every_entry_has_a_layer():
    entries = {p.stem for p in SRC.glob("*.py")} | {p.parent.name for p in SRC.glob("*/*.py")}
    assert entries <= set(RANK), sorted(entries - set(RANK))


def test_imports_go_one_way():
    upward = [
        f"{module}:{line} imports crestrl.{target}"
        for module, line, target in _imports()
        if RANK[target] > RANK[_entry(module)]
    ]
    assert upward == []


@pytest.mark.parametrize("package", ["agents"])
def test_the_learner_does_not_know_the_environment(package):
    known = {"actions", "agents", "config", "errors", "io"}
    found = [
        f"{module}:{line} imports crestrl.{target}"
        for module, line, target in _imports()
        if _entry(module) == package and target not in known
    ]
    assert found == []


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _private_imports() -> list[str]:
    """Private names one crestrl module takes from another: ``from crestrl.x import _name``,
    and ``alias._name`` where ``alias`` is a crestrl module it imported. A private module
    (``crestrl._numba_setup``) is no name of another module and may be imported."""
    out = []
    for path in sorted(SRC.rglob("*.py")):
        where = path.relative_to(SRC.parent)
        aliases = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                if node.module != "crestrl" and not node.module.startswith("crestrl."):
                    continue
                package = SRC.parent.joinpath(*node.module.split("."))
                for a in node.names:
                    is_module = (package / a.name).is_dir() or (package / f"{a.name}.py").is_file()
                    if is_module:
                        aliases.add(a.asname or a.name)
                    elif _private(a.name):
                        out.append(f"{where}:{node.lineno} imports {node.module}.{a.name}")
            elif isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.startswith("crestrl.") and a.asname:
                        aliases.add(a.asname)
        for node in ast.walk(ast.parse(path.read_text())):
            if (
                isinstance(node, ast.Attribute)
                and isinstance(node.value, ast.Name)
                and node.value.id in aliases
                and _private(node.attr)
            ):
                out.append(f"{where}:{node.lineno} uses {node.value.id}.{node.attr}")
    return out


def test_no_module_imports_a_private_name_of_another():
    assert _private_imports() == []


WORLD = SRC / "world"


def _world_private_names() -> set[str]:
    """The private names a World defines: its ``_`` methods and the ``self._x`` it assigns."""
    tree = ast.parse((WORLD / "world.py").read_text())
    world = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "World")
    names = set()
    for node in ast.walk(world):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and _private(node.name):
            names.add(node.name)
        elif (
            isinstance(node, ast.Attribute)
            and isinstance(node.ctx, ast.Store)
            and isinstance(node.value, ast.Name)
            and node.value.id == "self"
            and _private(node.attr)
        ):
            names.add(node.attr)
    return names


def _names_a_world(node: ast.expr) -> bool:
    """``world``, ``self.world``, ``env.world``, ``worlds[b]``: an expression named a world."""
    while isinstance(node, ast.Subscript):
        node = node.value
    name = node.id if isinstance(node, ast.Name) else getattr(node, "attr", "")
    return "world" in name.lower()


def _world_private_uses(paths: list[Path]) -> list[str]:
    """``x._name`` outside world/ where ``x`` is named a world, or ``_name`` is a private name
    of World taken from anything but ``self``/``cls`` (``w = env.world; w._accel_contact``)."""
    private = _world_private_names()
    out = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Attribute) or not _private(node.attr):
                continue
            own = isinstance(node.value, ast.Name) and node.value.id in ("self", "cls")
            if _names_a_world(node.value) or (node.attr in private and not own):
                where = path.relative_to(SRC.parent) if SRC.parent in path.parents else path
                out.append((str(where), node.lineno, ast.unparse(node)))
    return [f"{where}:{line} uses {text}" for where, line, text in sorted(out)]


def test_the_world_check_knows_the_private_names():
    assert {"_accel_contact", "_contact", "_required"} <= _world_private_names()


def test_the_world_check_finds_a_planted_use(tmp_path):
    planted = tmp_path / "planted.py"
    planted.write_text(
        "def f(env, w, self):\n"
        "    a = env.world._accel_contact\n"
        "    b = w._contact(0)\n"
        "    c = self.worlds[0]._anything\n"
        "    d = self._accel_contact  # a class's own attribute of the same name\n"
    )
    found = [ln.split(" uses ")[1] for ln in _world_private_uses([planted])]
    assert found == ["env.world._accel_contact", "w._contact", "self.worlds[0]._anything"]


def test_no_module_outside_world_uses_a_private_name_of_the_world():
    paths = [p for p in sorted(SRC.rglob("*.py")) if WORLD not in p.parents]
    assert _world_private_uses(paths) == []
