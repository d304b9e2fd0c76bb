"""``crestrl bench`` section ``collective``: world steps per second of ``leaders_coa`` and
``leaders_followers`` training (the scenario's DDPG set-up, updates included, one torch thread)
on the paper's C3a fields against each cheap scheme (``c3a.scheme``,
docs/model/cheap-fields.md 2.18), on one numba thread and the declared training set-up also on every
numba thread, set-ups alternating; and the angle between the C3a directions sensed on each cheap
scheme and on the paper's fields along recorded agent-based trajectories.

``collective_train_speedup`` is leaders_followers, paper fields on one thread / the declared
training set-up (``TRAINING_SETUP``, every numba thread), ``collective_train_speedup_one_thread``
the same set-up on one thread, and ``c3a_direction_error_deg`` its mean angle. The section also
runs :mod:`crestrl.bench.cores`: training on one against two simulator threads, and 3.3
evaluation one episode at a time against batched.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from crestrl.bench import cores, timing
from crestrl.bench.settings import BenchSettings, Progress, Section
from crestrl.bench.tables import capitalised, ratio_table, table

__all__ = [
    "C3A_SETUPS",
    "COLLECTIVE_SCENARIOS",
    "COLLECTIVE_TRAIN",
    "SECTION",
    "SUMMARY_KEYS",
    "TRAINING_SETUP",
    "run",
]

#: The scenarios whose training is timed.
COLLECTIVE_SCENARIOS = ("leaders_coa", "leaders_followers")

#: The C3a set-ups timed side by side: the paper's fields and each cheap scheme
#: (docs/model/cheap-fields.md 2.18), as config overrides.
C3A_SETUPS: dict[str, tuple[str, ...]] = {
    "paper fields": (),
    "coarse fields": ("c3a.scheme=coarse",),
    "window fields": ("c3a.scheme=window",),
    # The compiled learners (leader_agent.backend, equal to torch up to float32 rounding).
    "window fields, numba learners": (
        "c3a.scheme=window",
        "leader_agent.backend=numba",
        "follower_agent.backend=numba",
    ),
    # The same on every numba thread (train.sim_threads = 0, the default: both cores here).
    "window fields, numba learners, all cores": (
        "c3a.scheme=window",
        "leader_agent.backend=numba",
        "follower_agent.backend=numba",
        "train.sim_threads=0",
    ),
}
#: The declared training set-up that ``collective_train_speedup`` and
#: ``c3a_direction_error_deg`` report (its c3a keys at their defaults), and the same on one
#: thread (``collective_train_speedup_one_thread``).
TRAINING_SETUP = "window fields, numba learners, all cores"
ONE_THREAD_SETUP = "window fields, numba learners"
#: Training as the scenario declares it, with updates from the first rounds and no budget end,
#: on one numba thread unless a set-up says otherwise.
COLLECTIVE_TRAIN = (
    "train.sim_threads=1",
    "leader_agent.learning_starts=500",
    "follower_agent.learning_starts=500",
    "train.total_env_steps=1000000000",
    "train.log_every=1000000000",
    "train.checkpoint_every=1000000000",
)

#: The summary keys of bench.json this section fills (its cores part's included).
SUMMARY_KEYS = (
    "collective_train_speedup",
    "collective_train_speedup_one_thread",
    "c3a_direction_error_deg",
    "collective_train_speedups",
    "c3a_direction_errors_deg",
    *cores.SUMMARY_KEYS,
)

Part = Callable[
    [BenchSettings, Progress],
    tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]],
]


def _collective_runner(
    workdir: Path, scenario: str, settings: Sequence[str]
) -> tuple[Callable[[int], float], int]:
    """A trainer of ``scenario`` past learning_starts and its numba thread count; ``run(n)``
    times n training steps on that many threads and returns the seconds per world step."""
    from crestrl.config import load_config
    from crestrl.training.trainer import Trainer

    cfg = load_config(scenario, list(settings))
    workdir.mkdir(parents=True, exist_ok=True)
    trainer = Trainer(cfg, workdir)  # sets numba's thread count to its own (train.sim_threads)
    threads = trainer.sim_threads
    while not all(a.ready for a in trainer.agents.values()):
        trainer.step()

    def run(n: int) -> float:
        # Trainers built later set other counts: each run restores its own.
        with timing.numba_threads(threads):
            before = trainer.c.env_steps
            t0 = time.perf_counter()
            for _ in range(n):
                trainer.step()
            return (time.perf_counter() - t0) / (trainer.c.env_steps - before)

    return run, threads


def _collective_training(
    s: BenchSettings, progress: Progress
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]]:
    """World steps per second of training, paper fields on one thread against each cheap
    scheme (on one thread, and the declared set-up on every numba thread)."""
    import torch

    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    speedups: dict[str, float] = {}
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with timing.numba_threads(1), tempfile.TemporaryDirectory(prefix="crestrl-bench-") as tmp:
            for scenario in COLLECTIVE_SCENARIOS:
                worlds = [f"train.n_worlds={s.collective_worlds}"] if s.collective_worlds else []
                runners = {}
                threads_of = {}
                for name, sets in C3A_SETUPS.items():
                    progress(f"collective: {scenario}, {name}, warming up")
                    runners[name], threads_of[name] = _collective_runner(
                        Path(tmp) / f"{scenario}-{name}",
                        scenario,
                        [*COLLECTIVE_TRAIN, *worlds, *sets],
                    )
                    runners[name](max(1, s.collective_steps // 4))
                t: dict[str, list[float]] = {name: [] for name in C3A_SETUPS}
                for k in range(s.collective_repeats):
                    progress(f"collective: {scenario} {k + 1}/{s.collective_repeats}")
                    for name, runner in runners.items():
                        t[name].append(1.0 / runner(s.collective_steps))
                for name in C3A_SETUPS:
                    n = threads_of[name]
                    rows.append(
                        timing.row(
                            f"{scenario}, training, {name}, {n} numba thread{'s' * (n > 1)}",
                            "world steps/s",
                            t[name],
                            scenario=scenario,
                            setup=name,
                            threads=n,
                        )
                    )
                for name in C3A_SETUPS:
                    if name == "paper fields":
                        continue
                    ratios.append(
                        timing.ratio(
                            f"{scenario}: {name} / paper fields (training world steps/s)",
                            t[name],
                            t["paper fields"],
                        )
                    )
                    speedups[f"{scenario}/{name}"] = ratios[-1]["median"]
    finally:
        torch.set_num_threads(threads)
    summary = {
        "collective_train_speedup": speedups[f"leaders_followers/{TRAINING_SETUP}"],
        "collective_train_speedup_one_thread": speedups[f"leaders_followers/{ONE_THREAD_SETUP}"],
        "collective_train_speedups": speedups,
    }
    return rows, ratios, summary


def _c3a_keys(sets: Sequence[str]) -> tuple[str, ...]:
    """The ``c3a.*`` overrides of a set-up: what decides its fields."""
    return tuple(x for x in sets if x.startswith("c3a."))


def _collective_directions(
    s: BenchSettings, progress: Progress
) -> tuple[list[dict[str, Any]], list[dict[str, Any]], dict[str, Any]]:
    """The angle between the C3a directions sensed on each cheap scheme and on the paper's
    fields, along agent-based trajectories recorded on the paper's fields."""
    from crestrl.config import load_config
    from crestrl.experiments.fidelity import compare, record, replay

    rows: list[dict[str, Any]] = []
    errors: dict[str, float] = {}
    episodes, steps = s.collective_record
    # One comparison per distinct set of fields (set-ups that differ only in the learner
    # share their fields).
    fields = {_c3a_keys(sets): name for name, sets in reversed(C3A_SETUPS.items())}
    with timing.numba_threads(1):
        for scenario in COLLECTIVE_SCENARIOS:
            progress(f"collective: recording {episodes} agent-based {scenario} episodes")
            base = load_config(scenario)
            rec = record(base, episodes, 0, steps)
            for name, sets in C3A_SETUPS.items():
                if not _c3a_keys(sets):
                    continue
                if fields[_c3a_keys(sets)] != name:
                    errors[f"{scenario}/{name}"] = errors[f"{scenario}/{fields[_c3a_keys(sets)]}"]
                    continue
                got = compare(rec, replay(load_config(scenario, list(sets)), rec))
                rows.append(
                    {
                        "name": f"{scenario}, {name}: sensed C3a direction vs paper fields",
                        "scenario": scenario,
                        "setup": name,
                        **got,
                    }
                )
                errors[f"{scenario}/{name}"] = got["mean_deg"]
    summary = {
        "c3a_direction_error_deg": errors[f"leaders_followers/{TRAINING_SETUP}"],
        "c3a_direction_errors_deg": errors,
    }
    return rows, [], summary


