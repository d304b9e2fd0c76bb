"""The learners of a run: one DDPG per cell type, which of them learn, and their start.

All cells of a type share its learner (actor, critic, replay memory). ``train.learn`` names
the types that learn (all by default); the others are frozen: driven by their network when
``train.init_from`` brought one, else by the agent-based rule. ``train.init_from`` copies the
networks of a previous run, widening their first layer to observation features added since
(:func:`widen_inputs`); ``train.continue_from`` then hands each learning type its whole
learner from a previous run of the same learners (:func:`continue_from`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from crestrl.agents.ddpg import DDPG
from crestrl.config import Config, DDPGConfig, load_config
from crestrl.envs import task
from crestrl.envs.task import FeatureGroup
from crestrl.errors import CrestrlError
from crestrl.seeding import derived_seed
from crestrl.training.actors import load_agents

__all__ = [
    "agent_config",
    "continue_from",
    "init_from",
    "learning_types",
    "make_agents",
    "widen_inputs",
]


def agent_config(config: Config, group: str) -> DDPGConfig:
    """The learner settings of a cell type: ``[leader_agent]`` or ``[follower_agent]``."""
    return config.leader_agent if group == "leader" else config.follower_agent


def make_agents(config: Config, groups: tuple[FeatureGroup, ...]) -> dict[str, DDPG]:
    """A fresh learner for each cell type, seeded from the run's seed and the type's place."""
    return {
        g.name: DDPG(g.dim, agent_config(config, g.name), seed=derived_seed(config.seed, gi))
        for gi, g in enumerate(groups)
    }


def learning_types(config: Config, groups: tuple[FeatureGroup, ...]) -> set[str]:
    """The cell types that learn (``train.learn``, all when empty); refuses a list naming
    none of this scenario's."""
    learn = config.train.learn
    present = [g.name for g in groups]
    learning: set[str] = {n for n in present if not learn or n in learn}
    if not learning:
        raise CrestrlError(
            f"train.learn = {list(learn)} names no cell type of this scenario (present: {present})"
        )
    return learning


def _run_groups(run: Path) -> dict[str, FeatureGroup]:
    """The feature groups of a previous run, by cell type, from its config (none without one)."""
    cfg = run / "config.toml"
    return {g.name: g for g in task.feature_groups(load_config(cfg))} if cfg.exists() else {}


def init_from(agents: dict[str, DDPG], groups: tuple[FeatureGroup, ...], run: Path) -> set[str]:
    """Copy the networks of a previous run into the learners of the same cell types; returns
    the types that got one.

    Observations may have gained features since (a 3.1 leader sees (x, y, Sdf1), a CoA
    leader also C3a): the new input columns start at zero weight, so the transferred
    network first acts exactly as before and learns to use the new cue.
    """
    src = load_agents(run)
    src_groups = _run_groups(run)
    done: set[str] = set()
    for g in groups:
        if g.name not in src:
            continue
        agent = agents[g.name]
        state = src[g.name].state_dict(include_replay=False)
        old = src_groups.get(g.name)
        old_features = old.features if old is not None else g.features
        times = {"old_time": src[g.name].config.time_input, "new_time": agent.config.time_input}
        keep = {
            k: widen_inputs(
                state[k],
                old_features,
                g.features,
                agent.obs_dim,
                **(times if k.startswith("critic") else {}),
            )
            for k in ("actor", "critic", "actor_target", "critic_target")
        }
        agent_state = agent.state_dict(include_replay=True)
        agent_state.update(keep)
        agent.load_state_dict(agent_state)
        done.add(g.name)
    return done


def continue_from(
    agents: dict[str, DDPG],
    groups: tuple[FeatureGroup, ...],
    learning: set[str],
    run: Path,
) -> None:
    """Give every learning type the whole learner of the training run ``run``: networks,
    targets, optimisers, noise and counters, all but the replay memory, which refills here.

    The learners must be the same (observation features, time input, network shapes): a
    continuation that widened or narrowed a network would not be one.
    """
    if not (run / "final").is_dir() and not (run / "checkpoint").is_dir():
        raise CrestrlError(
            f"train.continue_from: {run} is not a training run (no final/ or checkpoint/); "
            "exported actors hold no optimiser or noise to continue"
        )
    src = load_agents(run)
    src_groups = _run_groups(run)
    for g in groups:
        if g.name not in learning:
            continue
        if g.name not in src:
            raise CrestrlError(
                f"train.continue_from: {run} holds no {g.name} learner (it has {sorted(src)})"
            )
        old = src_groups.get(g.name)
        agent, theirs = agents[g.name], src[g.name]
        if old is not None and old.features != g.features:
            raise CrestrlError(
                f"train.continue_from: the {g.name} observation {list(g.features)} differs "
                f"from the continued run's {list(old.features)}"
            )
        if theirs.config.time_input != agent.config.time_input:
            raise CrestrlError(
                f"train.continue_from: {g.name}_agent.time_input differs from the continued "
                f"run's ({theirs.config.time_input})"
            )
        try:
            agent.load_state_dict(theirs.state_dict(include_replay=False))
        except ValueError as exc:
            raise CrestrlError(f"train.continue_from: {g.name}: {exc}") from None


def _input_columns(features: tuple[str, ...]) -> list[str]:
    return [f"{f}.{i}" for f in features for i in range(task.FEATURE_DIMS[f])]


def widen_inputs(
    net: dict[str, Any],
    old: tuple[str, ...],
    new: tuple[str, ...],
    obs_dim: int,
    *,
    old_time: bool = False,
    new_time: bool = False,
) -> dict[str, Any]:
    """A network state dict whose first layer takes observation features ``new``.

    Columns of features present in ``old`` are copied, columns of added features are zero;
    a critic's time-left input (``old_time``, ``new_time``: ``time_input`` of the two
    learners) follows the features, zero when it is new; inputs after the observation (the
    critic's action) keep their order. Dropping a feature or the time input is refused: the
    old network's behaviour would change silently.
    """
    if tuple(old) == tuple(new) and old_time == new_time:
        return net
    missing = [f for f in old if f not in new] + (["time left"] if old_time > new_time else [])
    if missing:
        raise CrestrlError(
            f"train.init_from: the new observation {list(new)} lacks {missing} that the "
            f"initialising networks were trained on ({list(old)})"
        )
    cols_old = _input_columns(old) + ["time"] * old_time
    cols_new = _input_columns(new) + ["time"] * new_time
    if len(cols_new) != obs_dim + new_time:
        raise CrestrlError(f"train.init_from: features {list(new)} do not give {obs_dim} inputs")
    first = next(k for k in net if k.endswith(".weight"))  # layer order: "net.0.weight"
    w_old = net[first]
    extra = w_old.shape[1] - len(cols_old)  # critic: the action inputs after the observation
    w_new = w_old.new_zeros((w_old.shape[0], len(cols_new) + extra))
    for j, col in enumerate(cols_new):
        if col in cols_old:
            w_new[:, j] = w_old[:, cols_old.index(col)]
    if extra:
        w_new[:, len(cols_new) :] = w_old[:, len(cols_old) :]
    out = dict(net)
    out[first] = w_new
    return out
