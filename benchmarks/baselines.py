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

``--marl`` runs BenchMARL's MAPPO, IPPO and MADDPG on crestrl's ``leaders_coa`` task
(:mod:`crestrl.integrations.benchmarl`: ten leaders, ``action_repeat=10``, 600-step training
episodes) instead, 3 seeds each at the ``full`` budget (12,000 decisions of the ten leaders =
120,000 agent decisions and 120,000 world steps, the parameter-shared PPO's budget above;
BenchMARL evaluates 10 episodes every 3,000), and writes the marl-eval JSON of every run,
merged, to ``OUT/baselines_marl.json`` and a table of its last evaluation to
``OUT/baselines_marl.md``; BenchMARL's own run folders go to ``--work``::

    python benchmarks/baselines.py --marl --out docs/results           # 9 runs, about 6 h
    python benchmarks/baselines.py --marl --budget smoke --out runs/bl-marl   # 3 runs, 30 s

A decision of the ten leaders took 150 ms on a shared 2-core machine, nearly all of it the C3a
diffusion of its ten world steps (TorchRL's wrapper adds about nothing), so a full run of
12,000 frames and its 3,000 evaluation decisions takes about 40 min.

It needs the ``benchmarl`` extra, in a virtualenv of its own (its TorchRL conflicts with the
``clients`` one): ``pip install -c constraints.txt -e '.[benchmarl]'`` (``make test-marl``
makes ``.venv-marl``).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib.metadata
import importlib.util
import json
import os
import platform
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
TRAIN_MAX_STEPS = {"single_leader": 2000, "leaders_coa": 600}
EVAL_MAX_STEPS = {"single_leader": 10_000, "leaders_coa": 1500}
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

Act = Callable[[np.ndarray, BatchEnv], np.ndarray]  # (B, n, D) obs -> (B, n, A) actions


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


def evaluate(scenario: str, act: Act, episodes: int) -> dict[str, float]:
    """Arrived fraction, mean return (paper reward, summed per cell) and mean arrival step of
    the first episode of each of ``episodes`` worlds, episodes 0.. of :data:`EVAL_SEED`."""
    env = BatchEnv(
        scenario,
        episodes,
        seed=EVAL_SEED,
        keep_finished=False,
        action=ACTION,
        action_repeat=REPEAT,
        max_steps=EVAL_MAX_STEPS[scenario],
    )
    obs = env.reset()["leader"]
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
        obs = obs_next["leader"]
    arrived = arrival >= 0
    return {
        "arrived_fraction": float(arrived.mean()),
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


def rule_actions(obs: np.ndarray, env: BatchEnv) -> np.ndarray:
    """The agent-based model: directions of :class:`GradientPolicy` as 'direction' actions."""
    del obs
    return GradientPolicy(env.world.w_local).act(env.sensing)


def model_actions(model: Any) -> Act:
    def act(obs: np.ndarray, env: BatchEnv) -> np.ndarray:
        del env
        b, n, d = obs.shape
        a, _ = model.predict(obs.reshape(b * n, d), deterministic=True)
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
    """Our DDPG's numbers as ``crestrl reproduce`` reported them (not re-run here)."""
    if not report.exists():
        return {}
    claims = {
        (c["id"], c["policy"]): c for c in json.loads(report.read_text(encoding="utf-8"))["claims"]
    }

    def numbers(key: tuple[str, str]) -> dict[str, Any]:
        c = claims.get(key)
        return dict(c["numbers"]) if c else {}

    directions = numbers(("3.1-directions", "learned"))
    arrival = numbers(("3.1-arrival", "learned vs rule"))
    coa = claims.get(("3.2-slower", "learned"))
    return {
        "single_leader": {
            "direction_error_deg": directions.get("direction_error_deg"),
            "arrived_fraction": arrival.get("arrived_fraction"),
            "mean_arrival_step": arrival.get("mean_arrival_steps"),
        },
        "leaders_coa": coa["summary"] if coa else None,
    }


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
    d = result["ddpg"].get("single_leader")
    if d:
        lines.append(
            f"| single_leader | crestrl DDPG (report.md) | crestrl {env['crestrl']} | "
            f"see report | see report | {_fmt(-0.1 * (d['mean_arrival_step'] - 1))} | "
            f"{d['arrived_fraction']:.3f} (10,000 episodes) | {_fmt(d['mean_arrival_step'])} | "
            f"{_fmt(d['direction_error_deg'])} deg |"
        )
    coa = result["ddpg"].get("leaders_coa")
    if coa:
        lines.append(
            f"| leaders_coa | crestrl DDPG (report.md) | crestrl {env['crestrl']} | see report "
            f"| see report | - | steps until 90 % arrived, CoA vs CIL: {coa} | - | - |"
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
    return "\n".join(lines)


# ------------------------------------------------------------------------------ BenchMARL

MARL_TASK = "leaders_coa"
MARL_ALGORITHMS = ("mappo", "ippo", "maddpg")


@dataclass(frozen=True)
class MarlBudget:
    frames: int  # decisions of every live agent (BenchMARL frames), per run
    frames_per_batch: int  # per iteration, over n_envs serial envs
    n_envs: int
    eval_interval: int  # frames between evaluations (also after the first iteration)
    eval_episodes: int
    seeds: int
    task_keys: dict[str, Any]  # over the task's YAML keys
    on_policy: dict[str, int]  # minibatch passes and size of MAPPO / IPPO
    off_policy: dict[str, int]  # MADDPG's optimiser steps, batch, memory, random frames


MARL_BUDGETS = {
    # 12,000 decisions x 10 leaders = 120,000 agent decisions, 120,000 world steps: the
    # parameter-shared PPO's budget; 600 frames a batch = 10 envs x one 60-decision episode.
    "full": MarlBudget(
        frames=12_000,
        frames_per_batch=600,
        n_envs=10,
        eval_interval=3_000,
        eval_episodes=10,
        seeds=3,
        task_keys={},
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
        frames=16,
        frames_per_batch=8,
        n_envs=2,
        eval_interval=8,
        eval_episodes=1,
        seeds=1,
        task_keys={"max_steps": 40},
        on_policy={"on_policy_n_minibatch_iters": 1, "on_policy_minibatch_size": 8},
        off_policy={
            "off_policy_n_optimizer_steps": 2,
            "off_policy_train_batch_size": 8,
            "off_policy_memory_size": 1_000,
            "off_policy_init_random_frames": 0,
        },
    ),
}


def marl_experiment_keys(budget: MarlBudget, work: Path) -> dict[str, Any]:
    """BenchMARL experiment keys of a budget (the on- and off-policy ones both set; each
    algorithm reads its own)."""
    return {
        "max_n_frames": budget.frames,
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


def run_marl(
    budget: MarlBudget, algorithms: tuple[str, ...], seeds: list[int], work: Path
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Every (algorithm, seed) of BenchMARL on leaders_coa: the merged marl-eval dict and
    one row per run (wall time, frames, last evaluation)."""
    from benchmarl.eval_results import load_and_merge_json_dicts

    from crestrl.integrations.benchmarl import make_experiment

    rows, files = [], []
    for algorithm in algorithms:
        for seed in seeds:
            _say(f"BenchMARL {algorithm} on {MARL_TASK}, seed {seed}: {budget.frames} frames")
            t0 = time.perf_counter()
            exp = make_experiment(
                MARL_TASK,
                algorithm,
                seed,
                task_keys=budget.task_keys,
                **marl_experiment_keys(budget, work),
            )
            exp.run()
            wall = time.perf_counter() - t0
            (path,) = Path(exp.folder_name).glob("*.json")
            files.append(str(path))
            run = json.loads(path.read_text(encoding="utf-8"))
            steps = run["crestrl"][MARL_TASK][algorithm][f"seed_{seed}"]
            last = steps[max((k for k in steps if k.startswith("step_")), key=_step_index)]
            rows.append(
                {
                    "algorithm": algorithm,
                    "seed": seed,
                    "frames": exp.total_frames,
                    "iterations": exp.n_iters_performed,
                    "wall_seconds": wall,
                    "eval_return": float(np.mean(last["return"])),
                    "eval_arrived_fraction": float(np.mean(last["arrived_fraction"])),
                    "eval_episodes": len(last["return"]),
                    "folder": str(exp.folder_name),
                }
            )
            _say(
                f"{algorithm} seed {seed}: {wall:.0f} s, return {rows[-1]['eval_return']:.3g}, "
                f"arrived {rows[-1]['eval_arrived_fraction']:.0%}"
            )
    return load_and_merge_json_dicts(files), rows


def _step_index(key: str) -> int:
    return int(key.split("_")[1])


def render_marl_markdown(result: dict[str, Any]) -> str:
    env = result["environment"]
    b = result["budget_settings"]
    lines = [
        "# BenchMARL on crestrl's leaders_coa",
        "",
        f"Written by `{result['command']}` in {result['wall_minutes']:.1f} min on "
        f"{env['cpu']} ({env['cpus']} CPUs, one torch thread); crestrl {env['crestrl']}, "
        f"BenchMARL {env['benchmarl']}, TorchRL {env['torchrl']}, TensorDict "
        f"{env['tensordict']}, torch {env['torch']}, PettingZoo {env['pettingzoo']}; budget "
        f"`{result['budget']}`: {b['frames']:,} frames a run ({b['n_envs']} envs x "
        f"{b['frames_per_batch'] // b['n_envs']} decisions a batch), evaluated on "
        f"{b['eval_episodes']} episodes every {b['eval_interval']:,} frames. The marl-eval "
        "JSON of every run is `baselines_marl.json`.",
        "",
        "| algorithm | seed | frames | wall time | eval return (last) | arrived (last) |",
        "|---|---|---|---|---|---|",
    ]
    for r in result["rows"]:
        lines.append(
            f"| {r['algorithm']} | {r['seed']} | {r['frames']:,} | "
            f"{r['wall_seconds'] / 60:.1f} min | {_fmt(r['eval_return'])} | "
            f"{r['eval_arrived_fraction']:.3f} ({r['eval_episodes']} episodes) |"
        )
    lines.append("")
    return "\n".join(lines)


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
    marl_eval, rows = run_marl(budget, algorithms, seeds, work)
    result = {
        "command": "python benchmarks/baselines.py " + " ".join(argv or sys.argv[1:]),
        "budget": args.budget,
        "budget_settings": dataclasses.asdict(budget),
        "seeds": seeds,
        "rows": rows,
        "wall_minutes": (time.perf_counter() - started) / 60,
        "environment": _environment(
            "crestrl", "benchmarl", "torchrl", "tensordict", "torch", "pettingzoo", "numba"
        ),
    }
    args.out.mkdir(parents=True, exist_ok=True)
    atomic.write_text(args.out / "baselines_marl.json", json.dumps(marl_eval, indent=2) + "\n")
    atomic.write_text(args.out / "baselines_marl.md", render_marl_markdown(result))
    atomic.write_text(work / "summary.json", json.dumps(result, indent=2) + "\n")
    _say(f"wrote {args.out / 'baselines_marl.json'} in {result['wall_minutes']:.1f} min")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/results"))
    parser.add_argument("--budget", choices=sorted(BUDGETS), default="full")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--report", type=Path, default=Path("docs/results/report.json"))
    parser.add_argument(
        "--render", type=Path, metavar="JSON", help="only rewrite the table of a baselines.json"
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
        "--work", type=Path, help="--marl: BenchMARL's run folders (runs/baselines-marl-BUDGET)"
    )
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
    if args.render is not None:
        result = json.loads(args.render.read_text(encoding="utf-8"))
        atomic.write_text(args.render.with_suffix(".md"), render_markdown(result))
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
    atomic.write_text(args.out / "baselines.md", render_markdown(result))
    _say(f"wrote {args.out / 'baselines.md'} in {result['wall_minutes']:.1f} min")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
