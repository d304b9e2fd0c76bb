"""Sweeps: every combination of a grid of config values, each trained and evaluated with K seeds.

A sweep of CONFIG over ``--grid KEY=V1,V2,...`` (repeatable) and ``--seeds K`` writes into DIR:

- ``sweep.json``: what the sweep is (the resolved base config, the grid, K, the root seed and
  the evaluation settings); a later run into DIR continues it only if it is the same sweep;
- ``runs/cCCC_sSS/``: one normal training run directory per combination CCC and seed SS, with
  its resolved config (seed included), training logs and networks, ``eval/`` (the evaluation
  summary and arrival tables of ``crestrl evaluate``) and ``trial.json`` (where and how long it
  ran), which is written last and marks the run finished;
- ``sweep.csv`` (one row per run: the swept values, the seed, the evaluation and training
  numbers, the node and executor it ran on), ``sweep.md`` (mean and spread over seeds per
  combination) and ``sweep.png`` (each metric against each swept key).

Seeds: run SS of every combination gets seed ``SeedSequence(root).spawn(K)[SS]`` (its first
32-bit word), so all combinations are compared on the same K seeds, and seed SS does not
depend on K. Every combination's config is built and validated by the config loader itself
(the grid values are applied as ``--set`` overrides), before anything runs.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.config import Config, check_memory, resolve_config
from crestrl.errors import ConfigError, CrestrlError, shown
from crestrl.experiments.executors import Executor, Job, JobResult, current_job, limit_threads
from crestrl.experiments.study import (
    config_differences,
    csv_cell,
    prepare_study_out,
    resolve_with,
    run_study,
    split_values,
    value_at,
)
from crestrl.io import atomic

__all__ = [
    "METRICS",
    "GridAxis",
    "SweepOutcome",
    "SweepSpec",
    "Trial",
    "parse_grid",
    "plan_sweep",
    "run_sweep",
    "run_trial",
    "trial_seeds",
]

SPEC_FILE = "sweep.json"
RUNS_DIR = "runs"
TRIAL_FILE = "trial.json"
SPEC_FORMAT = 1
#: Most runs of one sweep (combinations times seeds), checked before any is planned: each
#: run is a whole training, and planning alone validates every combination (~10 ms each).
MAX_SWEEP_RUNS = 1000
#: The name of every run of a sweep: its combination and seed numbers. Names and paths read
#: from a sweep's records are checked against it before they are used.
RUN_NAME = re.compile(r"c[0-9]{3,}_s[0-9]{2,}")

#: Numbers of a run in sweep.csv: its evaluation (crestrl evaluate's summary) and training.
METRICS = (
    "mean_arrival_steps",
    "baseline_mean_arrival_steps",
    "relative_difference",
    "mannwhitney_p",
    "arrived_fraction",
    "baseline_arrived_fraction",
    "direction_error_deg",
    "train_env_steps",
    "train_episodes",
)
#: The metrics drawn in sweep.png and summarised in sweep.md (when a run has them).
SHOWN = ("mean_arrival_steps", "arrived_fraction", "relative_difference", "direction_error_deg")


# ----------------------------------------------------------------------------- the grid


@dataclass(frozen=True)
class GridAxis:
    """One swept key and its values, as written on the command line (TOML syntax)."""

    key: str
    values: tuple[str, ...]

    @property
    def option(self) -> str:
        """The axis as the ``--grid`` option that gives it."""
        return f"--grid {self.key}={','.join(self.values)}"


def parse_grid(items: Sequence[str]) -> tuple[GridAxis, ...]:
    """``KEY=V1,V2,...`` strings as grid axes; refuses malformed, empty and repeated ones.

    Whether a key exists and its values are allowed is the config loader's to say
    (:func:`plan_sweep`).
    """
    axes: list[GridAxis] = []
    for item in items:
        key, sep, rest = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--grid {shown(item)}: expected SECTION.KEY=V1,V2,...")
        values = [v for v in split_values(rest) if v]
        if not values:
            raise ConfigError(f"--grid {shown(item)} lists no values; give KEY=V1,V2,...")
        if key == "seed":
            raise ConfigError("--grid seed: seeds come from --seeds K, spawned from the root seed")
        if key.startswith("numerics."):
            raise ConfigError(
                f"--grid {shown(key, bare=True)}: the numerics mode is the whole process's; "
                "give it with --set, one sweep per mode"
            )
        if any(a.key == key for a in axes):
            raise ConfigError(
                f"--grid {shown(key, bare=True)} is given twice; list all its values in one --grid"
            )
        if len(values) > MAX_SWEEP_RUNS:  # before they are compared with each other
            raise ConfigError(
                f"--grid {shown(key, bare=True)} lists {len(values)} values; a sweep has at "
                f"most {MAX_SWEEP_RUNS} runs"
            )
        repeated = sorted({v for v in values if values.count(v) > 1})
        if repeated:
            twice = shown(repeated[0], bare=True)
            raise ConfigError(f"--grid {shown(item)} lists {twice} more than once")
        axes.append(GridAxis(key, tuple(values)))
    if not axes:
        raise ConfigError("sweep needs at least one --grid KEY=V1,V2,...")
    return tuple(axes)


def trial_seeds(root: int, k: int) -> list[int]:
    """The K run seeds of a sweep with root seed ``root`` (seed i does not depend on K)."""
    return [int(s.generate_state(1, np.uint32)[0]) for s in np.random.SeedSequence(root).spawn(k)]


def trial_cpus(config: Config) -> int:
    """CPUs one run of ``config`` uses: the most threads its simulator or learners are set to."""
    return max(
        1,
        config.train.sim_threads,
        config.leader_agent.torch_threads,
        config.follower_agent.torch_threads,
    )


# ----------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class SweepSpec:
    """Everything that decides a sweep's runs; two runs into DIR must agree on all of it."""

    base_toml: str
    grid: tuple[GridAxis, ...]
    seeds: int
    eval_episodes: int
    eval_seed: int
    source: str = ""

    @property
    def root_seed(self) -> int:
        """The base config's ``seed``: the root the runs' seeds are spawned from."""
        return int(tomllib.loads(self.base_toml).get("seed", 0))

    def to_json(self) -> dict[str, Any]:
        """The spec as written to ``DIR/sweep.json``."""
        return {
            "format": SPEC_FORMAT,
            "source": self.source,
            "grid": [[a.key, list(a.values)] for a in self.grid],
            "seeds": self.seeds,
            "root_seed": self.root_seed,
            "eval_episodes": self.eval_episodes,
            "eval_seed": self.eval_seed,
            "base_config": self.base_toml,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> SweepSpec:
        """The spec read back from ``DIR/sweep.json`` (:meth:`to_json`)."""
        return cls(
            base_toml=data["base_config"],
            grid=tuple(GridAxis(k, tuple(v)) for k, v in data["grid"]),
            seeds=int(data["seeds"]),
            eval_episodes=int(data["eval_episodes"]),
            eval_seed=int(data["eval_seed"]),
            source=data.get("source", ""),
        )

    def differences(self, other: SweepSpec) -> list[str]:
        """What differs between two specs, in words (empty: the same sweep)."""
        out = []
        if self.grid != other.grid:
            out.append(
                f"grid {' '.join(a.option for a in self.grid)} there, "
                f"{' '.join(a.option for a in other.grid)} now"
            )
        for name in ("seeds", "eval_episodes", "eval_seed"):
            if getattr(self, name) != getattr(other, name):
                out.append(f"{name} {getattr(self, name)} there, {getattr(other, name)} now")
        return out + config_differences(self.base_toml, other.base_toml)


@dataclass(frozen=True)
class Trial:
    """One run of a sweep: combination ``combo`` with seed number ``seed_index``."""

    name: str
    combo: int
    seed_index: int
    seed: int
    values: tuple[tuple[str, Any], ...]  # (key, resolved value) per grid axis
    config_toml: str
    cpus: int
    eval_episodes: int
    eval_seed: int


def plan_sweep(spec: SweepSpec) -> list[Trial]:
    """Every run of the sweep, each config built and validated by the config loader.

    Refuses (:class:`ConfigError`, one line naming the combination) a combination the loader
    refuses, before anything runs.
    """
    runs = math.prod(len(axis.values) for axis in spec.grid) * spec.seeds
    if runs > MAX_SWEEP_RUNS:
        raise ConfigError(
            f"the sweep has {runs} runs ({runs // spec.seeds} combinations x {spec.seeds} "
            f"seeds); at most {MAX_SWEEP_RUNS}: sweep fewer values or seeds, or split it"
        )
    base = tomllib.loads(spec.base_toml)
    label = spec.source or "config"
    seeds = trial_seeds(spec.root_seed, spec.seeds)
    trials: list[Trial] = []
    combos = itertools.product(*(axis.values for axis in spec.grid))
    for c, texts in enumerate(combos):
        sets = [f"{a.key}={t}" for a, t in zip(spec.grid, texts, strict=True)]
        try:
            cfg = resolve_with(base, sets, label)
        except ConfigError as exc:
            what = (
                f"--grid {sets[0]}" if len(sets) == 1 else f"--grid combination {', '.join(sets)}"
            )
            raise ConfigError(f"{what}: {exc}") from None
        # A run trains, then evaluates the learned policy and the rule on eval_episodes each.
        check_memory(
            cfg,
            "a sweep run",
            worlds=cfg.train.n_worlds,
            episodes=2 * spec.eval_episodes,
            training=True,
        )
        values = tuple((a.key, value_at(cfg, a.key)) for a in spec.grid)
        for k, seed in enumerate(seeds):
            run_cfg = cfg.replace(seed=seed)
            trials.append(
                Trial(
                    name=f"c{c:03d}_s{k:02d}",
                    combo=c,
                    seed_index=k,
                    seed=seed,
                    values=values,
                    config_toml=run_cfg.to_toml(),
                    cpus=trial_cpus(run_cfg),
                    eval_episodes=spec.eval_episodes,
                    eval_seed=spec.eval_seed,
                )
            )
    return trials


# ----------------------------------------------------------------------------- one run


def _no_links(root: Path, path: Path) -> Path:
    """``path`` (under ``root``) after checking that none of its parts below ``root`` is a
    symbolic link and that it resolves inside ``root``: a sweep's runs and records are read
    and written only inside the sweep."""
    here = root
    for part in path.relative_to(root).parts:
        here = here / part
        if here.is_symlink():
            raise CrestrlError(
                f"{here} is a symbolic link; a sweep's runs and records must be plain "
                "folders and files inside its directory"
            )
    if not path.resolve().is_relative_to(root.resolve()):
        raise CrestrlError(f"{path} leads out of {root}; a sweep's runs must lie inside it")
    return path


def run_path(out: Path, name: object) -> Path:
    """``DIR/runs/NAME`` of the run ``name``; refuses a name that is not ``cNNN_sNN`` and a
    runs folder or run directory that is a symbolic link."""
    if not isinstance(name, str) or not RUN_NAME.fullmatch(name):
        raise CrestrlError(f"{name!r} is not the name of a sweep run (cNNN_sNN)")
    return _no_links(out, out / RUNS_DIR / name)


def _record(run: Path, *parts: str) -> dict[str, Any]:
    """The JSON object in ``run/parts`` (a file of a sweep run, ``DIR/runs/NAME``), read
    only if no part of it below DIR is a symbolic link."""
    path = _no_links(run.parent.parent, run.joinpath(*parts))
    try:
        data = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError) as exc:
        raise CrestrlError(f"{path} is not a readable sweep run record ({exc})") from None
    if not isinstance(data, dict):
        raise CrestrlError(f"{path} is not a sweep run record (expected a JSON object)")
    return data


