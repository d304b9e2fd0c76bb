"""Mutation check of the claims module: reverse each comparison, one at a time, and run the
claim tests; every mutant must make at least one test fail.

    python tools/mutate_claims.py        # one line per mutant, exit 1 if one survives

Reversed: ``<`` <-> ``>``, ``<=`` <-> ``>=``, ``==`` <-> ``!=``, ``is`` <-> ``is not``. The
module is rewritten in place for each mutant and restored afterwards.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULE = ROOT / "src" / "crestrl" / "reproduce" / "claims.py"
TESTS = ["tests/reproduce/test_claims.py"]
REVERSE: dict[type[ast.cmpop], type[ast.cmpop]] = {
    ast.Lt: ast.Gt,
    ast.Gt: ast.Lt,
    ast.LtE: ast.GtE,
    ast.GtE: ast.LtE,
    ast.Eq: ast.NotEq,
    ast.NotEq: ast.Eq,
    ast.Is: ast.IsNot,
    ast.IsNot: ast.Is,
}


def _enclosing_functions(tree: ast.Module) -> dict[int, str]:
    names = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef):
            for child in ast.walk(node):
                names.setdefault(id(child), node.name)
    return names


def mutants(source: str) -> list[tuple[str, str]]:
    """(description, mutated source) for every comparison operator of ``source``."""
    tree = ast.parse(source)
    where = _enclosing_functions(tree)
    found = [
        (node, i)
        for node in ast.walk(tree)
        if isinstance(node, ast.Compare)
        for i, op in enumerate(node.ops)
        if type(op) in REVERSE
    ]
    out = []
    for node, i in found:
        old = node.ops[i]
        node.ops[i] = REVERSE[type(old)]()
        text = ast.get_source_segment(source, node) or "?"
        desc = (
            f"line {node.lineno} in {where.get(id(node), '<module>')}: "
            f"{type(old).__name__} -> {type(node.ops[i]).__name__} in `{' '.join(text.split())}`"
        )
        out.append((desc, ast.unparse(tree)))
        node.ops[i] = old
    return out


def main() -> int:
    original = MODULE.read_text()
    survived = 0
    try:
        found = mutants(original)
        for desc, mutated in found:
            MODULE.write_text(mutated)
            proc = subprocess.run(
                [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *TESTS],
                cwd=ROOT,
                capture_output=True,
                text=True,
            )
            killed = proc.returncode != 0
            survived += not killed
            print(f"{'killed  ' if killed else 'SURVIVED'} {desc}", flush=True)
    finally:
        MODULE.write_text(original)
    print(f"{len(found) - survived} of {len(found)} mutants killed")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
