"""Planning: the targets, the training stages they need and the budgets of every part.

Training runs in stages (``STAGES``), each initialised from the one before as in the paper
(3.1 networks -> 3.2; leaders, then followers, for 3.3). ``--runs NAME=RUN`` reuses a finished
run for a stage; stages already finished in ``DIR/runs`` are reused when their resolved config
is the same.

Every learned stage is trained from ``--train-seeds K`` independent seeds
(:func:`crestrl.seeding.training_seeds`); the runs of seed i live in ``DIR/runs/seed{i}/`` and
each stage starts from its parent stage of the same seed. The budget study trains the
collective stages (``COLLECTIVE``) on to 2x, 4x, 8x and 16x their training budget with the
first seed, into ``DIR/runs/budget{m}x/``: each multiple continues the one before
(``train.continue_from``: its learners whole, the replay memory refilled) for the steps
that make up the difference, so 16x costs 16 budgets in all and no single run outlasts a
working session; the stages they start from are the first seed's.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm import tqdm

from crestrl.config import Config, load_config
from crestrl.errors import ConfigError, CrestrlError

__all__ = [
    "BUDGETS",
    "BUDGET_SCALES",
    "C3A_STAGES",
    "COLLECTIVE",
    "FIELDS_CONTROL",
    "GAMMA_CONTROL",
    "GAMMA_STAGES",
    "NEEDS",
    "PAPER_EPISODES",
    "STAGES",
    "START_KINDS",
    "TARGETS",
    "Budget",
    "PlannedStage",
    "Stage",
    "continued",
    "gamma_label",
    "paper_fields",
    "paper_gamma",
    "parse_runs",
    "plan_stages",
    "portable",
    "relative",
    "resumable",
    "run_key",
    "run_planned",
    "scaled",
    "stage_config",
    "stages_for",
    "train_stage",
    "train_stages",
]

#: What ``crestrl reproduce`` can make, in order.
TARGETS = ("fig4", "figS1", "fig5", "fig6", "videos", "budget")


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
    "budget": (
        "single_leader",
        "leaders_coa",
        "leaders_cil",
        "leaders_followers",
        "leaders_followers_leader_c3a",
    ),
}

#: The learned stages of the collective cases (3.2, 3.3): those the budget study trains longer.
COLLECTIVE = (
    "leaders_cil",
    "leaders_coa",
    "leaders_followers_leaders",
    "leaders_followers",
    "leaders_followers_leader_c3a",
)
#: The budget study: each collective stage at these multiples of its training budget.
BUDGET_SCALES = (1, 2, 4, 8, 16)

#: The paper's training budget of each stage (episodes), and what it says; None: not stated.
PAPER_EPISODES: dict[str, tuple[int | None, str]] = {
    "single_leader": (None, "not stated (episodes of at most 10,000 steps)"),
    "leaders_cil": (None, "none: the 3.1 networks unchanged (w_l = 0 is the 3.1 case)"),
    "leaders_coa": (100_000, "100,000 episodes"),
    "single_leader_row": (None, "no such stage (ours: pre-training for the placode row)"),
    "leaders_followers_leaders": (100_000, "100,000 episodes (leaders)"),
    "leaders_followers": (100_000, "100,000 episodes (followers)"),
    "leaders_followers_leader_c3a": (None, "no such stage (an option outside the paper)"),
}


def run_key(prefix: str, stage: str) -> str:
    """Where a stage's run lives under ``DIR/runs`` (and in a pretrained set): PREFIX/STAGE,
    PREFIX ``seed{i}`` for the training seeds, ``budget{m}x`` for the budget study."""
    return f"{prefix}/{stage}"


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
    #: Training seeds when ``--train-seeds`` is not given.
    train_seeds: int = 1
    #: Steps of the 3.3 causal control (the starts run again without leaders); the
    #: followers' progress with and without leaders is compared at this step. None:
    #: ``max_steps_33``.
    control_steps_33: int | None = None

    @property
    def control_33(self) -> int:
        """The step at which the 3.3 causal test compares the followers' progress."""
        return self.max_steps_33 if self.control_steps_33 is None else self.control_steps_33


