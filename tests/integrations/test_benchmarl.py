"""crestrl's BenchMARL tasks (crestrl.integrations.benchmarl): the YAML files against the task
keys, the groups, masks, done keys, rewards and action repeat of the TorchRL env, and a few
training iterations of every task. The tests marked 'benchmarl' need the optional extra
(`make test-marl`) and are skipped without it; the others need crestrl alone."""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import warnings

import numpy as np
import pytest
import yaml

from crestrl.errors import ConfigError
from crestrl.integrations import benchmarl as cb

# Two leaders without C3a, both driven left (the angle action 0 is psi = pi): leader_0 starts
# just right of the placode at (5, 5) and arrives in its first steps, leader_1 starts in the
# bottom-left corner and presses on the wall until the episode ends.
NEAR_AND_FAR = [
    "leaders.count=2",
    "start.layout=explicit",
    "start.positions=[[5.55, 5.0], [0.6, 0.6]]",
]
GROUPS = {
    "leaders_coa": {"leader": 10},
    "leaders_followers": {"leader": 5, "follower": 15},
    "leaders_followers_leader_c3a": {"leader": 5, "follower": 15},
}


def _extra():
    pytest.importorskip("benchmarl", reason="BenchMARL is optional (the 'benchmarl' extra)")
    warnings.filterwarnings("ignore", message="PettingZoo in TorchRL is tested")


def _near_and_far(**keys):
    base = {"scenario": "leaders_cil", "max_steps": 30, "action": "angle", "action_repeat": 1}
    return {**base, "overrides": NEAR_AND_FAR, **keys}


# ------------------------------------------------------------------------------ task keys


@pytest.mark.parametrize("name", cb.TASKS)
def test_each_yaml_file_holds_the_task_keys_of_its_scenario(name):
    raw = yaml.safe_load(cb.task_config_path(name).read_text())
    assert raw.pop("defaults") == [f"crestrl_{name}_config", "_self_"]  # the Hydra schema
    assert tuple(raw) == cb.TaskConfig.keys()
    keys = cb.read_task_config(name)
    assert dataclasses.asdict(keys) == raw and keys.scenario == name
    cfg = cb.crestrl_config(keys)
    assert cfg.scenario.name == name
    assert (cfg.episode.max_steps, cfg.env.action, cfg.env.action_repeat) == (600, "direction", 10)
    assert cb.decisions_per_episode(keys) == 60


def test_the_yaml_files_are_the_tasks():
    files = {p.stem for p in (cb.CONFIG_DIR / "task" / cb.ENV_NAME).glob("*.yaml")}
    assert files == set(cb.TASKS)


@pytest.mark.parametrize(
    ("keys", "match"),
    [
        ({"speed": 1}, "unknown crestrl task key 'speed'"),
        ({"max_steps": "600"}, "'max_steps'"),
        ({"action_repeat": True}, "'action_repeat'"),
        ({"overrides": [3]}, "'overrides'"),
    ],
)
def test_task_keys_are_checked(keys, match):
    raw = {**dataclasses.asdict(cb.read_task_config("leaders_coa")), **keys}
    with pytest.raises(ConfigError, match=match):
        cb.crestrl_config(raw)


def test_task_values_are_checked_like_any_crestrl_config():
    with pytest.raises(ConfigError, match="action_repeat"):
        cb.crestrl_config(_near_and_far(action_repeat=0))
    with pytest.raises(ConfigError, match="unknown crestrl task"):
        cb.task_config_path("single_leader")


@pytest.mark.parametrize("name", cb.TASKS)
def test_one_group_per_cell_type(name):
    env = cb.make_parallel_env(cb.read_task_config(name))
    groups = cb.group_map(env)
    assert {g: len(a) for g, a in groups.items()} == GROUPS[name]
    assert [a for agents in groups.values() for a in agents] == env.possible_agents
    assert all(a.startswith(f"{g}_") for g, agents in groups.items() for a in agents)


# ------------------------------------------------------------------------------ TorchRL env


def _left(env):
    def policy(td):
        for group in env.group_map:
            td.set((group, "action"), env.full_action_spec[group, "action"].zero())
        return td

    return policy


