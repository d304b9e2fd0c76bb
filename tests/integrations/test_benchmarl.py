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
        ({"progress_reward": -1.0}, "'progress_reward' must be a finite number >= 0"),
        ({"progress_reward": float("nan")}, "'progress_reward' must be a finite number >= 0"),
        ({"progress_reward": "10"}, "'progress_reward' must be a number"),
        ({"reward_scale": 0}, "'reward_scale' must be a finite number > 0"),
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


def _episode(keys, steps=30):
    """Rewards of every agent per decision of one episode, both leaders driven left."""
    env = cb.make_parallel_env(keys)
    env.reset(seed=0)
    out = []
    while env.agents and len(out) < steps:
        _, rewards, *_ = env.step({a: np.zeros(1) for a in env.agents})
        out.append(rewards)
    return env, out


def test_progress_reward_adds_k_times_the_distance_closed():
    plain_env, plain = _episode(_near_and_far())
    env, shaped = _episode(_near_and_far(progress_reward=2.5))
    assert type(plain_env).__name__ == "CellsParallelEnv"  # k = 0: the paper's env itself
    assert isinstance(env, cb.ProgressReward)
    assert [set(r) for r in plain] == [set(r) for r in shaped]  # same episode, same agents
    world = env.unwrapped.world
    start = np.array([[5.55, 5.0], [0.6, 0.6]])
    placode = world.placode_positions[0]
    reach = (0.5 + env.unwrapped.config.placodes.diameter) / 2
    gap0 = np.maximum(np.hypot(*(start - placode).T) - reach, 0.0)
    gap_end = np.maximum(np.hypot(*(world.positions[0, :2] - placode).T) - reach, 0.0)
    gap_end[world.arrival_step[0] >= 0] = 0.0
    for i, name in enumerate(("leader_0", "leader_1")):
        extra = sum(s[name] - p[name] for s, p in zip(shaped, plain, strict=True) if name in p)
        np.testing.assert_allclose(extra, 2.5 * (gap0[i] - gap_end[i]), rtol=1e-9, atol=1e-12)
    assert world.arrival_step[0, 0] >= 0 and world.arrival_step[0, 1] < 0
    _, scaled = _episode(_near_and_far(reward_scale=0.1))
    for s, p in zip(scaled, plain, strict=True):
        assert s.keys() == p.keys()
        assert all(s[a] == pytest.approx(0.1 * p[a], rel=1e-12, abs=0) for a in p)
    # leader_1 presses on the bottom-left wall, moving away from the placode: it pays
    assert sum(s["leader_1"] - p["leader_1"] for s, p in zip(shaped, plain, strict=True)) < 0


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


def _baselines(monkeypatch):
    """benchmarks/baselines.py as the module ``baselines``: imported from its folder on
    sys.path, so that the processes its study spawns (which inherit sys.path) find it."""
    import importlib
    from pathlib import Path

    monkeypatch.syspath_prepend(str(Path(__file__).resolve().parents[2] / "benchmarks"))
    monkeypatch.delitem(sys.modules, "baselines", raising=False)
    return importlib.import_module("baselines")


def _tiny_experiment(name, algorithm, tmp_path, **keys):
    return cb.make_experiment(
        name,
        algorithm,
        seed=0,
        task_keys={"max_steps": 20, "action_repeat": 5},
        save_folder=str(tmp_path),
        max_n_iters=1,
        max_n_frames=None,
        on_policy_collected_frames_per_batch=8,
        on_policy_n_envs_per_worker=2,
        off_policy_collected_frames_per_batch=8,
        off_policy_n_envs_per_worker=2,
        evaluation=False,
        **keys,
    )


@pytest.mark.benchmarl
@pytest.mark.parametrize("algorithm", ["mappo", "maddpg"])
def test_policy_function_acts_as_the_experiments_deterministic_policy(algorithm, tmp_path):
    _extra()
    import torch
    from torchrl.envs.utils import ExplorationType, set_exploration_type

    exp = _tiny_experiment("leaders_followers", algorithm, tmp_path)
    act = cb.policy_function(exp)
    env = cb.make_torchrl_env(cb.read_task_config("leaders_followers"), seed=3)
    td = env.reset()
    obs = {g: td[g, "observation"].numpy()[None] for g in env.group_map}
    got = act(obs)
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        want = exp.policy(td.unsqueeze(0))
    for g in env.group_map:
        assert got[g].shape == (1, GROUPS["leaders_followers"][g], 2)
        np.testing.assert_allclose(got[g], want[g, "action"].numpy(), rtol=0, atol=1e-7)
    again = act({"leader": obs["leader"]})  # one group alone: each group has its own policy
    assert set(again) == {"leader"} and np.array_equal(again["leader"], got["leader"])


@pytest.mark.benchmarl
def test_unknown_algorithm_and_model_keys_are_refused():
    _extra()
    with pytest.raises(
        ConfigError, match=r"unknown BenchMARL algorithm key entropy; its keys are .*entropy_coef"
    ):
        cb.make_experiment("leaders_coa", "mappo", algorithm_keys={"entropy": 0.1})
    with pytest.raises(
        ConfigError, match="unknown BenchMARL policy model key cells; its keys are num_cells"
    ):
        cb.make_experiment("leaders_coa", "mappo", policy_model={"cells": [8]})


