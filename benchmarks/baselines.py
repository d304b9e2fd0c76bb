"""Third-party learners on crestrl's envs, beside the agent-based model: docs/results/baselines.md.

Stable-Baselines3 TD3, SAC and PPO learn ``crestrl/SingleLeader-v0`` (paper 3.1) through the
env options a generic learner needs (``action='direction'``, ``action_repeat=10``, training
episodes capped at 2,000 world steps), and parameter-shared PPO learns ``leaders_coa`` (paper
3.2, ten leaders) through the PettingZoo env with ``keep_arrived=True`` (our black death) and
SuperSuit's ``pettingzoo_env_to_vec_env_v1``. Every learner is then evaluated like the
agent-based model (gradient following, the paper's baseline) on the same starts: the fraction
of cells that arrive, the mean return and the mean absolute angle between the policy's force
direction and the Sdf1 gradient on a 20 x 20 grid (:func:`crestrl.experiments.evaluate.
direction_errors`). Our own DDPG is quoted from docs/results/report.json (``crestrl reproduce``).

    python benchmarks/baselines.py --out docs/results            # the committed table
    python benchmarks/baselines.py --budget smoke --out runs/bl  # every path, in a minute

Needs the ``clients`` extra: ``pip install -c constraints.txt -e '.[clients]'``.

``--marl`` runs the BenchMARL study instead (:mod:`crestrl.integrations.benchmarl`; every
variant is in :data:`MARL_VARIANTS`): MAPPO, IPPO and MADDPG with BenchMARL's defaults on
``leaders_coa`` (12,000 frames: decisions of the ten leaders, 120,000 world steps, the
parameter-shared PPO's budget above) and ``leaders_followers`` (3,000 frames), 3 seeds each;
the recipe (each algorithm with the progress reward, :class:`~crestrl.integrations.benchmarl.
ProgressReward`), 3 seeds each; MADDPG started from the shipped 3.1 actor; and one seed of
each factor (the training horizon, the local reward, the action repeat). Training runs on the
window C3a fields; every trained policy is then evaluated by crestrl on the paper's fields
and the starts of the rows above. It writes the marl-eval JSON of every run, merged, to
``OUT/baselines_marl.json``, the rows to ``OUT/baselines_marl_runs.json``, the learning
curves to ``OUT/baselines_marl.png``, and baselines.md again (``--render`` alone rewrites
baselines.md from the kept JSON files and ``--report``). Each finished run's row is kept in
``--work``; a later invocation trains only the runs missing there::

    python benchmarks/baselines.py --marl --jobs 2 --out docs/results   # 31 runs
    python benchmarks/baselines.py --marl --budget smoke --out runs/bl-marl   # 10 runs, minutes

It needs the ``benchmarl`` extra, in a virtualenv of its own (its TorchRL conflicts with the
``clients`` one): ``pip install -c constraints.txt -e '.[benchmarl]'`` (``make test-marl``
makes ``.venv-marl``).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import importlib.metadata
import importlib.util
import json
import os
import platform
import re
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.config import load_config
from crestrl.envs import BatchEnv, task
from crestrl.experiments.evaluate import direction_errors
from crestrl.io import atomic
from crestrl.policies.rules import GradientPolicy

# The env options a generic learner trains with (docs/guide/environments.md).
ACTION = "direction"
REPEAT = 10
TRAIN_MAX_STEPS = {"single_leader": 2000, "leaders_coa": 600, "leaders_followers": 600}
EVAL_MAX_STEPS = {"single_leader": 10_000, "leaders_coa": 1500, "leaders_followers": 1500}
EVAL_SEED = 2027  # root seed of the evaluation starts, shared by every policy


@dataclass(frozen=True)
class Budget:
    single_steps: dict[str, int]  # decisions (env steps of the repeat env) per algorithm
    coa_steps: int  # agent decisions of the parameter-shared PPO
    eval_single: int  # evaluation episodes
    eval_coa: int


BUDGETS = {
    "full": Budget({"TD3": 30_000, "SAC": 30_000, "PPO": 200_000}, 120_000, 200, 16),
    "smoke": Budget({"TD3": 300, "SAC": 300, "PPO": 512}, 640, 4, 2),
}

# What each row trains (the settings of train_single and train_coa); SB3 defaults otherwise.
POLICY_LABELS = {
    "TD3": "TD3, 256-256, lr 1e-3, batch 256, gamma 0.98, noise 0.1",
    "SAC": "SAC, 256-256, lr 1e-3, batch 256, gamma 0.98",
    "PPO": "PPO, 64-64, 8 envs x 256 steps, batch 256, gamma 0.98",
    "PPO-shared": "PPO parameter-shared, 64-64, keep_arrived + SuperSuit, 2 envs x 10 leaders",
}

# {group: (B, n_g, D_g)} observations -> (B, N, A) actions of all NC cells, leaders first
Act = Callable[[dict[str, np.ndarray], BatchEnv], np.ndarray]


def _version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def _environment(*packages: str) -> dict[str, Any]:
    """The machine and the versions of ``packages`` a baselines run records beside its rows."""
    return {
        "python": platform.python_version(),
        "cpu": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        **{name: _version(name) for name in packages},
    }


def _say(msg: str) -> None:
    print(f"[baselines {time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ evaluation


def evaluate(
    scenario: str, act: Act, episodes: int, max_steps: int | None = None
) -> dict[str, float]:
    """Arrived fraction, mean return (paper reward, summed per cell) and mean arrival step of
    the first episode of each of ``episodes`` worlds, episodes 0.. of :data:`EVAL_SEED`,
    capped at ``max_steps`` world steps (the scenario's :data:`EVAL_MAX_STEPS`)."""
    env = BatchEnv(
        scenario,
        episodes,
        seed=EVAL_SEED,
        keep_finished=False,
        action=ACTION,
        action_repeat=REPEAT,
        max_steps=max_steps or EVAL_MAX_STEPS[scenario],
    )
    obs = env.reset()
    n = env.n_cells
    done = np.zeros(episodes, dtype=bool)
    returns = np.zeros((episodes, n))
    arrival = np.full((episodes, n), -1, dtype=np.int64)
    while not done.all():
        obs_next, rewards, _, _, info = env.step(act(obs, env))
        returns[~done] += rewards[~done]
        new = info["ended"] & ~done
        arrival[new] = info["arrival_step"][new]
        done |= info["ended"]
        obs = obs_next
    arrived = arrival >= 0
    return {
        "arrived_fraction": float(arrived.mean()),
        "arrived_fraction_by_group": {
            g.name: float(arrived[:, g.cells].mean()) for g in env.groups
        },
        "mean_return": float(returns.mean()),
        "mean_arrival_step": float(arrival[arrived].mean()) if arrived.any() else float("nan"),
        "eval_episodes": episodes,
    }


class _Directions:
    """What :func:`direction_errors` asks of a policy: unit directions for observations."""

    def __init__(self, predict: Callable[[np.ndarray], np.ndarray]) -> None:
        self.predict = predict

    def policy_directions(self, obs: np.ndarray, target: bool = False) -> np.ndarray:
        del target
        return task.action_to_direction(self.predict(np.asarray(obs, np.float32)), ACTION)


def direction_error(scenario: str, predict: Callable[[np.ndarray], np.ndarray]) -> float:
    """Mean absolute angle (deg) between the policy's directions and the Sdf1 gradient."""
    cfg = load_config(scenario, [f"env.action={ACTION}"])
    return float(direction_errors(cfg, _Directions(predict))["direction_error_deg"])


def _rule_predict(obs: np.ndarray) -> np.ndarray:
    """The gradient rule on the probe grid (no other cells, so no C3a): the Sdf1 feature."""
    return obs[:, 2:4]


def rule_actions(obs: dict[str, np.ndarray], env: BatchEnv) -> np.ndarray:
    """The agent-based model: directions of :class:`GradientPolicy` as 'direction' actions."""
    del obs
    return GradientPolicy(env.world.w_local).act(env.sensing)


def model_actions(model: Any) -> Act:
    def act(obs: dict[str, np.ndarray], env: BatchEnv) -> np.ndarray:
        del env
        b, n, d = obs["leader"].shape
        a, _ = model.predict(obs["leader"].reshape(b * n, d), deterministic=True)
        return np.asarray(a, dtype=np.float64).reshape(b, n, -1)

    return act


def model_predict(model: Any) -> Callable[[np.ndarray], np.ndarray]:
    return lambda obs: np.asarray(model.predict(obs, deterministic=True)[0])


# ------------------------------------------------------------------------------ training


def _single_env(seed: int) -> Any:
    import gymnasium as gym

    env = gym.make(
        "crestrl/SingleLeader-v0",
        action=ACTION,
        action_repeat=REPEAT,
        max_steps=TRAIN_MAX_STEPS["single_leader"],
    )
    env.reset(seed=seed)
    return env


def train_single(algo: str, steps: int, seed: int) -> tuple[Any, float]:
    """One SB3 learner on SingleLeader-v0; (model, wall seconds)."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.noise import NormalActionNoise

    net = {"net_arch": [256, 256]}
    t0 = time.perf_counter()
    if algo == "PPO":
        venv = make_vec_env(lambda: _single_env(seed), n_envs=8, seed=seed)
        model: Any = sb3.PPO(
            "MlpPolicy",
            venv,
            n_steps=256,
            batch_size=256,
            gamma=0.98,
            learning_rate=3e-4,
            policy_kwargs={"net_arch": [64, 64]},
            seed=seed,
            device="cpu",
        )
    else:
        venv = make_vec_env(lambda: _single_env(seed), n_envs=1, seed=seed)
        common = {
            "learning_rate": 1e-3,
            "buffer_size": 100_000,
            "learning_starts": 1000,
            "batch_size": 256,
            "gamma": 0.98,
            "policy_kwargs": net,
            "seed": seed,
            "device": "cpu",
        }
        if algo == "TD3":
            noise = NormalActionNoise(np.zeros(2), 0.1 * np.ones(2))
            model = sb3.TD3("MlpPolicy", venv, action_noise=noise, **common)
        else:
            model = sb3.SAC("MlpPolicy", venv, **common)
    model.learn(total_timesteps=steps, progress_bar=False)
    return model, time.perf_counter() - t0


def train_coa(steps: int, seed: int) -> tuple[Any, float]:
    """Parameter-shared PPO on leaders_coa: one policy for all ten leaders."""
    import stable_baselines3 as sb3
    import supersuit as ss
    from stable_baselines3.common.utils import set_random_seed

    from crestrl.envs import parallel_env

    t0 = time.perf_counter()
    penv = parallel_env(
        "leaders_coa",
        keep_arrived=True,
        action=ACTION,
        action_repeat=REPEAT,
        max_steps=TRAIN_MAX_STEPS["leaders_coa"],
    )
    penv.reset(seed=seed)
    venv = ss.pettingzoo_env_to_vec_env_v1(penv)
    venv = ss.concat_vec_envs_v1(venv, 2, num_cpus=0, base_class="stable_baselines3")
    set_random_seed(seed)  # SuperSuit's vec env has no seed(): seed torch and NumPy here
    model = sb3.PPO(
        "MlpPolicy",
        venv,
        n_steps=64,
        batch_size=320,
        gamma=0.98,
        learning_rate=3e-4,
        policy_kwargs={"net_arch": [64, 64]},
        device="cpu",
    )
    model.learn(total_timesteps=steps, progress_bar=False)
    return model, time.perf_counter() - t0


# ------------------------------------------------------------------------------ our DDPG


def _ddpg_from_report(report: Path) -> dict[str, Any]:
    """Our DDPG's numbers, one entry per training seed, as ``crestrl reproduce`` reported
    them in ``report`` (not re-run here): 3.1's direction error, arrived fraction and mean
    arrival step; 3.2's CoA groups that never reach 90 % arrived and their median steps to
    90 % (the learned CoA policy of the first 3.2-slower comparison)."""
    if not report.exists():
        return {}
    claims = json.loads(report.read_text(encoding="utf-8"))["claims"]

    def by_seed(claim_id: str) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        for c in claims:
            if c["id"] == claim_id and c["policy"].startswith("learned"):
                return c, list(c["numbers"].get("numbers_by_seed", [c["numbers"]]))
        return {}, []

    _, directions = by_seed("3.1-directions")
    _, arrival = by_seed("3.1-arrival")
    slower, coa = by_seed("3.2-slower")
    episodes = re.match(r"(\d+) paired episodes", slower.get("test", ""))
    out: dict[str, Any] = {}
    if directions and arrival:
        out["single_leader"] = [
            {
                "direction_error_deg": d["direction_error_deg"],
                "arrived_fraction": a["arrived_fraction"],
                "mean_arrival_step": a["mean_arrival_steps"],
            }
            for d, a in zip(directions, arrival, strict=True)
        ]
    if coa and episodes:
        out["leaders_coa"] = {
            "episodes": int(episodes.group(1)),
            "never_90": [n["never_reached_90pct_coa"] for n in coa],
            "median_steps_to_90": [n["median_steps_to_90pct_coa"] for n in coa],
        }
    return out


# ------------------------------------------------------------------------------ main


def run(budget: Budget, seed: int, report: Path) -> dict[str, Any]:
    rows: list[dict[str, Any]] = []
    sb3_version = _version("stable-baselines3")
    _say("agent-based model")
    for scenario, episodes in (
        ("single_leader", budget.eval_single),
        ("leaders_coa", budget.eval_coa),
    ):
        rows.append(
            {
                "scenario": scenario,
                "policy": "agent-based model (gradient rule)",
                "library": f"crestrl {_version('crestrl')}",
                "env_steps": 0,
                "wall_seconds": 0.0,
                "direction_error_deg": direction_error(scenario, _rule_predict),
                **evaluate(scenario, rule_actions, episodes),
            }
        )
    for algo, steps in budget.single_steps.items():
        _say(f"SB3 {algo} on SingleLeader-v0: {steps} env steps")
        model, wall = train_single(algo, steps, seed)
        _say(f"SB3 {algo}: trained in {wall:.0f} s; evaluating")
        rows.append(
            {
                "scenario": "single_leader",
                "policy": POLICY_LABELS[algo],
                "library": f"stable-baselines3 {sb3_version}",
                "env_steps": steps,
                "world_steps": steps * REPEAT,
                "wall_seconds": wall,
                "direction_error_deg": direction_error("single_leader", model_predict(model)),
                **evaluate("single_leader", model_actions(model), budget.eval_single),
            }
        )
    _say(f"parameter-shared PPO on leaders_coa: {budget.coa_steps} agent steps")
    model, wall = train_coa(budget.coa_steps, seed)
    _say(f"PPO leaders_coa: trained in {wall:.0f} s; evaluating")
    rows.append(
        {
            "scenario": "leaders_coa",
            "policy": POLICY_LABELS["PPO-shared"],
            "library": f"stable-baselines3 {sb3_version}, SuperSuit {_version('supersuit')}",
            "env_steps": budget.coa_steps,
            "world_steps": budget.coa_steps * REPEAT // load_config("leaders_coa").n_cells,
            "wall_seconds": wall,
            "direction_error_deg": direction_error("leaders_coa", model_predict(model)),
            **evaluate("leaders_coa", model_actions(model), budget.eval_coa),
        }
    )
    return {"rows": rows, "ddpg": _ddpg_from_report(report)}


def _fmt(x: Any, digits: int = 3) -> str:
    if x is None or (isinstance(x, float) and not np.isfinite(x)):
        return "n/a"
    if isinstance(x, int):
        return f"{x:,}"
    if abs(x) < 0.005:
        return "0.00"
    return f"{x:.{digits}g}"


def _reading(rows: list[dict[str, Any]]) -> str:
    """One paragraph on what the table shows, computed from its rows."""
    third = [r for r in rows if r["library"].startswith("stable-baselines3")]
    single = [r for r in third if r["scenario"] == "single_leader"]
    good = [r["policy"].split(",")[0] for r in single if r["arrived_fraction"] >= 0.9]
    rule = {r["scenario"]: r for r in rows if r["policy"].startswith("agent-based")}
    out = (
        f"On single_leader {len(good)} of {len(single)} third-party learners "
        f"({', '.join(good) or 'none'}) bring at least 90 % of the cells to the placode, with "
        "returns within "
        f"{max(abs(r['mean_return'] - rule['single_leader']['mean_return']) for r in single):.2g}"
        " of the agent-based model's."
    )
    for r in third:
        if r["scenario"] == "leaders_coa":
            out += (
                f" The parameter-shared PPO on leaders_coa ran whole ten-leader episodes through "
                f"`keep_arrived` for {r['wall_seconds'] / 60:.0f} minutes ({r['env_steps']:,} "
                f"agent decisions) and brought {r['arrived_fraction']:.0%} of the leaders to the "
                f"placode (agent-based model: {rule['leaders_coa']['arrived_fraction']:.0%}); "
                "a world step with C3a costs about 0.4 ms per cell, so this budget is small."
            )
    return out


def render_markdown(result: dict[str, Any]) -> str:
    env = result["environment"]
    lines = [
        "# Third-party learners on crestrl's envs",
        "",
        f"Written by `{result['command']}` in {result['wall_minutes']:.1f} min on "
        f"{env['cpu']} ({env['cpus']} CPUs shared with other work, one torch thread); "
        f"crestrl {env['crestrl']}, Stable-Baselines3 {env['stable-baselines3']}, SuperSuit "
        f"{env['supersuit']}, torch {env['torch']}, Gymnasium {env['gymnasium']}, PettingZoo "
        f"{env['pettingzoo']}; seed {result['seed']}, budget `{result['budget']}`.",
        "",
        f"Every learner trains with `action='{ACTION}'` and `action_repeat={REPEAT}` (each "
        "decision held for 10 world steps, rewards summed), the paper's reward (-0.1 per world "
        "step, 0 on arrival) and training episodes capped at "
        f"{TRAIN_MAX_STEPS['single_leader']:,} world steps (single_leader) or "
        f"{TRAIN_MAX_STEPS['leaders_coa']:,} (leaders_coa). Each policy, deterministic, is then "
        "evaluated on the same starts (episodes 0.. of root seed "
        f"{EVAL_SEED}) with the episode capped at {EVAL_MAX_STEPS['single_leader']:,} world "
        f"steps (single_leader, the paper's cap) or {EVAL_MAX_STEPS['leaders_coa']:,} "
        "(leaders_coa). *env steps*: decisions the learner took (for the parameter-shared PPO, "
        "agent decisions summed over the ten leaders); *return*: the paper reward summed over "
        "an evaluation episode, per cell; *arrived*: the fraction of cells that reached the "
        "placode; *direction error*: mean absolute angle between the policy's force direction "
        "and the Sdf1 gradient on a 20 x 20 grid of lone-cell positions.",
        "",
        "| scenario | policy | library | env steps (world steps) | wall time | return | "
        "arrived | mean arrival step | direction error |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        steps = "-" if not r["env_steps"] else f"{r['env_steps']:,} ({r['world_steps']:,})"
        wall = "-" if not r["wall_seconds"] else f"{r['wall_seconds'] / 60:.1f} min"
        lines.append(
            f"| {r['scenario']} | {r['policy']} | {r['library']} | {steps} | {wall} | "
            f"{_fmt(r['mean_return'])} | {r['arrived_fraction']:.3f} "
            f"({r['eval_episodes']} episodes) | {_fmt(r['mean_arrival_step'])} | "
            f"{_fmt(r['direction_error_deg'])} deg |"
        )
    seeds = result["ddpg"].get("single_leader")
    if seeds:
        steps = [d["mean_arrival_step"] for d in seeds]
        arrived = ", ".join(f"{d['arrived_fraction']:.3f}" for d in seeds)
        errors = ", ".join(_fmt(d["direction_error_deg"]) for d in seeds)
        lines.append(
            f"| single_leader | crestrl DDPG (report.md), {len(seeds)} training seeds | crestrl "
            f"{env['crestrl']} | see report | see report | "
            f"{_fmt(-0.1 * (float(np.mean(steps)) - 1))} | {arrived} (10,000 episodes each) | "
            f"{', '.join(_fmt(x) for x in steps)} | {errors} deg |"
        )
    coa = result["ddpg"].get("leaders_coa")
    if coa:
        reached = ", ".join(str(coa["episodes"] - n) for n in coa["never_90"])
        medians = ", ".join(f"{float(m):,g}" for m in coa["median_steps_to_90"])
        lines.append(
            f"| leaders_coa | crestrl DDPG (report.md), {len(coa['never_90'])} training seeds "
            f"| crestrl {env['crestrl']} | see report | see report | - | groups at 90 % "
            f"arrived by step 1,500: {reached} of {coa['episodes']} (median steps to 90 %: "
            f"{medians}) | - | - |"
        )
    lines += [
        "",
        _reading(result["rows"]),
        "",
        "The DDPG rows are quoted from `crestrl reproduce` (docs/results/report.md: its own "
        "starts, a decision every world step at evaluation, training budgets in "
        "[docs/model/collective.md 2.12](../model/collective.md#model-2.12)), not re-run here; "
        "every other row comes from this one run.",
        "",
    ]
    if result.get("marl"):
        lines += render_marl_section(result["marl"])
    return "\n".join(lines)


# ------------------------------------------------------------------------------ BenchMARL

MARL_TASKS = ("leaders_coa", "leaders_followers")
MARL_ALGORITHMS = ("mappo", "ippo", "maddpg")
# Episodes of crestrl's evaluation of each trained policy (cap 1,500 world steps, as the other rows)
MARL_EVAL_EPISODES = {"leaders_coa": 16, "leaders_followers": 8}
# At most this many of the budget's seeds per task: a leaders_followers run (twenty cells, its
# evaluation to the cap) costs about as much as a leaders_coa one, and the study fits a session
MARL_TASK_SEEDS = {"leaders_coa": 3, "leaders_followers": 1}
# The recipe's shaping (crestrl.integrations.benchmarl.ProgressReward): k per box unit closed
PROGRESS_K = 10.0
TRANSFER_ACTOR = "seed0/single_leader"  # the shipped 3.1 actor the transfer run starts from
# The transferred actor's outputs u are scaled by this before MADDPG's tanh: the force
# direction is u / |u| for crestrl's actor and tanh(c u) / |tanh(c u)| here, the same to
# within a small angle while c |u| is small (measured on the probe grid, row 'transfer').
TRANSFER_OUT_SCALE = 0.05


@dataclass(frozen=True)
class MarlVariant:
    """One column of the BenchMARL study: an algorithm with changes to the task, the
    experiment or the algorithm, trained on ``tasks`` for ``seeds`` of the budget's seeds
    (``None``: all) at ``frames_factor`` times the budget's frames."""

    name: str  # its key in the marl-eval JSON (the algorithm's, for the library defaults)
    algorithm: str
    study: str  # 'defaults', 'recipe', 'transfer' or 'factor'
    label: str
    tasks: tuple[str, ...] = MARL_TASKS
    seeds: int | None = None
    frames_factor: int = 1
    task_keys: dict[str, Any] = dataclasses.field(default_factory=dict)
    experiment_keys: dict[str, Any] = dataclasses.field(default_factory=dict)
    algorithm_keys: dict[str, Any] = dataclasses.field(default_factory=dict)
    transfer: bool = False


MARL_VARIANTS = (
    *(MarlVariant(a, a, "defaults", f"{a.upper()}, BenchMARL's defaults") for a in MARL_ALGORITHMS),
    *(
        MarlVariant(
            f"{a}_progress",
            a,
            "recipe",
            f"{a.upper()}, the recipe: BenchMARL's defaults and the progress reward k = "
            f"{PROGRESS_K:g}",
            tasks=("leaders_coa",),
            seeds=1 if a == "maddpg" else None,  # MADDPG's run costs twice the others'
            task_keys={"progress_reward": PROGRESS_K},
        )
        for a in MARL_ALGORITHMS
    ),
    MarlVariant(
        "mappo_progress_repeat5",
        "mappo",
        "factor",
        "MAPPO, the recipe with action_repeat 5 (not 10): half the world steps",
        tasks=("leaders_coa",),
        seeds=1,
        task_keys={"progress_reward": PROGRESS_K, "action_repeat": 5},
    ),
    MarlVariant(
        "mappo_reward_scale0.1",
        "mappo",
        "factor",
        "MAPPO, the paper's reward times 0.1",
        tasks=("leaders_coa",),
        seeds=1,
        task_keys={"reward_scale": 0.1},
    ),
    MarlVariant(
        "mappo_horizon1500",
        "mappo",
        "factor",
        "MAPPO, training episodes of 1,500 world steps (not 600)",
        tasks=("leaders_coa",),
        seeds=1,
        task_keys={"max_steps": 1500},
    ),
    MarlVariant(
        "maddpg_transfer",
        "maddpg",
        "transfer",
        f"MADDPG, leaders start from the shipped 3.1 actor ({TRANSFER_ACTOR}, 64-128-64 ReLU)",
        tasks=("leaders_coa",),
        seeds=1,
        transfer=True,
    ),
)


@dataclass(frozen=True)
class MarlBudget:
    frames: dict[str, int]  # per task: decisions of every live agent (BenchMARL frames)
    frames_per_batch: int  # per iteration, over n_envs serial envs
    n_envs: int
    eval_interval: int  # frames between BenchMARL's evaluations, times a variant's frames_factor
    eval_episodes: int
    seeds: int
    eval_scale: float  # fraction of MARL_EVAL_EPISODES crestrl evaluates each policy on
    task_keys: dict[str, Any]  # over every task's YAML keys
    on_policy: dict[str, int]  # minibatch passes and size of MAPPO / IPPO
    off_policy: dict[str, int]  # MADDPG's optimiser steps, batch, memory, random frames


MARL_BUDGETS = {
    # leaders_coa: 12,000 decisions x 10 leaders = 120,000 agent decisions, 120,000 world
    # steps, the parameter-shared PPO's budget above; 600 frames a batch = 10 envs x one
    # 60-decision episode. Training on the window C3a fields (docs/model/cheap-fields.md),
    # about 4x cheaper a step than the paper's; crestrl evaluates on the paper's.
    "full": MarlBudget(
        frames={"leaders_coa": 12_000, "leaders_followers": 3_000},
        frames_per_batch=600,
        n_envs=10,
        eval_interval=1_200,
        eval_episodes=5,
        seeds=3,
        eval_scale=1.0,
        task_keys={"overrides": ["c3a.scheme=window"]},
        on_policy={"on_policy_n_minibatch_iters": 10, "on_policy_minibatch_size": 200},
        off_policy={
            "off_policy_n_optimizer_steps": 100,
            "off_policy_train_batch_size": 256,
            "off_policy_memory_size": 100_000,
            "off_policy_init_random_frames": 600,
        },
    ),
    # Every path: two iterations of 8 frames (2 envs x one 4-decision, 40-step episode).
    "smoke": MarlBudget(
        frames={"leaders_coa": 16, "leaders_followers": 16},
        frames_per_batch=8,
        n_envs=2,
        eval_interval=8,
        eval_episodes=1,
        seeds=1,
        eval_scale=0.125,
        task_keys={"max_steps": 40, "overrides": ["c3a.scheme=window"]},
        on_policy={"on_policy_n_minibatch_iters": 1, "on_policy_minibatch_size": 8},
        off_policy={
            "off_policy_n_optimizer_steps": 2,
            "off_policy_train_batch_size": 8,
            "off_policy_memory_size": 1_000,
            "off_policy_init_random_frames": 0,
        },
    ),
}


@dataclass(frozen=True)
class MarlRun:
    """One BenchMARL training run and its crestrl evaluation."""

    variant: MarlVariant
    task: str
    seed: int
    frames: int
    budget: str

    @property
    def settings(self) -> dict[str, Any]:
        return {
            "variant": dataclasses.asdict(self.variant),
            "task": self.task,
            "seed": self.seed,
            "frames": self.frames,
            "budget": dataclasses.asdict(MARL_BUDGETS[self.budget]),
        }

    @property
    def key(self) -> str:
        digest = hashlib.sha256(json.dumps(self.settings, sort_keys=True).encode()).hexdigest()
        return f"{self.task}-{self.variant.name}-seed{self.seed}-{digest[:10]}"


def marl_plan(
    budget_name: str, seeds: list[int], algorithms: tuple[str, ...], tasks: tuple[str, ...]
) -> list[MarlRun]:
    """Every run of the study, in order: the library defaults, then the other variants whose
    algorithm is among ``algorithms``, each on its tasks among ``tasks``."""
    budget = MARL_BUDGETS[budget_name]
    runs = []
    for t in tasks:
        for v in MARL_VARIANTS:
            if v.algorithm in algorithms and t in v.tasks:
                frames = budget.frames[t] * v.frames_factor
                n = min(v.seeds or len(seeds), MARL_TASK_SEEDS[t])
                runs += [MarlRun(v, t, s, frames, budget_name) for s in seeds[:n]]
    return runs


def marl_experiment_keys(budget: MarlBudget, work: Path) -> dict[str, Any]:
    """BenchMARL experiment keys of a budget (the on- and off-policy ones both set; each
    algorithm reads its own)."""
    return {
        "max_n_iters": None,
        "on_policy_collected_frames_per_batch": budget.frames_per_batch,
        "on_policy_n_envs_per_worker": budget.n_envs,
        "off_policy_collected_frames_per_batch": budget.frames_per_batch,
        "off_policy_n_envs_per_worker": budget.n_envs,
        **budget.on_policy,
        **budget.off_policy,
        "evaluation": True,
        "evaluation_interval": budget.eval_interval,
        "evaluation_episodes": budget.eval_episodes,
        "loggers": ["csv"],
        "create_json": True,
        "save_folder": str(work),
        "checkpoint_interval": 0,
        "checkpoint_at_end": False,
    }


def _merge_task_keys(*parts: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for part in parts:
        for key, value in part.items():
            out[key] = [*out.get(key, []), *value] if key == "overrides" else value
    return out


def _transfer_into(exp: Any) -> dict[str, Any]:
    """Copy the shipped 3.1 actor into a MADDPG experiment's leader policy and its target
    (in place: the loss holds the same tensors the policy acts with); the new C3a input
    columns start at zero weight (as ``train.init_from``), the output layer is scaled by
    :data:`TRANSFER_OUT_SCALE`. Returns the copied actor's description."""
    import torch

    from crestrl.reproduce.pretrained import PACKAGE_SET, load_set
    from crestrl.training.actors import load_actors
    from crestrl.training.learners import widen_inputs

    source = load_set(PACKAGE_SET).run(TRANSFER_ACTOR)
    (agent,) = load_actors(source).values()
    src_cfg = load_config(source / "config.toml")
    old = task.feature_groups(src_cfg)[0].features
    new = task.feature_groups(load_config("leaders_coa"))[0].features
    state = widen_inputs(agent.actor.state_dict(), old, new, task_dim(new))
    layers = sorted({k.rsplit(".", 2)[1] for k in state if k.endswith(".weight")}, key=int)
    loss = exp.losses["leader"]
    with torch.no_grad():
        for which in ("actor_network_params", "target_actor_network_params"):
            params = getattr(loss, which).flatten_keys()
            for i, layer in enumerate(layers):
                scale = TRANSFER_OUT_SCALE if i == len(layers) - 1 else 1.0
                for kind in ("weight", "bias"):
                    dst = params[f"module.0.mlp.params.{layer}.{kind}"]
                    src = state[f"net.{layer}.{kind}"] * scale
                    if dst.shape[-src.dim() :] != src.shape:
                        raise ValueError(f"transfer: {which} layer {layer} has {dst.shape}")
                    dst.data.copy_(src.expand_as(dst))
    return {"actor": f"pretrained:{TRANSFER_ACTOR}", "features": [list(old), list(new)]}


def task_dim(features: tuple[str, ...]) -> int:
    return sum(task.FEATURE_DIMS[f] for f in features)


def marl_actions(exp: Any) -> Act:
    """A BenchMARL policy as the (B, N, A) actions of crestrl's evaluation."""
    from crestrl.integrations.benchmarl import policy_function

    policy = policy_function(exp)

    def act(obs: dict[str, np.ndarray], env: BatchEnv) -> np.ndarray:
        out = policy(obs)
        return np.concatenate([out[g.name] for g in env.groups], axis=1)

    return act


def marl_predict(exp: Any, agents: int) -> Callable[[np.ndarray], np.ndarray]:
    """The leader policy on probe observations (P, D), ``agents`` at a time (BenchMARL's
    policies take one row per agent of the group)."""
    from crestrl.integrations.benchmarl import policy_function

    policy = policy_function(exp)

    def predict(obs: np.ndarray) -> np.ndarray:
        p, d = obs.shape
        pad = (-p) % agents
        x = np.concatenate([obs, np.repeat(obs[-1:], pad, axis=0)]).reshape(-1, agents, d)
        return policy({"leader": x})["leader"].reshape(-1, 2)[:p]

    return predict


def _curve(steps: dict[str, Any]) -> list[dict[str, float]]:
    """BenchMARL's evaluations of one run (window fields): frames, arrived, return."""
    out = []
    for k in sorted((k for k in steps if k.startswith("step_")), key=_step_index):
        s = steps[k]
        point = {
            "frames": int(s["step_count"]),
            "arrived_fraction": float(np.mean(s["arrived_fraction"])),
            "return": float(np.mean(s["return"])),
        }
        for key, value in s.items():
            if key.endswith("_arrived_fraction"):
                point[key] = float(np.mean(value))
        out.append(point)
    return out


def run_marl_one(run: MarlRun, work: Path) -> dict[str, Any]:
    """Train one run with BenchMARL, evaluate its policy with crestrl on the paper's fields
    (the starts of the other rows, cap 1,500), and return its row."""
    import numba
    import torch

    from crestrl.integrations.benchmarl import make_experiment

    torch.set_num_threads(1)
    numba.set_num_threads(1)
    budget = MARL_BUDGETS[run.budget]
    v = run.variant
    _say(f"BenchMARL {v.name} on {run.task}, seed {run.seed}: {run.frames:,} frames")
    policy_model: dict[str, Any] = {}
    if v.transfer:
        policy_model = {"num_cells": [64, 128, 64], "activation_class": torch.nn.ReLU}
    folder = work / "benchmarl" / run.key
    t0 = time.perf_counter()
    exp = make_experiment(
        run.task,
        v.algorithm,
        run.seed,
        task_keys=_merge_task_keys(budget.task_keys, v.task_keys),
        algorithm_keys=v.algorithm_keys,
        policy_model=policy_model,
        **{
            **marl_experiment_keys(budget, folder),
            "max_n_frames": run.frames,
            "evaluation_interval": budget.eval_interval * v.frames_factor,
            **v.experiment_keys,
        },
    )
    transfer = _transfer_into(exp) if v.transfer else None
    exp.run()
    wall = time.perf_counter() - t0
    (path,) = Path(exp.folder_name).glob("*.json")
    raw = json.loads(path.read_text(encoding="utf-8"))
    steps = raw["crestrl"][run.task][v.algorithm][f"seed_{run.seed}"]
    t1 = time.perf_counter()
    n_eval = max(1, round(MARL_EVAL_EPISODES[run.task] * budget.eval_scale))
    evaluation = evaluate(run.task, marl_actions(exp), n_eval)
    agents = load_config(run.task).leaders.count
    row = {
        "key": run.key,
        "task": run.task,
        "variant": v.name,
        "algorithm": v.algorithm,
        "study": v.study,
        "label": v.label,
        "seed": run.seed,
        "frames": int(exp.total_frames),
        "world_steps": int(exp.total_frames) * REPEAT,
        "iterations": int(exp.n_iters_performed),
        "wall_seconds": wall,
        "eval_seconds": time.perf_counter() - t1,
        "curve": _curve(steps),
        "direction_error_deg": direction_error(run.task, marl_predict(exp, agents)),
        "transfer": transfer,
        "settings": run.settings,
        **evaluation,
    }
    # the marl-eval JSON under the variant's name, so that variants of one algorithm coexist
    raw = {"crestrl": {run.task: {v.name: {f"seed_{run.seed}": steps}}}}
    for sub in ("marl-eval", "rows"):
        (work / sub).mkdir(parents=True, exist_ok=True)
    atomic.write_text(work / "marl-eval" / f"{run.key}.json", json.dumps(raw) + "\n")
    atomic.write_text(work / "rows" / f"{run.key}.json", json.dumps(row, indent=2) + "\n")
    _say(
        f"{v.name} on {run.task} seed {run.seed}: {wall:.0f} s, arrived "
        f"{row['arrived_fraction']:.0%} (paper fields), return {row['mean_return']:.3g}"
    )
    return row


def _run_in_worker(run: MarlRun, work: str) -> dict[str, Any]:
    import warnings

    warnings.filterwarnings("ignore")
    return run_marl_one(run, Path(work))


def run_marl(runs: list[MarlRun], work: Path, jobs: int) -> list[dict[str, Any]]:
    """Rows of ``runs``: those already in ``work/rows`` (same settings) are read back, the
    others trained, ``jobs`` at a time, each in a fresh process."""
    import concurrent.futures
    import multiprocessing

    rows: dict[str, dict[str, Any]] = {}
    todo = []
    for r in runs:
        path = work / "rows" / f"{r.key}.json"
        if path.exists():
            rows[r.key] = json.loads(path.read_text(encoding="utf-8"))
        else:
            todo.append(r)
    _say(f"{len(runs)} runs: {len(rows)} done before, {len(todo)} to train, {jobs} at a time")
    ctx = multiprocessing.get_context("spawn")
    pool = concurrent.futures.ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, max_tasks_per_child=1
    )
    with pool:
        futures = {pool.submit(_run_in_worker, r, str(work)): r for r in todo}
        for i, f in enumerate(concurrent.futures.as_completed(futures), 1):
            row = f.result()
            rows[row["key"]] = row
            _say(f"{i} of {len(todo)} trained")
    return [rows[r.key] for r in runs]


def marl_analysis(scenario: str, episodes: int) -> dict[str, Any]:
    """What the reward asks of a leader, measured with crestrl's own rules on the paper's
    fields: the paper return per cell and the arrived fraction of the gradient rule (the
    agent-based model), of following the C3a cue alone (co-attraction: the local reward's
    optimum) and of standing still, for episodes capped at 600 (training) and 1,500 world
    steps; and the range of every observation column along the rule's episodes."""
    out: dict[str, Any] = {"scenario": scenario, "episodes": episodes, "returns": []}
    seen: list[np.ndarray] = []

    def gradient(obs: dict[str, np.ndarray], env: BatchEnv) -> np.ndarray:
        seen.append(obs["leader"].reshape(-1, obs["leader"].shape[-1]))
        return rule_actions(obs, env)

    def c3a_only(obs: dict[str, np.ndarray], env: BatchEnv) -> np.ndarray:
        c3a = env.sensing.c3a.copy()
        c3a[np.hypot(c3a[..., 0], c3a[..., 1]) == 0] = (1.0, 0.0)  # no cue yet: any way
        return c3a

    def still(obs: dict[str, np.ndarray], env: BatchEnv) -> np.ndarray:
        return np.zeros((env.n_worlds, env.n_cells, 2))

    for cap in (600, EVAL_MAX_STEPS[scenario]):
        for name, act in (
            ("gradient rule", gradient),
            ("C3a cue only", c3a_only),
            ("still", still),
        ):
            if name == "still" and cap != 600:
                continue
            got = evaluate(scenario, act, episodes, max_steps=cap)
            out["returns"].append({"policy": name, "max_steps": cap, **got})
        if seen:
            x = np.concatenate(seen)
            group = task.feature_groups(load_config(scenario))[0]
            out["observation"] = {
                "columns": [
                    f"{f}.{i}" for f in group.features for i in range(task.FEATURE_DIMS[f])
                ],
                "mean": x.mean(0).tolist(),
                "std": x.std(0).tolist(),
                "min": x.min(0).tolist(),
                "max": x.max(0).tolist(),
            }
            seen.clear()
    return out


def _step_index(key: str) -> int:
    return int(key.split("_")[1])


def _mean_ci(values: list[float]) -> tuple[float, float | None]:
    """Mean and the half-width of its 95 % t interval over seeds (None for one seed)."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    if len(x) < 2:
        return float(x.mean()), None
    half = stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x))
    return float(x.mean()), float(half)


def _fmt_ci(values: list[float], fraction: bool = False) -> str:
    """``mean ± half-width`` over seeds (the mean alone for one seed); fractions to 0.001."""
    mean, half = _mean_ci(values)

    def fmt(x: float, digits: int) -> str:
        return f"{x:.3f}" if fraction else _fmt(x, digits)

    return fmt(mean, 3) if half is None else f"{fmt(mean, 3)} ± {fmt(half, 2)}"


def marl_groups(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The runs of each (task, variant), in the order of the rows, with their per-seed
    numbers: arrived fraction and return of crestrl's evaluation on the paper's fields, and
    the arrived fraction of BenchMARL's last evaluation (window fields)."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for r in rows:
        g = out.setdefault(
            (r["task"], r["variant"]),
            {
                "task": r["task"],
                "variant": r["variant"],
                "study": r["study"],
                "label": r["label"],
                "seeds": [],
                "frames": r["frames"],
                "world_steps": r["world_steps"],
                "wall_seconds": [],
                "arrived": [],
                "arrived_by_group": [],
                "return": [],
                "last_eval_arrived": [],
                "direction_error_deg": [],
            },
        )
        g["seeds"].append(r["seed"])
        g["wall_seconds"].append(r["wall_seconds"])
        g["arrived"].append(r["arrived_fraction"])
        g["arrived_by_group"].append(r["arrived_fraction_by_group"])
        g["return"].append(r["mean_return"])
        g["last_eval_arrived"].append(r["curve"][-1]["arrived_fraction"] if r["curve"] else 0.0)
        if r["curve"] and "first_eval_arrived" not in g:
            g["first_eval_arrived"] = r["curve"][0]["arrived_fraction"]
        g["direction_error_deg"].append(r["direction_error_deg"])
    return list(out.values())


def _marl_reading(groups: list[dict[str, Any]], analysis: dict[str, Any] | None) -> list[str]:
    """What the BenchMARL rows show, computed from them."""
    coa = [g for g in groups if g["task"] == "leaders_coa"]
    learned = [g for g in coa if g["study"] in ("defaults", "recipe")]
    best = max(learned, key=lambda g: np.mean(g["arrived"])) if learned else None
    out = []
    if best is not None:
        got = float(np.mean(best["arrived"]))
        verdict = "reaches" if got >= 0.9 else "does not reach"
        out.append(
            f"From scratch on leaders_coa the best library learner is {best['label']}: "
            f"{got:.0%} of the leaders arrive (mean of {len(best['seeds'])} seeds, paper "
            f"fields), so it {verdict} the 90 % the recipe asks for."
        )
    by_name = {g["variant"]: g for g in coa}
    if "mappo" in by_name:
        base = float(np.mean(by_name["mappo"]["arrived"]))
        said = []
        for g in coa:
            if g["study"] == "factor":
                said.append(f"{g['label'].split(', ', 1)[1]} {np.mean(g['arrived']):.0%}")
        if said:
            out.append(
                f"One seed of each factor, against MAPPO's {base:.0%} with the defaults: "
                + "; ".join(said)
                + "."
            )
    transfer = next((g for g in coa if g["study"] == "transfer"), None)
    if transfer is not None:
        rows_first = transfer.get("first_eval_arrived")
        first = f" (BenchMARL's first evaluation: {rows_first:.0%})" if rows_first else ""
        out.append(
            f"Started from the shipped 3.1 actor (the paper's transfer, which brings every "
            f"leader home before any training), MADDPG ends its {transfer['frames']:,} frames "
            f"with {np.mean(transfer['arrived']):.0%} arrived{first}: its critic starts from "
            "nothing, and the first 100 actor updates against it undo the transferred "
            f"policy (its output layer, scaled by {TRANSFER_OUT_SCALE:g} to keep MADDPG's "
            "tanh linear, also makes the direction that much more sensitive to them)."
        )
    followers = [g for g in groups if g["task"] == "leaders_followers"]
    if followers:
        best_f = max(float(np.mean(g["arrived"])) for g in followers)
        out.append(
            f"On leaders_followers ({followers[0]['frames']:,} frames, "
            f"{len(followers[0]['seeds'])} seed each) the best library learner brings "
            f"{best_f:.0%} of the cells home; the followers' reward is R_local alone "
            "(w_l = 1), and with the paper's follower rule even the agent-based model's "
            "followers do not arrive in 1,500 steps."
        )
    if analysis:
        r = {(x["policy"], x["max_steps"]): x for x in analysis["returns"]}
        short, long_ = 600, EVAL_MAX_STEPS["leaders_coa"]
        rule, cue = r[("gradient rule", short)], r[("C3a cue only", short)]
        out.append(
            f"Why it is hard: within the {short}-step training episodes the local reward's "
            f"optimum, following the C3a cue (co-attraction), returns {rule_gap(r, short)} of "
            f"the gradient rule's return (-{abs(cue['mean_return']):.3g} against "
            f"-{abs(rule['mean_return']):.3g} per cell) while bringing "
            f"{cue['arrived_fraction']:.0%} of the leaders home; at {long_:,} steps the gap "
            f"is {rule_gap(r, long_)}. The step reward is the same -0.1 everywhere until a "
            "cell arrives, so nothing but an arrival tells a learner which way the placode "
            "is, and a random policy rarely arrives."
        )
        obs = analysis.get("observation")
        if obs:
            out.append(
                "The observations need no normalisation: along the rule's episodes every "
                f"column lies in [{min(obs['min']):.2f}, {max(obs['max']):.2f}] with standard "
                f"deviations {min(obs['std']):.2f} to {max(obs['std']):.2f} (positions are "
                "scaled to the box, cues are unit vectors)."
            )
    return out


def rule_gap(r: dict[tuple[str, int], dict[str, Any]], cap: int) -> str:
    rule, cue = r[("gradient rule", cap)], r[("C3a cue only", cap)]
    return f"{cue['mean_return'] / rule['mean_return']:.2f}x"


def render_marl_section(marl: dict[str, Any]) -> list[str]:
    """The BenchMARL part of baselines.md, from a ``baselines_marl_runs.json``."""
    env = marl["environment"]
    b = marl["budget_settings"]
    groups = marl_groups(marl["rows"])
    lines = [
        "## BenchMARL: MAPPO, IPPO and MADDPG",
        "",
        f"Written by `{marl['command']}` on {env['cpu']} ({env['cpus']} CPUs, "
        f"{marl['jobs']} runs at a time, one torch thread each): {len(marl['rows'])} runs, "
        f"{marl['train_hours']:.1f} h of training and {marl['eval_hours']:.1f} h of crestrl's "
        "evaluation summed over the runs, so about "
        f"{60 * (marl['train_hours'] + marl['eval_hours']) / marl['jobs']:.0f} min of wall "
        f"time at {marl['jobs']} runs at a time; crestrl {env['crestrl']}, BenchMARL "
        f"{env['benchmarl']}, "
        f"TorchRL {env['torchrl']}, TensorDict {env['tensordict']}, torch {env['torch']}, "
        f"PettingZoo {env['pettingzoo']}; budget `{marl['budget']}`.",
        "",
        "crestrl's BenchMARL tasks (`crestrl.integrations.benchmarl`, "
        "[guide](../guide/benchmarl.md)): `action='direction'`, `action_repeat=10`, arrived "
        "agents masked, the paper's rewards, training episodes of 600 world steps unless a "
        "row says otherwise, and the window C3a fields (about 4x cheaper a step than the "
        "paper's; [docs/model/cheap-fields.md 2.18](../model/cheap-fields.md#model-2.18)). "
        "A run of leaders_coa takes "
        f"{b['frames']['leaders_coa']:,} frames (one frame is one decision of every live "
        f"agent, 10 world steps), leaders_followers {b['frames']['leaders_followers']:,}; "
        f"{b['n_envs']} envs x {b['frames_per_batch'] // b['n_envs']} decisions a batch; "
        "BenchMARL's own algorithm and model defaults (MLP 256-256, tanh; lr 5e-5, gamma "
        f"0.99), MAPPO and IPPO {b['on_policy']['on_policy_n_minibatch_iters']} passes of "
        f"minibatches of {b['on_policy']['on_policy_minibatch_size']}, MADDPG "
        f"{b['off_policy']['off_policy_n_optimizer_steps']} optimiser steps of "
        f"{b['off_policy']['off_policy_train_batch_size']} a batch. Every trained policy, "
        "deterministic, is then evaluated by crestrl like the rows above: on the paper's "
        "fields, on the same starts (root seed "
        f"{EVAL_SEED}), episodes capped at 1,500 world steps; *arrived* and *return* are the "
        "mean over seeds ± the half-width of the 95 % t interval over seeds; *last "
        "BenchMARL eval* is the arrived fraction of BenchMARL's last evaluation "
        f"({b['eval_episodes']} episodes, window fields); *wall time a run* is training "
        "alone, on a machine shared with the other runs. The marl-eval JSON of every run is "
        "`baselines_marl.json` (marl-eval's form; each variant under its name), the rows "
        "`baselines_marl_runs.json`; the learning curves are below.",
        "",
        "| task | policy | seeds | frames (world steps) | wall time a run | arrived | return "
        "| last BenchMARL eval | direction error |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for a in marl.get("rule", []):
        lines.append(
            f"| {a['task']} | agent-based model (gradient rule) | - | - | - | "
            f"{a['arrived_fraction']:.3f} | {_fmt(a['mean_return'])} | - | 0.00 deg |"
        )
    for g in groups:
        by = ""
        if len(g["arrived_by_group"][0]) > 1:
            parts = [
                f"{name}s {np.mean([x[name] for x in g['arrived_by_group']]):.2f}"
                for name in g["arrived_by_group"][0]
            ]
            by = f" ({', '.join(parts)})"
        lines.append(
            f"| {g['task']} | {g['label']} | {len(g['seeds'])} | {g['frames']:,} "
            f"({g['world_steps']:,}) | {np.mean(g['wall_seconds']) / 60:.1f} min | "
            f"{_fmt_ci(g['arrived'], fraction=True)}{by} | {_fmt_ci(g['return'])} | "
            f"{np.mean(g['last_eval_arrived']):.2f} | {_fmt(np.mean(g['direction_error_deg']))} "
            "deg |"
        )
    lines += ["", "![BenchMARL learning curves](baselines_marl.png)", ""]
    analysis = marl.get("analysis")
    if analysis:
        lines += [
            "### What makes leaders_coa hard",
            "",
            "The paper's reward, measured with crestrl's rules on the paper's fields (the same "
            f"{analysis['episodes']} starts): return per cell and arrived fraction of the "
            "gradient rule (the agent-based model), of following the C3a cue alone (what the "
            "local reward R_local pays for) and of standing still, for episodes of 600 world "
            "steps (training) and 1,500 (evaluation).",
            "",
            "| policy | episode cap | return | arrived |",
            "|---|---|---|---|",
        ]
        for x in analysis["returns"]:
            lines.append(
                f"| {x['policy']} | {x['max_steps']:,} | {_fmt(x['mean_return'])} | "
                f"{x['arrived_fraction']:.3f} |"
            )
        lines.append("")
    lines += [" ".join(_marl_reading(groups, analysis)), ""]
    return lines


def plot_marl_curves(rows: list[dict[str, Any]], rule: list[dict[str, Any]], path: Path) -> None:
    """Arrived fraction of BenchMARL's evaluations against frames, one panel per task: each
    seed thin, the mean over seeds thick (factors dashed, the transfer dotted), the
    agent-based model grey."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = [t for t in MARL_TASKS if any(r["task"] == t for r in rows)]
    fig, axes = plt.subplots(1, len(tasks), figsize=(6.4 * len(tasks), 4.2), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, t in zip(axes[0], tasks, strict=True):
        groups = [g for g in marl_groups(rows) if g["task"] == t]
        for i, g in enumerate(groups):
            runs = [r for r in rows if r["task"] == t and r["variant"] == g["variant"]]
            colour = colours[i % len(colours)]
            curves = []
            for r in runs:
                x = [p["frames"] for p in r["curve"]]
                y = [p["arrived_fraction"] for p in r["curve"]]
                ax.plot(x, y, color=colour, lw=0.7, alpha=0.45)
                curves.append((x, y))
            n = min(len(c[0]) for c in curves)
            mean = np.mean([c[1][:n] for c in curves], axis=0)
            style = {"defaults": "-", "recipe": "-", "transfer": ":", "factor": "--"}
            ax.plot(
                curves[0][0][:n],
                mean,
                color=colour,
                lw=2.0,
                ls=style[g["study"]],
                label=g["variant"],  # its key in the marl-eval JSON
            )
        for a in rule:
            if a["task"] == t:
                ax.axhline(
                    a["arrived_fraction"],
                    color="0.3",
                    ls="--",
                    lw=1.0,
                    label="agent-based model (paper fields)",
                )
        ax.set_title(t)
        ax.set_xlabel("frames (decisions of every live agent, 10 world steps each)")
        ax.set_ylabel("arrived fraction, BenchMARL evaluation")
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="center right", bbox_to_anchor=(1.0, 0.6), framealpha=0.9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def marl_rule_rows(budget: MarlBudget) -> list[dict[str, Any]]:
    """The agent-based model on each task, evaluated like the learners."""
    out = []
    for t in MARL_TASKS:
        n = max(1, round(MARL_EVAL_EPISODES[t] * budget.eval_scale))
        out.append({"task": t, **evaluate(t, rule_actions, n)})
    return out


def main_marl(args: argparse.Namespace, argv: list[str] | None) -> int:
    import numba
    import torch

    torch.set_num_threads(1)
    numba.set_num_threads(1)
    budget = MARL_BUDGETS[args.budget]
    seeds = list(range(args.seed, args.seed + (args.seeds or budget.seeds)))
    algorithms = tuple(args.algorithms.split(",")) if args.algorithms else MARL_ALGORITHMS
    work = (args.work or Path("runs") / f"baselines-marl-{args.budget}").resolve()
    started = time.perf_counter()
    tasks = tuple(args.tasks.split(",")) if args.tasks else MARL_TASKS
    unknown = sorted(set(tasks) - set(MARL_TASKS)) + sorted(set(algorithms) - set(MARL_ALGORITHMS))
    if unknown:
        print(
            f"error: unknown --tasks or --algorithms entry {unknown[0]!r}; the tasks are "
            f"{', '.join(MARL_TASKS)}, the algorithms {', '.join(MARL_ALGORITHMS)}",
            file=sys.stderr,
        )
        return 2
    if args.jobs < 1:
        print(f"error: --jobs must be at least 1, got {args.jobs}", file=sys.stderr)
        return 2
    runs = marl_plan(args.budget, seeds, algorithms, tasks)
    rows = run_marl(runs, work, args.jobs)
    wall = time.perf_counter() - started
    cached = work / f"analysis-{args.budget}.json"
    if cached.exists():
        extra = json.loads(cached.read_text(encoding="utf-8"))
    else:
        _say("the agent-based model and the reward's analysis, on the paper's fields")
        n = max(1, round(MARL_EVAL_EPISODES["leaders_coa"] * budget.eval_scale))
        extra = {"rule": marl_rule_rows(budget), "analysis": marl_analysis("leaders_coa", n)}
        atomic.write_text(cached, json.dumps(extra, indent=2) + "\n")
    from benchmarl.eval_results import load_and_merge_json_dicts

    marl_eval = load_and_merge_json_dicts(
        [str(work / "marl-eval" / f"{r['key']}.json") for r in rows]
    )
    result = {
        "command": "python benchmarks/baselines.py " + " ".join(argv or sys.argv[1:]),
        "budget": args.budget,
        "budget_settings": dataclasses.asdict(budget),
        "seeds": seeds,
        "jobs": args.jobs,
        "rows": rows,
        **extra,
        "train_hours": sum(r["wall_seconds"] for r in rows) / 3600,
        "eval_hours": sum(r["eval_seconds"] for r in rows) / 3600,
        "wall_minutes": wall / 60,
        "environment": _environment(
            "crestrl", "benchmarl", "torchrl", "tensordict", "torch", "pettingzoo", "numba"
        ),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    atomic.write_text(args.out / "baselines_marl.json", json.dumps(marl_eval, indent=2) + "\n")
    atomic.write_text(args.out / "baselines_marl_runs.json", json.dumps(result, indent=2) + "\n")
    _render_all(args.out, args.report)
    _say(f"wrote {args.out / 'baselines_marl.json'}; {wall / 60:.1f} min")
    return 0


def _render_all(out: Path, report: Path) -> None:
    """The learning curves and baselines.md from the kept JSON files in ``out`` and the kept
    report (baselines.md needs ``out/baselines.json``, the Stable-Baselines3 rows)."""
    marl_path = out / "baselines_marl_runs.json"
    marl = json.loads(marl_path.read_text(encoding="utf-8")) if marl_path.exists() else None
    if marl is not None:
        plot_marl_curves(marl["rows"], marl["rule"], out / "baselines_marl.png")
    base = out / "baselines.json"
    if not base.exists():
        return
    result = json.loads(base.read_text(encoding="utf-8"))
    result["ddpg"] = _ddpg_from_report(report)
    if marl is not None:
        result["marl"] = marl
    atomic.write_text(out / "baselines.md", render_markdown(result))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/results"))
    parser.add_argument("--budget", choices=sorted(BUDGETS), default="full")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--report", type=Path, default=Path("docs/results/report.json"))
    parser.add_argument(
        "--render",
        action="store_true",
        help="only rewrite OUT/baselines.md from the kept JSON files in OUT and --report",
    )
    parser.add_argument(
        "--marl",
        action="store_true",
        help="BenchMARL's MAPPO, IPPO and MADDPG on leaders_coa (the 'benchmarl' extra)",
    )
    parser.add_argument(
        "--seeds", type=int, help="--marl: seeds per algorithm, from --seed (budget's: 3 / 1)"
    )
    parser.add_argument(
        "--algorithms", help=f"--marl: comma-separated (default {','.join(MARL_ALGORITHMS)})"
    )
    parser.add_argument(
        "--work",
        type=Path,
        help="--marl: BenchMARL's run folders and the finished runs' rows, which a later "
        "invocation reuses (runs/baselines-marl-BUDGET)",
    )
    parser.add_argument(
        "--jobs", type=int, default=1, help="--marl: runs trained at a time (default 1)"
    )
    parser.add_argument("--tasks", help=f"--marl: comma-separated (default {','.join(MARL_TASKS)})")
    args = parser.parse_args(argv)
    if args.marl:
        if importlib.util.find_spec("benchmarl") is None:
            print(
                "error: benchmarl not installed; pip install -c constraints.txt -e "
                "'.[benchmarl]' (a virtualenv of its own: make test-marl makes .venv-marl)",
                file=sys.stderr,
            )
            return 2
        return main_marl(args, argv)
    if args.render:
        _render_all(args.out, args.report)
        return 0
    missing = [m for m in ("stable_baselines3", "supersuit") if importlib.util.find_spec(m) is None]
    if missing:
        print(
            f"error: {', '.join(missing)} not installed; pip install -c constraints.txt -e "
            "'.[clients]'",
            file=sys.stderr,
        )
        return 2
    import numba
    import torch

    # One thread each: on a shared machine numba's parallel regions stall behind other
    # processes (a 4-world step took 11 ms on two threads against 0.3 ms on one).
    torch.set_num_threads(1)
    numba.set_num_threads(1)
    started = time.perf_counter()
    result = run(BUDGETS[args.budget], args.seed, args.report)
    result.update(
        {
            "command": "python benchmarks/baselines.py " + " ".join(argv or sys.argv[1:]),
            "budget": args.budget,
            "seed": args.seed,
            "wall_minutes": (time.perf_counter() - started) / 60,
            "environment": _environment(
                "crestrl",
                "stable-baselines3",
                "supersuit",
                "torch",
                "gymnasium",
                "pettingzoo",
                "numba",
            ),
        }
    )
    args.out.mkdir(parents=True, exist_ok=True)
    atomic.write_text(args.out / "baselines.json", json.dumps(result, indent=2) + "\n")
    _render_all(args.out, args.report)
    _say(f"wrote {args.out / 'baselines.md'} in {result['wall_minutes']:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