#: The collective stages with per-cell C3a fields, and how the full budget trains them: on
#: the window fields with the compiled learners, the last 5 % on the paper's fields
#: (docs/model/cheap-fields.md 2.18); every evaluation uses the paper's fields.
_NUMBA_LEARNERS = ("leader_agent.backend=numba", "follower_agent.backend=numba")
#: The stages with per-cell C3a fields, trained on a cheap scheme by the full budget (and
#: again on the paper's fields by the budget study's control, :data:`FIELDS_CONTROL`).
C3A_STAGES = ("leaders_coa", "leaders_followers_leaders", "leaders_followers")
_CHEAP_C3A = ("c3a.scheme=window", "train.paper_fields_fraction=0.05", *_NUMBA_LEARNERS)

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
        episodes_33_per_kind=6,
        max_steps_32=1500,
        max_steps_33=6000,
        video_stride=2,
        # the leader-made field of leaders_followers_leader_c3a is one field: paper's grid
        extra_sets={
            **{name: _CHEAP_C3A for name in C3A_STAGES},
            "leaders_cil": _NUMBA_LEARNERS,
            "single_leader_row": _NUMBA_LEARNERS,
            "leaders_followers_leader_c3a": _NUMBA_LEARNERS,
        },
        train_seeds=3,
        control_steps_33=2000,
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
# Seconds per stage: exercises every code path (several seeds, the budget study) in a few
# minutes; the networks barely train and the claims are decided on the fewest episodes allowed.
_TINY_SETS = ("train.n_worlds=2", "train.checkpoint_every=100000", "train.log_every=1000")
BUDGETS["tiny"] = Budget(
    name="tiny",
    train={
        "single_leader": 3_000,
        "leaders_cil": 200,
        "leaders_coa": 200,
        "single_leader_row": 3_000,
        "leaders_followers_leaders": 200,
        "leaders_followers": 200,
        "leaders_followers_leader_c3a": 200,
    },
    s1_episodes=20,
    episodes_32=7,
    episodes_33_per_kind=2,
    max_steps_32=300,
    max_steps_33=100,
    control_steps_33=60,
    video_stride=10,
    extra_sets={
        "single_leader": ("leader_agent.learning_starts=500", "train.eval_every=0", *_TINY_SETS),
        "single_leader_row": ("leader_agent.learning_starts=500", *_TINY_SETS),
        "leaders_cil": ("leader_agent.learning_starts=100", *_TINY_SETS),
        "leaders_coa": ("leader_agent.learning_starts=100", *_TINY_SETS),
        "leaders_followers_leaders": ("leader_agent.learning_starts=100", *_TINY_SETS),
        "leaders_followers": ("follower_agent.learning_starts=100", *_TINY_SETS),
        "leaders_followers_leader_c3a": ("follower_agent.learning_starts=100", *_TINY_SETS),
    },
)


def scaled(budget: Budget, factor: int, stages: Collection[str] = COLLECTIVE) -> Budget:
    """``budget`` with the training budget of ``stages`` multiplied by ``factor``."""
    train = dict(budget.train)
    for name in stages:
        steps = train.get(name)
        if steps is None:
            steps = load_config(STAGES[name].scenario).train.total_env_steps
        train[name] = steps * factor
    return dataclasses.replace(budget, name=f"{budget.name} x{factor}", train=train)


def continued(budget: Budget, factor: int, before: int) -> Budget:
    """The budget of the budget study's multiple ``factor`` trained on from the multiple
    ``before``: the collective stages get the ``factor - before`` budgets that make up the
    difference (each run continues the one before, ``train.continue_from``)."""
    if not 0 < before < factor:
        raise ValueError(f"budget multiple {factor} cannot continue multiple {before}")
    return dataclasses.replace(scaled(budget, factor - before), name=f"{budget.name} x{factor}")


def portable(budget: Budget) -> Budget:
    """``budget`` with every stage trained in portable numerics (``numerics.portable``)."""
    sets = {name: (*budget.extra_sets.get(name, ()), "numerics.portable=true") for name in STAGES}
    return dataclasses.replace(budget, extra_sets=sets)


#: The control of the budget study: the stages that train on a cheap C3a scheme trained again
#: at 1x on the paper's fields, the first seed, the same starts (``DIR/runs/paperfields/``).
FIELDS_CONTROL = "paperfields"