# The parts of the collective section, run in this order; each returns (rows, ratios, summary).
# Rows of other set-ups (numba threads, batched evaluation) join as further parts.
COLLECTIVE_PARTS: tuple[Part, ...] = (_collective_training, _collective_directions)


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Training world steps/s of 3.2 and 3.3 on the paper's fields and on the cheap schemes,
    and how far the cheap schemes sense from the paper's fields."""
    try:
        import torch  # noqa: F401
    except ImportError:
        reason = "torch is not installed (the 'train' extra)"
        return {**timing.skipped(reason), "summary": {k: None for k in SUMMARY_KEYS}}
    rows: list[dict[str, Any]] = []
    ratios: list[dict[str, Any]] = []
    directions: list[dict[str, Any]] = []
    summary: dict[str, Any] = {}
    for part in COLLECTIVE_PARTS:
        r, q, m = part(s, progress)
        (directions if part is _collective_directions else rows).extend(r)
        ratios.extend(q)
        summary.update(m)
    both = cores.run(s, progress)
    summary.update(both.pop("summary"))
    return {
        "status": "ok",
        "unit": "world steps per second of crestrl training (one env step of one world; a "
        "training step over W worlds counts W), updates and acting included, one torch "
        "thread and the numba threads each row names; set-ups alternate within each round",
        "rows": rows,
        "ratios": ratios,
        "directions": directions,
        "direction_case": f"agent-based episodes of seed 0 recorded on the paper's fields "
        f"({s.collective_record[0]} episodes, up to {s.collective_record[1]} steps), replayed "
        "on each scheme: angle between the sensed C3a gradients over moving cells where both "
        "have a cue (mean, 95th percentile) and the fraction of cell-steps where exactly one "
        "has none",
        "summary": summary,
        # one against two simulator threads, and batched 3.3 evaluation (crestrl.bench.cores)
        "cores": both,
    }


def markdown(sec: dict[str, Any], result: dict[str, Any]) -> list[str]:
    """The cores tables and the sensed-direction table of ``bench.md``."""
    del result
    lines: list[str] = []
    if sec.get("cores"):
        both = sec["cores"]
        lines += ["", "### Both cores: simulator threads and batched evaluation", ""]
        lines += [capitalised(both["case"]) + ".", ""]
        lines += table(both["rows"])
        lines += ratio_table(both["ratios"])
    if sec.get("directions"):
        lines += ["", capitalised(sec["direction_case"]) + ".", ""]
        lines += [
            "| scheme | mean (deg) | 95th percentile (deg) | no-cue disagreement | cell-steps |",
            "|---|---|---|---|---|",
        ]
        for d in sec["directions"]:
            lines.append(
                f"| {d['name']} | {d['mean_deg']:.3g} | {d['p95_deg']:.3g} | "
                f"{d['no_cue_disagreement']:.4f} | {d['cell_steps']} |"
            )
    return lines


#: The section as ``crestrl bench`` runs it.
SECTION = Section(
    "collective",
    "Collective stages: the C3a fields of 3.2 and 3.3 training",
    SUMMARY_KEYS,
    run,
    markdown,
)
