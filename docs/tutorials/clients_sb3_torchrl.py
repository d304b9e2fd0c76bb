"""
Bring your own learner: Stable-Baselines3 and TorchRL
=====================================================

crestrl's environments are standard: ``crestrl/SingleLeader-v0`` is a Gymnasium env (paper
3.1) and :func:`crestrl.envs.parallel_env` a PettingZoo ``ParallelEnv`` of the multi-cell
scenarios (3.2, 3.3). This tutorial trains Stable-Baselines3's TD3 on the single leader and
runs a multi-agent TorchRL rollout of ten leaders. It needs the optional ``clients`` extra::

    pip install -c constraints.txt -e '.[clients]'

The docs show this page unrun; its test runs it where the extra is installed and is skipped
otherwise.
"""

# %%
# Settings a generic learner needs
# --------------------------------
# Under the paper's reward (-0.1 per step, 0 on arrival) a random policy almost never reaches
# the placode within 10,000 steps, so every return looks the same to a generic algorithm.
# Three env options fix that without touching the task: hold each action for ten world steps
# (``action_repeat=10``, rewards summed), the 2-D ``action="direction"`` (no wrap at
# psi = 0 / 2 pi) and shorter training episodes (``max_steps=2000``). Every option of the env
# is on :doc:`its page </generated/envs/single-leader>`.
import os

import gymnasium as gym
import stable_baselines3 as sb3
import torch

import crestrl  # noqa: F401  (registers crestrl/SingleLeader-v0)

torch.set_num_threads(1)  # networks this small run fastest on one thread

FAST = os.environ.get("CRESTRL_TUTORIAL_FAST") == "1"
DECISIONS = 300 if FAST else 30_000  # 30,000: every evaluation start arrives (see below)

env = gym.make("crestrl/SingleLeader-v0", action="direction", action_repeat=10, max_steps=2000)
print(env.observation_space, env.action_space)

# %%
# Train TD3
# ---------
# The recipe of :doc:`/results/baselines`, where TD3 and SAC (30,000 decisions) and PPO
# (200,000) reach the placode from all 200 evaluation starts, with direction errors of 8.6 to
# 10 degrees against the gradient.
model = sb3.TD3(
    "MlpPolicy",
    env,
    learning_rate=1e-3,
    batch_size=256,
    gamma=0.98,
    learning_starts=min(1000, DECISIONS // 2),
    seed=0,
    policy_kwargs={"net_arch": [256, 256]},
)
model.learn(DECISIONS)

# %%
# Evaluate on the paper's task: one world step per action, 10,000-step episodes. Episode k of
# a root seed starts where ``crestrl simulate --seed`` starts it, so these starts are those of
# the agent-based model's runs with the same seed.
test_env = gym.make("crestrl/SingleLeader-v0", action="direction", max_steps=300 if FAST else None)
steps = []
obs, info = test_env.reset(seed=2027)
for _ in range(2 if FAST else 50):
    done = False
    while not done:
        action, _ = model.predict(obs, deterministic=True)
        obs, reward, terminated, truncated, info = test_env.step(action)
        done = terminated or truncated
    steps.append(info["arrival_step"])
    obs, info = test_env.reset()
print("arrival steps (-1: did not arrive):", steps)

# %%
# PettingZoo through TorchRL
# --------------------------
# Every NC cell of a multi-cell scenario is an agent (``leader_0..``, ``follower_0..``).
# Actions for agents that have arrived are ignored, so TorchRL's wrapper with a mask runs
# whole episodes; here every leader gets the same action, just to show the shapes.
from torchrl.envs.libs.pettingzoo import PettingZooWrapper

from crestrl.envs import parallel_env

penv = PettingZooWrapper(
    env=parallel_env("leaders_cil", max_steps=50), use_mask=True, done_on_any=False
)
(group,) = penv.group_map
key = (group, "action")


def constant(td):
    return td.set(key, torch.full_like(penv.full_action_spec[key].zero(), 0.5))


rollout = penv.rollout(50, policy=constant, break_when_any_done=False, break_when_all_done=True)
print(group, "agents:", penv.group_map[group])
print("rollout:", rollout.batch_size, "observation", tuple(rollout[group, "observation"].shape))

# %%
# Parameter-shared training on the multi-agent env wants a fixed agent list:
# ``parallel_env(..., keep_arrived=True)`` keeps arrived agents until the episode ends (reward
# 0, observation held), which SuperSuit's ``pettingzoo_env_to_vec_env_v1`` turns into a vector
# env for Stable-Baselines3 (see ``benchmarks/baselines.py``).