def paper_fields(budget: Budget) -> Budget:
    """``budget`` with the C3a stages trained on the paper's fields: no cheap scheme, no
    multi-fidelity fraction (:data:`FIELDS_CONTROL`)."""
    cheap = ("c3a.scheme=", "train.paper_fields_fraction=")
    sets = dict(budget.extra_sets)
    for name in C3A_STAGES:
        kept = tuple(x for x in sets.get(name, ()) if not x.startswith(cheap))
        sets[name] = (*kept, "c3a.scheme=paper", "train.paper_fields_fraction=0")
    return dataclasses.replace(budget, name=f"{budget.name} paper fields", extra_sets=sets)


#: The gamma comparison: the 3.2 stages trained again with the paper's gamma = 1, made finite
#: by the time left as the critic's input (``leader_agent.time_input``; Pardo et al. 2018),
#: for every training seed on the same starts (``DIR/runs/gamma1-seed{i}/``).
GAMMA_CONTROL = "gamma1"
#: The stages the gamma comparison trains again; every other stage is the seed's own.
GAMMA_STAGES = ("leaders_cil", "leaders_coa")
_PAPER_GAMMA = ("leader_agent.gamma=1", "leader_agent.time_input=true")


def gamma_label(i: int) -> str:
    """The run set of the gamma comparison for training seed ``i``: ``gamma1-seed{i}``."""
    return f"{GAMMA_CONTROL}-seed{i}"


def paper_gamma(budget: Budget) -> Budget:
    """``budget`` with the 3.2 stages trained at the paper's gamma = 1 with the time left as
    the critic's input (:data:`GAMMA_CONTROL`)."""
    sets = dict(budget.extra_sets)
    for name in GAMMA_STAGES:
        sets[name] = (*sets.get(name, ()), *_PAPER_GAMMA)
    return dataclasses.replace(budget, name=f"{budget.name} gamma 1", extra_sets=sets)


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


def stage_config(
    name: str,
    budget: Budget,
    seed: int,
    init_run: Path | None,
    continue_run: Path | None = None,
) -> Config:
    """The config of training stage ``name`` under ``budget``: its scenario, sets and budget,
    initialised from ``init_run`` and continuing the learners of ``continue_run``.
    """
    st = STAGES[name]
    sets = [*st.sets, *budget.extra_sets.get(name, ())]
    steps = budget.train.get(name)
    if steps is not None:
        sets.append(f"train.total_env_steps={steps}")
    if init_run is not None:
        sets.append(f"train.init_from={str(init_run)!r}")
    if continue_run is not None:
        sets.append(f"train.continue_from={str(continue_run)!r}")
    cfg = load_config(st.scenario, sets)
    return cfg.replace(seed=seed)


def _finished(run: Path) -> bool:
    return (run / "final" / "training.json").exists()


def relative(path: Path, out: Path) -> str:
    """``path`` as the report names it: relative to ``out`` (where it can be)."""
    try:
        return os.path.relpath(path.resolve(), out.resolve())
    except ValueError:  # another drive (Windows)
        return str(path)


@dataclass(frozen=True)
class PlannedStage:
    """A stage to train: its key (``PREFIX/STAGE``), resolved config, run directory and the
    keys of the planned stages it starts from or continues (none: trained already or given)."""

    key: str
    config: Config
    run: Path
    after: tuple[str, ...] = ()


def plan_stages(
    names: Sequence[str],
    out: Path,
    budget: Budget,
    seed: int,
    given: dict[str, Path],
    log: Callable[[str], None],
    prefix: str = "seed0",
    planned: Sequence[PlannedStage] = (),
    continues: dict[str, Path] | None = None,
) -> tuple[dict[str, Path], list[PlannedStage]]:
    """The run directory of every stage in ``names`` (``out/runs/PREFIX/STAGE``, or given),
    and the stages among them still to train, each after the stages it starts from and
    continues (``continues``: stage -> run, ``train.continue_from``), planned here or in
    ``planned`` (the plans made before: a given run may still be one of those)."""
    continues = continues or {}
    runs: dict[str, Path] = {}
    todo: list[PlannedStage] = []
    for name in names:
        key = run_key(prefix, name)
        if name in given:
            runs[name] = given[name]
            log(f"stage {key}: reusing {relative(given[name], out)}")
            continue
        init = STAGES[name].init
        # a parent planned here starts its child from where it will be trained
        cont = continues.get(name)
        cfg = stage_config(
            name,
            budget,
            seed,
            runs[init].resolve() if init else None,
            cont.resolve() if cont is not None else None,
        )
        run = out / "runs" / prefix / name
        runs[name] = run
        if _finished(run) and (run / "config.toml").read_text() == cfg.to_toml():
            log(f"stage {key}: already trained in {relative(run, out)}")
            continue
        if resumable(run, cfg):
            log(f"stage {key}: continues from its checkpoint in {relative(run, out)}")
        pending = {st.run: st.key for st in (*planned, *todo)}
        parents = [runs[init]] if init else []
        after = tuple(pending[p] for p in (*parents, *([cont] if cont else [])) if p in pending)
        todo.append(PlannedStage(key, cfg, run, after))
    return runs, todo