@pytest.mark.benchmarl
def test_an_arrived_agent_is_masked_and_done_with_reward_zero():
    _extra()
    from crestrl.integrations.benchmarl._tasks import CrestrlClass

    env = cb.make_torchrl_env(_near_and_far(), seed=0)
    td = env.rollout(100, policy=_left(env), break_when_any_done=True)
    assert td.batch_size[0] == 30  # the whole episode: the root done waits for every agent
    nxt = td["next", "leader"]
    mask = nxt["mask"].numpy()
    term = nxt["terminated"].squeeze(-1).numpy()
    trunc = nxt["truncated"].squeeze(-1).numpy()
    reward = nxt["reward"].squeeze(-1).numpy()
    t = int(np.argmax(term[:, 0]))  # leader_0's arrival step
    assert 0 < t < 10 and not term[:t, 0].any() and term[t:, 0].all()
    assert mask[:t].all() and not mask[t:, 0].any() and mask[:-1, 1].all()
    assert reward[t, 0] == 0.0 and (reward[t + 1 :, 0] == 0).all()  # paper: 0 on arrival
    np.testing.assert_allclose(reward[:, 1], -0.1, rtol=1e-6)  # R_step every step
    assert trunc[-1, 1] and not term[:, 1].any() and td["next", "done"][-1].item()
    info = CrestrlClass.log_info(td.unsqueeze(0))
    assert info == {"collection/leader/arrived_fraction": 0.5}


@pytest.mark.benchmarl
def test_keep_arrived_holds_the_agent_live_until_the_episode_ends():
    _extra()
    env = cb.make_torchrl_env(_near_and_far(keep_arrived=True), seed=0)
    td = env.rollout(100, policy=_left(env), break_when_any_done=True)
    nxt = td["next", "leader"]
    assert td.batch_size[0] == 30 and nxt["mask"][:-1].all()
    assert not nxt["done"][:-1].any() and nxt["terminated"][-1, 0].item()
    assert nxt["truncated"][-1, 1].item()
    assert nxt["info", "arrived"][-1].tolist() == [1.0, 0.0]


@pytest.mark.benchmarl
def test_a_decision_holds_for_action_repeat_world_steps():
    _extra()
    keys = _near_and_far(action_repeat=4, max_steps=30)
    env = cb.make_torchrl_env(keys, seed=0)
    td = env.rollout(100, policy=_left(env), break_when_any_done=True)
    assert td.batch_size[0] == cb.decisions_per_episode(keys) == math.ceil(30 / 4)
    steps = td["next", "leader", "info", "step"][:, 1].tolist()
    assert steps == [4, 8, 12, 16, 20, 24, 28, 30]  # the last hold stops at the cap
    np.testing.assert_allclose(td["next", "leader", "reward"][:-1, 1], -0.4, rtol=1e-6)


# ------------------------------------------------------------------------------ BenchMARL


@pytest.mark.benchmarl
def test_the_task_enum_and_hydra_know_every_task():
    _extra()
    from benchmarl.hydra_config import load_task_config_from_hydra
    from hydra import compose, initialize_config_module

    enum = cb.register()
    assert enum is cb.CrestrlTask and [m.name.lower() for m in enum] == list(cb.TASKS)
    for member in enum:
        name = member.name.lower()
        expected = dataclasses.asdict(cb.read_task_config(name))
        assert member.get_from_yaml().config == expected
        with initialize_config_module("benchmarl.conf", version_base=None):
            cfg = compose(
                "config",
                overrides=[
                    "algorithm=mappo",
                    f"task=crestrl/{name}",
                    f"hydra.searchpath=[file://{cb.CONFIG_DIR}]",
                ],
            )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # BenchMARL looks for a schema in its own tree
            made = load_task_config_from_hydra(cfg.task, f"crestrl/{name}")
        assert isinstance(made, cb.CrestrlClass) and made.config == expected
    with pytest.raises(ConfigError, match="unknown BenchMARL algorithm"):
        cb.make_experiment("leaders_coa", "ppo")