def trial_finished(run: Path) -> bool:
    """Whether the run in ``run`` (``DIR/runs/NAME``) finished: its ``trial.json`` is there
    and names that run; refuses a record naming another (one line)."""
    path = run / TRIAL_FILE
    if not os.path.lexists(path):
        return False
    name = _record(run, TRIAL_FILE).get("name")
    if name != run.name or not RUN_NAME.fullmatch(run.name):
        raise CrestrlError(
            f"{path} names run {name!r}; a run's record must name its own run, "
            f"{run.name} (cNNN_sNN)"
        )
    return True


def run_trial(trial: Trial, run_dir: str) -> dict[str, Any]:
    """Train and evaluate one sweep run into ``run_dir``; returns its sweep.csv row.

    The job function of both executors. A run killed midway continues from its last training
    checkpoint (the trainer ends exactly where the uninterrupted run would); a finished one
    (``trial.json`` present) is only read.
    """
    from crestrl.experiments.evaluate import (
        DIRECTION_ARRAYS,
        evaluate_agents,
        quick_evaluation,
        write_evaluation_tables,
    )
    from crestrl.experiments.metadata import write_run_metadata
    from crestrl.io.lock import locked
    from crestrl.io.rundir import staged_run_dir
    from crestrl.training.actors import load_agents
    from crestrl.training.trainer import resume_config, train_run

    run = Path(run_dir)
    if trial_finished(run):
        return trial_row(trial, run)
    config = resolve_config(tomllib.loads(trial.config_toml), label=trial.name)
    ctx = current_job()
    with locked(run, note=f"sweep run {trial.name}"):
        started = time.perf_counter()
        if not (run / "final" / "training.json").is_file():
            resume = (run / "config.toml").is_file()
            if not resume:
                run.mkdir(parents=True, exist_ok=True)
                write_run_metadata(
                    run, config, kind="train", sweep={"run": trial.name, "values": trial.values}
                )
            evaluate = quick_evaluation(config) if config.train.eval_every else None
            # a killed run goes on with the config it was started with, as written
            trained_with = resume_config(run) if resume else config
            train_run(trained_with, run, resume=resume, evaluate=evaluate)
        trained = time.perf_counter()
        limit_threads(trial.cpus)  # training set the simulator's own thread count
        agents = load_agents(run)
        target = config.train.use_target_actor
        result = evaluate_agents(
            config, agents, trial.eval_episodes, trial.eval_seed, target=target
        )
        summary = {k: v for k, v in result.items() if k not in DIRECTION_ARRAYS}
        summary["actor"] = "target" if target else "online"
        with staged_run_dir(run / "eval", force=True) as stage:
            atomic.write_json(stage / "summary.json", summary)
            write_evaluation_tables(result, stage)
        done = time.perf_counter()
        atomic.write_json(
            run / TRIAL_FILE,
            {
                "name": trial.name,
                "executor": ctx.executor if ctx else "inline",
                "node": ctx.node if ctx else "",
                "cpus": trial.cpus,
                "train_seconds": trained - started,
                "eval_seconds": done - trained,
            },
        )
    return trial_row(trial, run)


