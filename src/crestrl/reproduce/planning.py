"""Planning: the targets, the training stages they need and the budgets of every part.

Training runs in stages (``STAGES``), each initialised from the one before as in the paper
(3.1 networks -> 3.2; leaders, then followers, for 3.3). ``--runs NAME=RUN`` reuses a finished
run for a stage; stages already finished in ``DIR/runs`` are reused when their resolved config
is the same.
"""

from __future__ import annotations

import shutil
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from crestrl.config import Config, load_config
from crestrl.errors import ConfigError

__all__ = [
    "BUDGETS",
    "NEEDS",
    "STAGES",
    "START_KINDS",
    "TARGETS",
    "Budget",
    "Stage",
    "parse_runs",
    "stage_config",
    "stages_for",
    "train_stages",
]

#: What ``crestrl reproduce`` can make, in order.
TARGETS = ("fig4", "figS1", "fig5", "fig6", "videos")


@dataclass(frozen=True)
class Stage:
    """One training run: a bundled scenario, overrides, and the stage it starts from."""

    scenario: str
    sets: tuple[str, ...] = ()
    init: str | None = None


#: The training stages, each a scenario, its sets and the stage whose networks it starts from.
STAGES: dict[str, Stage] = {
    "single_leader": Stage("single_leader"),
    "leaders_cil": Stage("leaders_cil", init="single_leader"),
    "leaders_coa": Stage("leaders_coa", init="single_leader"),
    "single_leader_row": Stage("single_leader_row"),
    "leaders_followers_leaders": Stage(
        "leaders_followers", ('train.learn=["leader"]',), init="single_leader_row"
    ),
    "leaders_followers": Stage(
        "leaders_followers", ('train.learn=["follower"]',), init="leaders_followers_leaders"
    ),
    "leaders_followers_leader_c3a": Stage(
        "leaders_followers_leader_c3a",
        ('train.learn=["follower"]',),
        init="leaders_followers_leaders",
    ),
}

#: The training stages each target needs.
NEEDS: dict[str, tuple[str, ...]] = {
    "fig4": ("single_leader",),
    "figS1": ("single_leader",),
    "fig5": ("leaders_cil", "leaders_coa"),
    "fig6": ("leaders_followers", "leaders_followers_leader_c3a"),
    "videos": ("leaders_cil", "leaders_coa", "leaders_followers"),
}

#: The four kinds of start of 3.3 (Videos S4-S7), as config overrides of leaders_followers.
START_KINDS: dict[str, tuple[str, ...]] = {
    "mixed": (),  # the scenario's own: every cell uniform in [2.5, 7.5] x [0.5, 3.5]
    "leaders_front": (
        "start.leader_region=[2.5, 7.5, 2.5, 3.5]",
        "start.follower_region=[2.5, 7.5, 0.5, 2.5]",
    ),
    "leaders_behind": (
        "start.leader_region=[2.5, 7.5, 0.5, 1.5]",
        "start.follower_region=[2.5, 7.5, 1.5, 3.5]",
    ),
    "spread": ("start.region=[0.5, 9.5, 0.5, 4.5]",),
}


@dataclass(frozen=True)
class Budget:
    """How much work each part gets; ``train`` maps stage -> env steps (None: the config's)."""

    name: str
    train: dict[str, int | None]
    s1_episodes: int
    episodes_32: int
    episodes_33_per_kind: int
    max_steps_32: int
    max_steps_33: int
    video_stride: int
    extra_sets: dict[str, tuple[str, ...]] = field(default_factory=dict)


#: The budgets: ``full`` (the paper's figures) and ``quick`` (``--quick``, a smoke run).
BUDGETS: dict[str, Budget] = {
    "full": Budget(
        name="full",
        train={
            "single_leader": None,
            "leaders_cil": 200_000,
            "leaders_coa": 360_000,
            "single_leader_row": None,
            "leaders_followers_leaders": 32_000,
            "leaders_followers": 32_000,
            "leaders_followers_leader_c3a": 32_000,
        },
        s1_episodes=10_000,
        episodes_32=50,
        episodes_33_per_kind=13,
        max_steps_32=1500,
        max_steps_33=6000,
        video_stride=2,
    ),
    # Small budgets that exercise every code path in minutes; the numbers mean little.
    "quick": Budget(
        name="quick",
        train={
            "single_leader": 120_000,
            "leaders_cil": 4_000,
            "leaders_coa": 2_000,
            "single_leader_row": 60_000,
            "leaders_followers_leaders": 800,
            "leaders_followers": 800,
            "leaders_followers_leader_c3a": 800,
        },
        s1_episodes=100,
        episodes_32=8,
        episodes_33_per_kind=2,
        max_steps_32=600,
        max_steps_33=200,
        video_stride=8,
        extra_sets={
            "single_leader": ("leader_agent.learning_starts=2000", "train.eval_every=0"),
            "single_leader_row": ("leader_agent.learning_starts=2000", "train.eval_every=0"),
            "leaders_cil": ("train.n_worlds=4", "leader_agent.learning_starts=500"),
            "leaders_coa": ("train.n_worlds=4", "leader_agent.learning_starts=500"),
            "leaders_followers_leaders": ("train.n_worlds=4", "leader_agent.learning_starts=200"),
            "leaders_followers": ("train.n_worlds=4", "follower_agent.learning_starts=200"),
            "leaders_followers_leader_c3a": (
                "train.n_worlds=4",
                "follower_agent.learning_starts=200",
            ),
        },
    ),
}


