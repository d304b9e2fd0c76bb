"""``crestrl bench`` section ``train``: training steps per second of crestrl's DDPG loop against
Stable-Baselines3 DDPG (one env step plus one update of batch 64 on 64-128-64 networks, one
torch thread); SB3 is the optional ``bench`` extra, and without it the comparison is recorded as
skipped."""

from __future__ import annotations

import tempfile
import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from crestrl.bench import timing
from crestrl.bench.settings import BenchSettings, Progress, Section

__all__ = ["SB3_SETTINGS", "SECTION", "SUMMARY_KEYS", "TRAIN_BACKENDS", "TRAIN_SETTINGS", "run"]

# The crestrl side of the training comparison: single_leader with the settings SB3 runs with
# (same networks from the scenario, batch 64, one update per env step, one world, no held
# decisions). Extend this list to benchmark another learner configuration.
#: ``--set`` overrides of the crestrl side of the training comparison with Stable-Baselines3.
TRAIN_SETTINGS = [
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

#: Learner backends timed against SB3; the first one gives ``train_speedup_vs_sb3``.
TRAIN_BACKENDS = ("numba", "torch")

#: Stable-Baselines3 DDPG with the same task, networks and update schedule.
SB3_SETTINGS: dict[str, Any] = {
    "env": "crestrl/SingleLeader-v0 (action='direction', max_steps=400)",
    "learning_rate": 1e-4,
    "buffer_size": 100_000,
    "learning_starts": 1000,
    "batch_size": 64,
    "tau": 0.005,
    "gamma": 0.99,
    "train_freq": 1,
    "gradient_steps": 1,
    "net_arch": [64, 128, 64],
    "device": "cpu",
}

#: The summary keys of bench.json this section fills.
SUMMARY_KEYS = (
    "train_speedup_vs_sb3",
    *(f"train_speedup_vs_sb3_{be}" for be in TRAIN_BACKENDS),
)


def _sb3_missing() -> str | None:
    """Why the SB3 comparison cannot run, or None."""
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        return (
            "stable-baselines3 is not installed (the optional 'bench' extra: "
            "pip install -c constraints.txt -e '.[bench]')"
        )
    return None


def _crestrl_runner(workdir: Path, settings: Sequence[str]) -> Callable[[int], float]:
    from crestrl.config import load_config
    from crestrl.training.trainer import Trainer

    cfg = load_config("single_leader", list(settings))
    workdir.mkdir(parents=True, exist_ok=True)
    trainer = Trainer(cfg, workdir)
    while not trainer.agents["leader"].ready:  # past learning_starts
        trainer.step()

    def run(n: int) -> float:
        t0 = time.perf_counter()
        for _ in range(n):
            trainer.step()
        return time.perf_counter() - t0

    return run


def _sb3_runner() -> Callable[[int], float]:
    import gymnasium as gym
    from stable_baselines3 import DDPG

    import crestrl.envs  # noqa: F401  (registers the env)

    env = gym.make("crestrl/SingleLeader-v0", action="direction", max_steps=400)
    kw = {k: v for k, v in SB3_SETTINGS.items() if k not in ("env", "net_arch")}
    model = DDPG(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": list(SB3_SETTINGS["net_arch"])},
        seed=0,
        verbose=0,
        **kw,
    )
    model.learn(total_timesteps=int(SB3_SETTINGS["learning_starts"]) + 1)

    def run(n: int) -> float:
        t0 = time.perf_counter()
        model.learn(total_timesteps=n, reset_num_timesteps=False)
        return time.perf_counter() - t0

    return run


def run(s: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Training steps per second, crestrl against SB3 DDPG, in alternation."""
    try:
        import torch
    except ImportError:
        reason = "torch is not installed (the 'train' extra)"
        return {**timing.skipped(reason), "summary": {"train_speedup_vs_sb3": None}}
    missing = _sb3_missing()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with (
            timing.numba_threads(1),
            tempfile.TemporaryDirectory(prefix="crestrl-bench-") as tmp,
            warnings.catch_warnings(),
        ):
            warnings.simplefilter("ignore")  # SB3 / Gymnasium advice about the env
            progress("train: warming up past learning_starts")
            ours = {
                be: _crestrl_runner(Path(tmp) / be, [*TRAIN_SETTINGS, f"leader_agent.backend={be}"])
                for be in TRAIN_BACKENDS
            }
            theirs = None if missing else _sb3_runner()
            warm = max(1, s.train_steps // 4)
            for runner in ours.values():
                runner(warm)
            if theirs is not None:
                theirs(warm)
            a: dict[str, list[float]] = {be: [] for be in TRAIN_BACKENDS}
            b: list[float] = []
            for k in range(s.train_repeats):
                progress(f"train: sample {k + 1}/{s.train_repeats}")
                for be, runner in ours.items():
                    a[be].append(s.train_steps / runner(s.train_steps))
                if theirs is not None:
                    b.append(s.train_steps / theirs(s.train_steps))
    finally:
        torch.set_num_threads(threads)
    rows = [
        timing.row(f"crestrl DDPG, backend {be}", "training steps/s", a[be])
        for be in TRAIN_BACKENDS
    ]
    ratios = []
    speedups: dict[str, float | None] = {be: None for be in TRAIN_BACKENDS}
    if missing:
        rows.append({"name": "Stable-Baselines3 DDPG", **timing.skipped(missing)})
    else:
        import stable_baselines3

        rows.append(
            timing.row(
                f"Stable-Baselines3 DDPG {stable_baselines3.__version__}", "training steps/s", b
            )
        )
        for be in TRAIN_BACKENDS:
            ratios.append(
                timing.ratio(f"crestrl ({be}) / Stable-Baselines3 (training steps/s)", a[be], b)
            )
            speedups[be] = ratios[-1]["median"]
    speedup = speedups[TRAIN_BACKENDS[0]]
    return {
        "status": "ok",
        "unit": "training steps per second: one env step plus one gradient update (critic and "
        "actor) of batch 64 on 64-128-64 networks, one torch thread, single_leader",
        "rows": rows,
        "ratios": ratios,
        "summary": {
            "train_speedup_vs_sb3": speedup,
            **{f"train_speedup_vs_sb3_{be}": v for be, v in speedups.items()},
        },
    }


#: The section as ``crestrl bench`` runs it.
SECTION = Section("train", "Training steps per second against Stable-Baselines3", SUMMARY_KEYS, run)