try:  # a Callback must be a module-level class: BenchMARL pickles the experiment's callbacks
    from benchmarl.experiment.callback import Callback
except ImportError:  # without the extra the tests that use it are skipped
    Callback = object


class Losses(Callback):
    """Collects every training step's losses."""

    def __init__(self):
        super().__init__()
        self.seen: dict[str, list[float]] = {}

    def on_train_end(self, training_td, group):
        for key, value in training_td.items():
            if key.startswith("loss"):
                self.seen.setdefault(group, []).append(float(value.mean()))


@pytest.mark.benchmarl
@pytest.mark.parametrize("name", cb.TASKS)
def test_each_task_trains_a_few_iterations_of_mappo(name, tmp_path):
    """Two MAPPO iterations of 8 frames (2 envs x 4 decisions of 5 world steps: one whole
    20-step episode each), one evaluation episode after each, the marl-eval JSON written."""
    _extra()
    losses = Losses()
    exp = cb.make_experiment(
        name,
        "mappo",
        seed=0,
        task_keys={"max_steps": 20, "action_repeat": 5},
        callbacks=[losses],
        save_folder=str(tmp_path),
        max_n_iters=2,
        max_n_frames=None,
        on_policy_collected_frames_per_batch=8,
        on_policy_n_envs_per_worker=2,
        on_policy_n_minibatch_iters=1,
        on_policy_minibatch_size=8,
        evaluation_interval=8,
        evaluation_episodes=1,
    )
    assert exp.group_map == cb.group_map(cb.make_parallel_env(cb.read_task_config(name)))
    assert exp.max_steps == 4
    for group, n in GROUPS[name].items():
        assert exp.observation_spec[group, "observation"].shape[0] == n
        assert tuple(exp.action_spec[group, "action"].shape) == (n, 2)
    exp.run()
    assert exp.n_iters_performed == 2 and exp.total_frames == 16
    assert set(losses.seen) == set(GROUPS[name])
    assert all(np.isfinite(v).all() and len(v) == 6 for v in losses.seen.values())
    assert math.isfinite(exp.mean_return) and exp.mean_return < 0  # -0.1 a world step
    (path,) = tmp_path.glob("*/*.json")
    runs = json.loads(path.read_text())["crestrl"][name]["mappo"]["seed_0"]
    assert set(runs) == {"step_1", "step_2", "absolute_metrics"}  # after each iteration
    last = runs["step_2"]
    assert last["step_count"] == 16 and len(last["return"]) == 1
    assert {f"{g}_return" for g in GROUPS[name]} <= set(last)
    assert {f"{g}_arrived_fraction" for g in GROUPS[name]} <= set(last)
    assert 0.0 <= last["arrived_fraction"][0] <= 1.0


@pytest.mark.benchmarl
def test_the_marl_baselines_entry_point_writes_marl_eval_json(tmp_path, monkeypatch):
    """`benchmarks/baselines.py --marl --budget smoke` with MADDPG, the off-policy path."""
    _extra()
    import importlib.util
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "benchmarks" / "baselines.py"
    spec = importlib.util.spec_from_file_location("baselines_marl_test", script)
    assert spec is not None and spec.loader is not None
    baselines = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, baselines)  # its dataclasses look it up
    spec.loader.exec_module(baselines)
    out, work = tmp_path / "out", tmp_path / "work"
    argv = ["--marl", "--budget", "smoke", "--algorithms", "maddpg"]
    assert baselines.main([*argv, "--out", str(out), "--work", str(work)]) == 0
    merged = json.loads((out / "baselines_marl.json").read_text())
    (seed,) = merged["crestrl"]["leaders_coa"]["maddpg"].values()
    assert seed["step_2"]["step_count"] == 16 and len(seed["step_2"]["arrived_fraction"]) == 1
    summary = json.loads((work / "summary.json").read_text())
    assert [(r["algorithm"], r["seed"], r["frames"]) for r in summary["rows"]] == [
        ("maddpg", 0, 16)
    ]
    assert "| maddpg | 0 | 16 |" in (out / "baselines_marl.md").read_text()
