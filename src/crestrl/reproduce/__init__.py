"""``crestrl reproduce``: the paper's figures and claims, trained, measured and reported.

The rooms: :mod:`~crestrl.reproduce.planning` (targets, training stages, budgets),
:mod:`~crestrl.reproduce.cases` (simulate and return per-episode rows),
:mod:`~crestrl.reproduce.parts` (the rows of each part, kept in ``DIR/parts``),
:mod:`~crestrl.reproduce.stats` (the tests, from SciPy), :mod:`~crestrl.reproduce.claims` (each
claim a pure function of rows), :mod:`~crestrl.reproduce.figures`,
:mod:`~crestrl.reproduce.videos`, :mod:`~crestrl.reproduce.report` (with
:mod:`~crestrl.reproduce.attribution`), and
:mod:`~crestrl.reproduce.run`, which ties them together. It sits where ``experiments`` sits,
above training, policies and envs, and imports nothing from ``commands`` or ``cli``.
Importing this package loads the planning only (the CLI builds its choices from it); the rest,
which needs torch, loads with the first use of :func:`reproduce`.
"""

from typing import Any

from crestrl.reproduce.planning import (
    BUDGETS,
    STAGES,
    TARGETS,
    Budget,
    Stage,
    parse_runs,
    stages_for,
)

__all__ = [
    "BUDGETS",
    "STAGES",
    "TARGETS",
    "Budget",
    "Stage",
    "parse_runs",
    "reproduce",
    "stages_for",
]


def __getattr__(name: str) -> Any:
    if name == "reproduce":
        from crestrl.reproduce.run import reproduce

        return reproduce
    raise AttributeError(f"module 'crestrl.reproduce' has no attribute {name!r}")