def stages_for(targets: Sequence[str], given: Collection[str] = ()) -> list[str]:
    """The training stages the targets need, each after the stages it starts from.

    A stage in ``given`` (a finished run passed with ``--runs``) needs nothing before it.
    """
    order: list[str] = []

    def add(name: str) -> None:
        if name in order:
            return
        init = STAGES[name].init
        if init is not None and name not in given:
            add(init)
        order.append(name)

    for t in targets:
        for name in NEEDS[t]:
            add(name)
    return order


def stage_config(name: str, budget: Budget, seed: int, init_run: Path | None) -> Config:
    """The config of training stage ``name`` under ``budget``: its scenario, sets and budget,
    initialised from ``init_run``.
    """
    st = STAGES[name]
    sets = [*st.sets, *budget.extra_sets.get(name, ())]
    steps = budget.train.get(name)
    if steps is not None:
        sets.append(f"train.total_env_steps={steps}")
    if init_run is not None:
        sets.append(f"train.init_from={str(init_run)!r}")
    cfg = load_config(st.scenario, sets)
    return cfg.replace(seed=seed)


def _finished(run: Path) -> bool:
    return (run / "final" / "training.json").exists()


def train_stages(
    names: Sequence[str],
    out: Path,
    budget: Budget,
    seed: int,
    given: dict[str, Path],
    log: Callable[[str], None],
) -> dict[str, Path]:
    """Train (or reuse) every stage in ``names``; returns stage -> run directory."""
    from crestrl.experiments.metadata import write_run_metadata
    from crestrl.training.trainer import train_run

    runs: dict[str, Path] = {}
    for name in names:
        if name in given:
            runs[name] = given[name]
            log(f"stage {name}: reusing {given[name]}")
            continue
        init = STAGES[name].init
        cfg = stage_config(name, budget, seed, runs[init].resolve() if init else None)
        run = out / "runs" / name
        if _finished(run) and (run / "config.toml").read_text() == cfg.to_toml():
            runs[name] = run
            log(f"stage {name}: already trained in {run}")
            continue
        if run.exists():
            shutil.rmtree(run)
        run.mkdir(parents=True)
        write_run_metadata(run, cfg, command=["crestrl reproduce", name])
        t0 = time.perf_counter()
        with tqdm(
            total=cfg.train.total_env_steps, desc=f"train {name}", unit="step", unit_scale=True
        ) as bar:
            train_run(cfg, run, progress=_ticker(bar), evaluate=_no_eval)
        log(
            f"stage {name}: trained {cfg.train.total_env_steps} env steps in "
            f"{time.perf_counter() - t0:.0f} s -> {run}"
        )
        runs[name] = run
    return runs


def _ticker(bar: Any) -> Callable[[Any], None]:
    def tick(trainer: Any) -> None:
        bar.n = trainer.c.env_steps
        bar.refresh()

    return tick


def _no_eval(trainer: Any) -> dict[str, float]:
    del trainer
    return {}


def parse_runs(items: Sequence[str]) -> dict[str, Path]:
    """``NAME=RUN`` pairs of ``--runs``; NAME is a stage of :data:`STAGES`."""
    out: dict[str, Path] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or name not in STAGES:
            raise ConfigError(
                f"--runs {item!r}: expected NAME=RUN with NAME one of {', '.join(STAGES)}"
            )
        run = Path(path)
        if not (run / "config.toml").exists() or not (
            (run / "final").is_dir() or (run / "checkpoint").is_dir()
        ):
            raise ConfigError(f"--runs {item!r}: {run} is not a finished training run")
        out[name] = run
    return out
