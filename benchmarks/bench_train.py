"""Training throughput: crestrl's DDPG loop against Stable-Baselines3 DDPG, side by side.

One training step = one env step plus one gradient update (critic and actor) of batch 64 on the
paper's 64-128-64 networks, one torch thread, on the same task (single_leader through the
Gymnasium env for SB3, through the batched env with one world for crestrl). crestrl runs with
each learner backend asked for (``leader_agent.backend``: the torch reference and the compiled
numba one). All learners warm up past learning_starts first; then they are timed in alternation
(A B C A B C ...) so drifts of this shared machine's speed hit all, and each ratio to SB3 is
taken round by round.

Run: ``.venv/bin/python benchmarks/bench_train.py [--backend torch numba] [--steps 2000]
[--repeats 5] [--json PATH]`` (needs the ``bench`` extra: stable-baselines3).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numba
import torch

from crestrl.config import load_config
from crestrl.experiments.train import Trainer

SETTINGS = [
    "leader_agent.action=direction",
    "leader_agent.batch_size=64",
    "leader_agent.updates_per_step=1",
    "leader_agent.memory_size=100000",
    "leader_agent.learning_starts=1000",
    "leader_agent.gamma=0.99",
    "leader_agent.noise=gaussian_angle",
    "train.n_worlds=1",
    "train.action_repeat=1",
    "train.episode_max_steps=400",
    "train.total_env_steps=100000000",
    "train.log_every=100000000",
    "train.checkpoint_every=100000000",
]


def crestrl_runner(workdir: Path, backend: str):  # type: ignore[no-untyped-def]
    cfg = load_config("single_leader", [*SETTINGS, f"leader_agent.backend={backend}"])
    trainer = Trainer(cfg, workdir)
    while not trainer.agents["leader"].ready:
        trainer.step()

    def run(n: int) -> float:
        t0 = time.perf_counter()
        for _ in range(n):
            trainer.step()
        return time.perf_counter() - t0

    return run


def sb3_runner():  # type: ignore[no-untyped-def]
    import gymnasium as gym
    from stable_baselines3 import DDPG

    import crestrl  # noqa: F401  (registers the env)

    env = gym.make("crestrl/SingleLeader-v0", action="direction", max_steps=400)
    model = DDPG(
        "MlpPolicy",
        env,
        learning_rate=1e-4,
        buffer_size=100_000,
        learning_starts=1000,
        batch_size=64,
        tau=0.005,
        gamma=0.99,
        train_freq=1,
        gradient_steps=1,
        policy_kwargs={"net_arch": [64, 128, 64]},
        device="cpu",
        seed=0,
        verbose=0,
    )
    model.learn(total_timesteps=1001)  # past learning_starts

    def run(n: int) -> float:
        t0 = time.perf_counter()
        model.learn(total_timesteps=n, reset_num_timesteps=False)
        return time.perf_counter() - t0

    return run


def _stats(values: list[float]) -> dict[str, float]:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--backend",
        nargs="+",
        choices=("torch", "numba"),
        default=["torch", "numba"],
        help="crestrl learner backends to time (default: both)",
    )
    ap.add_argument("--steps", type=int, default=2000, help="training steps per timing sample")
    ap.add_argument("--repeats", type=int, default=5, help="timing rounds")
    ap.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = ap.parse_args()
    torch.set_num_threads(1)
    numba.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        runners = {}
        for backend in args.backend:
            (Path(tmp) / backend).mkdir()
            runners[f"crestrl_{backend}"] = crestrl_runner(Path(tmp) / backend, backend)
        runners["sb3"] = sb3_runner()
        for run in runners.values():
            run(200)
        seconds: dict[str, list[float]] = {name: [] for name in runners}
        for _ in range(args.repeats):
            for name, run in runners.items():
                seconds[name].append(run(args.steps))
    rows: dict[str, object] = {}
    for name, ts in seconds.items():
        rows[f"{name}_steps_per_second"] = _stats([args.steps / t for t in ts])
    for backend in args.backend:
        ours = seconds[f"crestrl_{backend}"]
        ratios = [tb / ta for ta, tb in zip(ours, seconds["sb3"], strict=True)]
        rows[f"train_speedup_vs_sb3_{backend}"] = _stats(ratios)
    rows.update(steps=args.steps, repeats=args.repeats, torch=torch.__version__)
    print(f"{'row':40s} {'median':>10s} {'min':>10s} {'max':>10s}")
    for key, r in rows.items():
        if isinstance(r, dict):
            print(f"{key:40s} {r['median']:10.2f} {r['min']:10.2f} {r['max']:10.2f}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