def trial_row(trial: Trial, run: Path) -> dict[str, Any]:
    """The sweep.csv row of a finished run, read from its files."""
    info = _record(run, TRIAL_FILE)
    summary = _record(run, "eval", "summary.json")
    training = _record(run, "final", "training.json")
    row: dict[str, Any] = {
        "run": f"{RUNS_DIR}/{trial.name}",
        "combo": trial.combo,
        "seed_index": trial.seed_index,
        "seed": trial.seed,
    }
    for key, value in trial.values:
        row[key] = value
    for m in METRICS:
        row[m] = summary.get(m)
    row["train_env_steps"] = training.get("env_steps")
    row["train_episodes"] = training.get("episodes")
    for key in ("node", "executor", "train_seconds", "eval_seconds"):
        row[key] = info.get(key)
    return row


# ----------------------------------------------------------------------------- outputs


def _stats(values: list[Any]) -> tuple[float, float, int] | None:
    xs = [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]
    if not xs:
        return None
    sd = float(np.std(xs, ddof=1)) if len(xs) > 1 else 0.0
    return float(np.mean(xs)), sd, len(xs)


def write_outputs(out: Path, spec: SweepSpec, rows: list[dict[str, Any]]) -> list[Path]:
    """``sweep.csv``, ``sweep.md`` and ``sweep.png`` of the finished rows."""
    keys = [a.key for a in spec.grid]
    header = ["run", "combo", "seed_index", "seed", *keys, *METRICS]
    header += ["node", "executor", "train_seconds", "eval_seconds"]
    atomic.write_csv(
        out / "sweep.csv", header, [[csv_cell(r.get(h)) for h in header] for r in rows]
    )
    shown = [m for m in SHOWN if any(r.get(m) is not None for r in rows)]
    atomic.write_text(out / "sweep.md", _markdown(spec, rows, keys, shown))
    written = [out / "sweep.csv", out / "sweep.md"]
    if rows and shown:
        written.append(_figure(out / "sweep.png", spec, rows, shown))
    return written