def resumable(run: Path, config: Config) -> bool:
    """Whether ``run`` is this stage killed before it finished: the same resolved config and a
    checkpoint to continue from (``crestrl train --resume``, exactly as if never stopped)."""
    cfg = run / "config.toml"
    return (
        not _finished(run)
        and cfg.is_file()
        and cfg.read_text() == config.to_toml()
        and (run / "checkpoint" / "manifest.json").is_file()
    )


def train_stage(config: Config, run: Path, key: str, progress: bool = True) -> float:
    """Train one planned stage into ``run``; its wall seconds. A stage killed before it
    finished continues from its checkpoint (:func:`resumable`); anything else there is
    replaced. A top-level function, so that an executor's worker process can run it."""
    from crestrl.experiments.metadata import write_run_metadata
    from crestrl.training.trainer import train_run

    restored: list[bool] = []
    t0 = time.perf_counter()
    with tqdm(
        total=config.train.total_env_steps,
        desc=f"train {key}",
        unit="step",
        unit_scale=True,
        disable=not progress,
    ) as bar:
        if resumable(run, config):
            try:
                train_run(
                    config,
                    run,
                    resume=True,
                    progress=_ticker(bar),
                    evaluate=_no_eval,
                    resumed=lambda t: restored.append(True),
                )
                return time.perf_counter() - t0
            except CrestrlError:
                if restored:  # the checkpoint was good: a failure of the training itself
                    raise
                # an unreadable checkpoint: the stage is trained again from the start
        if run.exists():
            shutil.rmtree(run)
        run.mkdir(parents=True)
        write_run_metadata(run, config, command=["crestrl reproduce", key])
        train_run(config, run, progress=_ticker(bar), evaluate=_no_eval)
    return time.perf_counter() - t0


def run_planned(
    todo: Sequence[PlannedStage],
    out: Path,
    log: Callable[[str], None],
    executor: Any = None,
) -> None:
    """Train the planned stages: one after another in this process, or on ``executor``
    (:mod:`crestrl.experiments.executors`), every stage after the one it starts from and
    the others at once."""

    def done(st: PlannedStage, seconds: float) -> None:
        log(
            f"stage {st.key}: trained {st.config.train.total_env_steps} env steps (seed "
            f"{st.config.seed}) in {seconds:.0f} s -> {relative(st.run, out)}"
        )

    if executor is None:
        for st in todo:
            done(st, train_stage(st.config, st.run, st.key))
        return
    from crestrl.experiments.executors import Job

    by_key = {st.key: st for st in todo}
    jobs = [
        Job(
            st.key,
            train_stage,
            (st.config, st.run.resolve(), st.key, False),
            cpus=max(1, st.config.train.sim_threads),
            after=st.after,
        )
        for st in todo
    ]
    executor.run(jobs, on_done=lambda r: done(by_key[r.key], r.value))


def train_stages(
    names: Sequence[str],
    out: Path,
    budget: Budget,
    seed: int,
    given: dict[str, Path],
    log: Callable[[str], None],
    prefix: str = "seed0",
) -> dict[str, Path]:
    """Train (or reuse) every stage in ``names`` with training seed ``seed`` into
    ``out/runs/PREFIX/STAGE``, one after another; returns stage -> run directory. A stage
    starts from the run of its parent stage returned here (or given)."""
    runs, todo = plan_stages(names, out, budget, seed, given, log, prefix)
    run_planned(todo, out, log)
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
