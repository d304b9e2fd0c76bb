"""World steps per second of ``crestrl train --rollout-workers N`` for N = 1, 2, 4, on an embedded
Ray and on a simulated two-node cluster (``ray.cluster_utils.Cluster``), as efficiency against
linear scaling (steps/s with N workers / (N x steps/s with one)).

Two numbers per N: ``collect`` is the workers alone stepping their worlds with fixed weights
(all N asked at once, the wall time of the round); ``train`` is a whole asynchronous training
run (the learner updating while the workers collect), its env steps per second after the first
log row. The Ns are measured in alternation, ``--repeats`` times, and the medians reported.
Both "nodes" of the simulated cluster are processes of this machine: it measures what Ray's
placement and object transfer between nodes cost, not more cores.

    python benchmarks/rollout_scaling.py --out runs/rollout-scaling

Needs the ``ray`` extra: ``pip install -c constraints.txt -e '.[ray]'``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from crestrl.config import load_config
from crestrl.experiments.executors import available_cpus, ray_session
from crestrl.io import atomic
from crestrl.training.rollouts import RolloutWorker, train_distributed

SETS = [
    "train.n_worlds=16",
    "train.action_repeat=10",
    "train.episode_max_steps=400",
    "train.log_every=8000",
    "leader_agent.learning_starts=2000",
    "leader_agent.memory_size=100000",
    "leader_agent.updates_per_step=1",
]


def collect_rate(ray: Any, workers: int, chunk: int, rounds: int) -> float:
    cfg = load_config("single_leader", SETS)
    remote = ray.remote(num_cpus=1)(RolloutWorker)
    actors = [remote.remote(cfg.to_toml(), i) for i in range(workers)]
    ray.get([a.collect.remote({}, 0, 1) for a in actors])  # started and compiled
    start = time.perf_counter()
    steps = 0
    for _ in range(rounds):
        outs = ray.get([a.collect.remote({}, 0, chunk) for a in actors])
        steps += sum(o["env_steps"] for o in outs)
    rate = steps / (time.perf_counter() - start)
    for a in actors:
        ray.kill(a)
    return rate


def train_rate(workers: int, steps: int) -> float:
    cfg = load_config("single_leader", [*SETS, f"train.total_env_steps={steps}"])
    with tempfile.TemporaryDirectory() as tmp:
        first: list[tuple[int, float]] = []

        def tick(trainer: Any) -> None:
            if not first:
                first.append((trainer.c.env_steps, time.perf_counter()))

        t = train_distributed(cfg, Path(tmp), workers=workers, progress=tick)
        s0, t0 = first[0]
        return (t.c.env_steps - s0) / (time.perf_counter() - t0)


def measure(ray: Any, ns: list[int], repeats: int, chunk: int, rounds: int, steps: int) -> dict:
    samples: dict[int, dict[str, list[float]]] = {n: {"collect": [], "train": []} for n in ns}
    for _ in range(repeats):
        for n in ns:  # in alternation, so that a change of load hits every N alike
            samples[n]["collect"].append(collect_rate(ray, n, chunk, rounds))
            samples[n]["train"].append(train_rate(n, steps))
    out = {}
    base = {k: statistics.median(samples[ns[0]][k]) for k in ("collect", "train")}
    for n in ns:
        row = {}
        for k in ("collect", "train"):
            med = statistics.median(samples[n][k])
            row[f"{k}_steps_per_second"] = med
            row[f"{k}_efficiency"] = med / (n / ns[0] * base[k])
            row[f"{k}_samples"] = samples[n][k]
        out[str(n)] = row
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--chunk", type=int, default=50)
    p.add_argument("--rounds", type=int, default=4)
    p.add_argument("--train-steps", type=int, default=40_000)
    args = p.parse_args()
    ns = [1, 2, 4]
    result: dict[str, Any] = {"cpus": available_cpus(), "load_before": os.getloadavg()}
    with ray_session(num_cpus=max(ns)) as ray:
        result["local"] = measure(ray, ns, args.repeats, args.chunk, args.rounds, args.train_steps)
    from ray.cluster_utils import Cluster

    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"  # both nodes on the loopback
    from ray._private import ray_constants

    ray_constants.ENABLE_RAY_CLUSTER = False
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 2})
    cluster.add_node(num_cpus=2)
    cluster.wait_for_nodes()
    import ray

    ray.init(address=cluster.address, log_to_driver=False)
    try:
        result["two_nodes"] = measure(
            ray, ns, args.repeats, args.chunk, args.rounds, args.train_steps
        )
    finally:
        ray.shutdown()
        cluster.shutdown()
    result["load_after"] = os.getloadavg()
    args.out.mkdir(parents=True, exist_ok=True)
    atomic.write_json(args.out / "rollout_scaling.json", result)
    lines = ["| where | workers | collect steps/s | efficiency | train steps/s | efficiency |"]
    lines.append("|---|---|---|---|---|---|")
    for where in ("local", "two_nodes"):
        for n, row in result[where].items():
            lines.append(
                f"| {where} | {n} | {row['collect_steps_per_second']:.0f} | "
                f"{row['collect_efficiency']:.2f} | {row['train_steps_per_second']:.0f} | "
                f"{row['train_efficiency']:.2f} |"
            )
    text = "\n".join(lines) + "\n"
    atomic.write_text(args.out / "rollout_scaling.md", text)
    print(json.dumps({"cpus": result["cpus"], "load": result["load_before"]}))
    print(text)


if __name__ == "__main__":
    main()