@pytest.mark.benchmarl
def test_the_transferred_actor_steers_as_the_shipped_one(tmp_path, monkeypatch):
    """MADDPG's leader policy after the transfer gives the shipped 3.1 actor's force
    directions on the probe grid (the C3a inputs start at zero weight; tanh of the scaled
    output keeps the direction)."""
    _extra()
    import torch

    from crestrl.experiments.evaluate import direction_errors
    from crestrl.reproduce.pretrained import PACKAGE_SET, load_set
    from crestrl.training.actors import load_actors

    bl = _baselines(monkeypatch)
    policy = {"num_cells": [64, 128, 64], "activation_class": torch.nn.ReLU}
    exp = _tiny_experiment("leaders_coa", "maddpg", tmp_path, policy_model=policy)
    untouched = bl.marl_predict(exp, 10)
    cfg = bl.load_config("leaders_coa", ["env.action=direction"])
    before = direction_errors(cfg, bl._Directions(untouched))["learned_directions"]
    bl._transfer_into(exp)
    (agent,) = load_actors(load_set(PACKAGE_SET).run(bl.TRANSFER_ACTOR)).values()

    class Shipped:  # the 3.1 actor sees (position, Sdf1): the probes' C3a columns are zero
        def policy_directions(self, obs, target=False):
            assert not obs[:, 4:].any()
            return agent.policy_directions(obs[:, :4])

    shipped = direction_errors(cfg, Shipped())["learned_directions"]
    moved = direction_errors(cfg, bl._Directions(bl.marl_predict(exp, 10)))
    angle = np.degrees(np.arccos(np.clip((moved["learned_directions"] * shipped).sum(-1), -1, 1)))
    assert angle.max() < 0.05
    assert np.degrees(np.arccos(np.clip((before * shipped).sum(-1), -1, 1))).mean() > 10
    target = exp.losses["leader"].target_actor_network_params.flatten_keys()
    actor = exp.losses["leader"].actor_network_params.flatten_keys()
    assert all(torch.equal(target[k], actor[k]) for k in actor.keys())


@pytest.mark.benchmarl
def test_the_marl_baselines_entry_point_writes_marl_eval_json(tmp_path, monkeypatch):
    """`benchmarks/baselines.py --marl --budget smoke` with MADDPG (the off-policy path, the
    transfer run): the marl-eval JSON under each variant's name, the rows, the figure and
    baselines.md; a second invocation trains nothing."""
    _extra()
    import shutil
    from pathlib import Path

    baselines = _baselines(monkeypatch)
    out, work = tmp_path / "out", tmp_path / "work"
    out.mkdir()
    kept = Path(__file__).resolve().parents[2] / "docs" / "results"
    shutil.copy(kept / "baselines.json", out / "baselines.json")
    argv = ["--marl", "--budget", "smoke", "--algorithms", "maddpg", "--jobs", "2"]
    report = ["--report", str(kept / "report.json")]
    assert baselines.main([*argv, "--out", str(out), "--work", str(work), *report]) == 0
    merged = json.loads((out / "baselines_marl.json").read_text())
    assert set(merged["crestrl"]) == {"leaders_coa", "leaders_followers"}
    assert set(merged["crestrl"]["leaders_coa"]) == {"maddpg", "maddpg_progress", "maddpg_transfer"}
    (seed,) = merged["crestrl"]["leaders_coa"]["maddpg"].values()
    assert seed["step_2"]["step_count"] == 16 and len(seed["step_2"]["arrived_fraction"]) == 1
    runs = json.loads((out / "baselines_marl_runs.json").read_text())
    assert [(r["task"], r["variant"], r["seed"], r["frames"]) for r in runs["rows"]] == [
        ("leaders_coa", "maddpg", 0, 16),
        ("leaders_coa", "maddpg_progress", 0, 16),
        ("leaders_coa", "maddpg_transfer", 0, 16),
        ("leaders_followers", "maddpg", 0, 16),
    ]
    for r in runs["rows"]:
        assert 0.0 <= r["arrived_fraction"] <= 1.0 and r["mean_return"] < 0
        assert len(r["curve"]) == 2 and r["eval_seconds"] > 0
    assert set(runs["rows"][3]["arrived_fraction_by_group"]) == {"leader", "follower"}
    assert runs["rows"][2]["arrived_fraction"] == 1.0  # the 3.1 actor brings them home
    assert {a["task"] for a in runs["rule"]} == {"leaders_coa", "leaders_followers"}
    assert {x["policy"] for x in runs["analysis"]["returns"]} == {
        "gradient rule",
        "C3a cue only",
        "still",
    }
    assert (out / "baselines_marl.png").stat().st_size > 10_000
    page = (out / "baselines.md").read_text()
    assert "## BenchMARL: MAPPO, IPPO and MADDPG" in page
    assert "| leaders_followers | MADDPG, BenchMARL's defaults | 1 | 16 (160) |" in page
    rows = sorted((work / "rows").glob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in rows]
    assert baselines.main([*argv, "--out", str(out), "--work", str(work), *report]) == 0
    assert [p.stat().st_mtime_ns for p in rows] == stamps  # every row reused
    assert baselines.main([*argv, "--out", str(out), "--tasks", "leaders"]) == 2
    assert baselines.main([*argv, "--out", str(out), "--jobs", "0"]) == 2