def _fmt(stats: tuple[float, float, int] | None) -> str:
    if stats is None:
        return "n/a"
    mean, sd, n = stats
    return f"{mean:.4g} ± {sd:.2g}" if n > 1 else f"{mean:.4g}"


def _markdown(
    spec: SweepSpec, rows: list[dict[str, Any]], keys: list[str], shown: list[str]
) -> str:
    combos: dict[int, list[dict[str, Any]]] = {}
    for r in rows:
        combos.setdefault(r["combo"], []).append(r)
    nodes = sorted({str(r.get("node")) for r in rows})
    lines = [
        "# Sweep",
        "",
        f"Config {spec.source or 'config'}; {' '.join(a.option for a in spec.grid)}; "
        f"{spec.seeds} seeds from root seed {spec.root_seed}; evaluation on "
        f"{spec.eval_episodes} starts (seed {spec.eval_seed}) against the agent-based model.",
        f"{len(rows)} runs on {len(nodes)} node(s). Each cell: mean ± standard deviation over "
        "seeds.",
        "",
        "| " + " | ".join([*keys, "runs", *shown]) + " |",
        "|" + "---|" * (len(keys) + 1 + len(shown)),
    ]
    for c in sorted(combos):
        group = combos[c]
        cells = [str(group[0].get(k)) for k in keys] + [str(len(group))]
        cells += [_fmt(_stats([r.get(m) for r in group])) for m in shown]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _numeric(values: list[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def _figure(path: Path, spec: SweepSpec, rows: list[dict[str, Any]], shown: list[str]) -> Path:
    import matplotlib.pyplot as plt

    from crestrl.drawing.figures import save_png

    keys = [a.key for a in spec.grid]
    fig, axes = plt.subplots(
        len(shown), len(keys), figsize=(4.6 * len(keys), 3.2 * len(shown)), squeeze=False
    )
    for j, key in enumerate(keys):
        values: list[Any] = []
        for r in rows:
            if r[key] not in values:
                values.append(r[key])
        others = [k for k in keys if k != key]
        groups: dict[tuple[str, ...], list[dict[str, Any]]] = {}
        for r in rows:
            groups.setdefault(tuple(str(r[k]) for k in others), []).append(r)
        if len(groups) > 6:  # too many lines: one, over all the other keys' values
            groups = {("all",): rows}
        xs = values if _numeric(values) else list(range(len(values)))
        for i, metric in enumerate(shown):
            ax = axes[i][j]
            for label, group in groups.items():
                pts = []
                for x, v in zip(xs, values, strict=True):
                    s = _stats([r.get(metric) for r in group if r[key] == v])
                    if s is not None:
                        pts.append((x, s[0], s[1]))
                if not pts:
                    continue
                x, m, sd = zip(*pts, strict=True)
                text = ", ".join(f"{k}={v}" for k, v in zip(others, label, strict=False))
                ax.errorbar(x, m, yerr=sd, marker="o", capsize=3, label=text or None)
            if not _numeric(values):
                ax.set_xticks(xs, [str(v) for v in values])
            ax.set_xlabel(key)
            ax.set_ylabel(metric)
            if others and len(groups) > 1 and i == 0:
                ax.legend(fontsize=7)
    fig.suptitle(f"mean ± sd over {spec.seeds} seeds", fontsize=10)
    fig.tight_layout()
    return save_png(fig, path)


# ----------------------------------------------------------------------------- the driver


@dataclass(frozen=True)
class SweepOutcome:
    """What a sweep did: runs in all, skipped (finished before) and run now, its wall
    seconds, the nodes its trials ran on and the files it wrote."""

    runs: int
    skipped: int
    ran: int
    seconds: float
    nodes: tuple[str, ...]
    written: tuple[Path, ...]


def prepare_out(out: Path, spec: SweepSpec | None, *, force: bool, resume: bool) -> SweepSpec:
    """Check DIR before any work and return the sweep to run into it.

    A DIR holding the same sweep (``sweep.json``) is continued; one holding another sweep is
    refused, naming what differs; any other non-empty DIR is refused unless ``force``
    (which also starts a sweep in DIR over). ``spec`` None (``--resume`` without CONFIG):
    the sweep in DIR.
    """
    return prepare_study_out(
        out,
        spec,
        force=force,
        resume=resume,
        spec_file=SPEC_FILE,
        read=SweepSpec.from_json,
        what="sweep",
        hint="CONFIG and --grid",
    )


def run_sweep(
    spec: SweepSpec,
    out: Path,
    executor: Executor,
    *,
    force: bool = False,
    on_done: Callable[[JobResult], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> SweepOutcome:
    """Run the sweep's missing runs on ``executor`` and write its tables and figure.

    ``on_start(total, finished_before)`` is called before the work starts and ``on_done`` as
    each run finishes. Holds DIR's lock for the whole sweep.
    """
    trials = {t.name: t for t in plan_sweep(spec)}
    runs = {name: out / RUNS_DIR / name for name in trials}  # checked by run_path below
    jobs = [
        Job(t.name, run_trial, (t, os.path.abspath(runs[t.name])), cpus=t.cpus)
        for t in trials.values()
    ]

    def tables() -> tuple[list[dict[str, Any]], list[Path]]:
        rows = [trial_row(t, run_path(out, t.name)) for t in trials.values()]
        return rows, write_outputs(out, spec, rows)

    done, (rows, written) = run_study(
        out,
        spec,
        spec_file=SPEC_FILE,
        jobs=jobs,
        finished=lambda job: trial_finished(run_path(out, job.key)),
        executor=executor,
        note="crestrl sweep",
        force=force,
        on_done=on_done,
        on_start=on_start,
        before=lambda: (out / RUNS_DIR).mkdir(exist_ok=True),
        after=tables,
    )
    return SweepOutcome(
        runs=done.total,
        skipped=done.skipped,
        ran=done.ran,
        seconds=done.seconds,
        nodes=tuple(sorted({str(r["node"]) for r in rows})),
        written=tuple(written),
    )


def make_spec(
    config: Config,
    grid: Sequence[str],
    *,
    seeds: int,
    eval_episodes: int,
    eval_seed: int,
    source: str,
) -> SweepSpec:
    """The spec of a sweep of ``config`` (resolved, --set and --seed applied)."""
    return SweepSpec(
        base_toml=config.to_toml(),
        grid=parse_grid(grid),
        seeds=seeds,
        eval_episodes=eval_episodes,
        eval_seed=eval_seed,
        source=source,
    )
