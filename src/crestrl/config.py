"""Scenario configuration: typed, frozen dataclasses loaded from TOML and validated on load.

A config file has one table per section below; every key is optional and falls back to the
documented default (the defaults are those of ``docs/model/index.md``, which lists the paper's value
beside each). Loading refuses, with one line naming the key, the value and what is allowed:
an unknown section or key, a value of the wrong type, a value out of range, overlapping explicit
positions and an unstable diffusion setting.

``--set section.key=value`` overrides (see :func:`apply_overrides`) are applied to the raw
table before validation, so they are checked exactly like the file.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import os
import tomllib
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal

import tomli_w

from crestrl.errors import ConfigError, shown
from crestrl.fields.diffusion import check_stability, stability_number

__all__ = [
    "ArrivalConfig",
    "BoxConfig",
    "C3aConfig",
    "CellTypeConfig",
    "CellsConfig",
    "Config",
    "DDPGConfig",
    "EnvConfig",
    "EpisodeConfig",
    "FollowerTypeConfig",
    "GridConfig",
    "NumericsConfig",
    "PhysicsConfig",
    "PlacodeConfig",
    "ScenarioInfo",
    "Sdf1Config",
    "StartConfig",
    "TrainConfig",
    "apply_overrides",
    "available_memory",
    "bundled_scenarios",
    "check_bytes",
    "check_memory",
    "check_network_shape",
    "estimate_memory",
    "load_config",
    "resolve_config",
    "with_paper_fields",
]


#: Largest physics.dt allowed (see PhysicsConfig.dt for the reason).
MAX_PARTICLE_DT = 0.15
#: Most FTCS substeps of one particle step (physics.dt / c3a.dt): each costs a pass over the grid.
MAX_C3A_SUBSTEPS = 10_000
#: Most grid intervals along the box side: beyond, the grid alone outgrows any memory.
MAX_GRID_INTERVALS = 1_000_000
#: Most FTCS steps of the Sdf1 warm-up (sdf1.warmup_time / sdf1.dt), each a pass over the grid.
MAX_SDF1_SUBSTEPS = 10_000_000
#: sdf1.warmup_time is at most this many box diffusion times box.size^2 / sdf1.diffusivity.
MAX_WARMUP_DIFFUSION_TIMES = 100.0
# Limits before work: every count, size and shape a config or a file sets has a maximum, so
# that no input can make crestrl allocate or loop without bound before a check refuses it.
#: Largest seed: TOML integers are signed 64-bit, so a config.toml with it stays readable.
MAX_SEED = 2**63 - 1
#: Most bytes of a config file, checked before it is parsed (a scenario is a few KB).
MAX_CONFIG_BYTES = 2**20
#: Most entries of any list of a config (positions, regions, observations...).
MAX_LIST_LENGTH = 10_000
#: Most NC cells of one type, and most placodes.
MAX_CELLS = 5000
#: Most hidden layers, the widest one and the most parameters of one actor or critic.
MAX_HIDDEN_LAYERS = 16
MAX_HIDDEN_WIDTH = 4096
MAX_NETWORK_PARAMETERS = 10_000_000
#: Widest observation and action a learner sees (position, sdf1 and c3a directions; a
#: direction), the shapes a network is checked against before it is built.
MAX_OBS_DIM, MAX_ACT_DIM = 6, 2
#: Most particle steps of one episode, and most transitions of one replay memory.
MAX_EPISODE_STEPS = 10_000_000
MAX_MEMORY_SIZE = 100_000_000
#: Most env steps (and step-counted intervals) of one training run.
MAX_ENV_STEPS = 10**12
#: Most episodes of one evaluation or simulation.
MAX_EPISODES = 1_000_000
#: Most threads a setting may ask for.
MAX_THREADS = 1024


def _f(default: Any, doc: str, **limits: Any) -> Any:
    """A dataclass field with a docstring and optional numeric limits (min, max, gt, lt);
    ``why``, if given, is the reason for the limits, told with a refusal."""
    return field(default=default, metadata={"doc": doc, **limits})


def _flist(default: Sequence[Any], doc: str, **limits: Any) -> Any:
    return field(default_factory=lambda: tuple(default), metadata={"doc": doc, **limits})


@dataclass(frozen=True)
class ScenarioInfo:
    """The ``[scenario]`` table: the scenario's name and what it models."""

    name: str = _f("custom", "Short name of the scenario, used in run names and reports.")
    description: str = _f("", "One sentence saying what the scenario models.")


@dataclass(frozen=True)
class BoxConfig:
    """The ``[box]`` table: the square box the cells move in."""

    size: float = _f(10.0, "Side of the square box [0, size]^2 (paper: 10).", gt=0.0)


@dataclass(frozen=True)
class CellTypeConfig:
    """The ``[leaders]`` and ``[followers]`` tables: cell count and cue weight of one type."""

    count: int = _f(0, "Number of cells of this type.", min=0, max=MAX_CELLS)
    w_local: float = _f(
        0.0,
        "Weight of the local C3a cue: reward R = w_local R_local + (1 - w_local) R_step, and "
        "the agent-based direction unit((1 - w_local) g_sdf1 + w_local g_c3a) (paper 3.2).",
        min=0.0,
        max=1.0,
    )
    force_law: Literal["physics", "constant", "proportional"] = _f(
        "physics",
        "Self-driven force magnitude of this type: 'physics' follows physics.force_law; "
        "'constant' or 'proportional' set it for this type alone "
        "(docs/model/open-choices.md 2.19).",
    )
    cue_mix: Literal["unit", "raw"] = _f(
        "unit",
        "How the agent-based rule mixes the two cues: 'unit' weighs the unit gradient "
        "directions, unit((1 - w) u_sdf1 + w u_c3a); 'raw' the raw gradients, unit((1 - w) "
        "grad Sdf1 + w grad C3a) (docs/model/open-choices.md 2.19). Learned policies and rewards "
        "ignore it.",
    )


@dataclass(frozen=True)
class FollowerTypeConfig(CellTypeConfig):
    """The ``[followers]`` table: a cell type's keys and the followers-per-leader ratio."""

    per_leader: float = _f(
        0.0,
        "Followers per leader: when > 0, followers.count = per_leader leaders.count rounded "
        "half up, overriding followers.count; 0 keeps followers.count "
        "(docs/model/open-choices.md 2.19).",
        min=0.0,
        max=1000.0,
    )


@dataclass(frozen=True)
class CellsConfig:
    """The ``[cells]`` table: what every NC cell shares."""

    diameter: float = _f(0.5, "Diameter of every NC cell (paper: 0.5).", gt=0.0)


@dataclass(frozen=True)
class StartConfig:
    """The ``[start]`` table: where the NC cells start each episode."""

    layout: Literal["uniform", "region", "explicit"] = _f(
        "uniform",
        "Initial positions: 'uniform' over the whole box, 'region' uniform inside `region`, "
        "'explicit' from `positions` (leaders first, then followers).",
    )
    region: tuple[float, ...] = _flist(
        (0.0, 10.0, 0.0, 10.0),
        "[xmin, xmax, ymin, ymax] of the area holding the cells (layout 'region').",
    )
    leader_region: tuple[float, ...] = _flist(
        (),
        "[xmin, xmax, ymin, ymax] for the leaders only (layout 'region'); empty = `region`.",
    )
    follower_region: tuple[float, ...] = _flist(
        (),
        "[xmin, xmax, ymin, ymax] for the followers only (layout 'region'); empty = `region`.",
    )
    positions: tuple[tuple[float, ...], ...] = _flist((), "Explicit [x, y] of every NC cell.")
    region_height: float = _f(
        0.0,
        "When > 0, the height of `region`: its ymax becomes ymin + region_height (the leader "
        "and follower regions are kept); 0 keeps `region` as given. Layout 'region' only: "
        "another layout ignores `region`, so a height there is refused "
        "(docs/model/open-choices.md 2.19).",
        min=0.0,
    )
    placode_clearance: float = _f(
        0.0, "Extra distance kept from placode contact when drawing random starts.", min=0.0
    )
    max_tries: int = _f(
        100000, "Rejection-sampling attempts before giving up.", min=1, max=100_000_000
    )

    def __post_init__(self) -> None:
        # One place applies the height, whatever built the section (loader, replace, tests).
        if self.region_height > 0 and len(self.region) == 4:
            x0, x1, y0, _ = self.region
            object.__setattr__(self, "region", (x0, x1, y0, y0 + self.region_height))


@dataclass(frozen=True)
class PlacodeConfig:
    """The ``[placodes]`` table: the fixed placode cells that hold Sdf1 and are the target."""

    layout: Literal["explicit", "top_row"] = _f(
        "explicit",
        "'explicit' uses `positions`; 'top_row' puts `count` touching placode cells along the "
        "top wall (paper 3.3).",
    )
    positions: tuple[tuple[float, ...], ...] = _flist(((5.0, 5.0),), "Placode centres [x, y].")
    count: int = _f(20, "Number of placode cells for layout 'top_row'.", min=1, max=MAX_CELLS)
    diameter: float = _f(0.5, "Diameter of placode cells (paper: 0.5).", gt=0.0)


@dataclass(frozen=True)
class PhysicsConfig:
    """The ``[physics]`` table: particle dynamics (paper 2.1, eqs. 1-7)."""

    dt: float = _f(
        0.1,
        "Particle time step (paper: 0.1). At most 0.15: contacts (eq. 2) are stiff and "
        "integrated explicitly; with the default contact parameters a step of 0.2 "
        "(leaders_followers) or 0.27 (leaders_cil) lets colliding cells overlap deeply within "
        "one step and throws them out of the box.",
        gt=0.0,
        max=MAX_PARTICLE_DT,
        why="contacts are integrated explicitly and throw cells out of the box from dt = 0.2",
    )
    mass: float = _f(1.0, "Cell mass m (paper: 1).", gt=0.0)
    tau: float = _f(0.5, "Damping relaxation time; drag force -(m/tau) v (paper: 0.5).", gt=0.0)
    force_law: Literal["constant", "proportional"] = _f(
        "constant",
        "Self-driven force magnitude: 'constant' = force_gain (authors' code; "
        "docs/model/physics.md 2.1) or 'proportional' = force_gain |grad C| (paper eq. 1 "
        "literally).",
    )
    force_gain: float = _f(0.4, "A0 in eq. 1 (paper: 0.4).", min=0.0)
    repulsion_strength: float = _f(100.0, "B in eq. 2 (paper: 100).", min=0.0)
    repulsion_length: float = _f(0.08, "E in eq. 2 (paper: 0.08).", gt=0.0)
    contact_mass: float = _f(
        80.0,
        "Inertia that contact forces act on: acceleration = F_contact / contact_mass. The paper's "
        "m = 1 makes a first contact throw cells apart at speed ~10; the authors' code uses 80 "
        "(docs/model/physics.md 2.2). Set 1.0 for the literal paper.",
        gt=0.0,
    )
    neighbors: Literal["cell_list", "dense"] = _f(
        "cell_list", "Contact search: a cell list (O(N)) or all pairs (O(N^2), the reference)."
    )
    rest_without_cue: bool = _f(
        True,
        "A cell that senses none of the gradients it weighs ((1 - w_l) |grad Sdf1| + w_l "
        "|grad C3a| = 0, e.g. a follower deep inside a group, where the C3a of the others is "
        "held all around it) has no self-driven force, whatever direction its policy gave, as "
        "under the agent-based rule and the proportional force law. false: it pushes with "
        "force_gain in the direction given (docs/model/measured.md 2.15).",
    )


@dataclass(frozen=True)
class GridConfig:
    """The ``[grid]`` table: the nodes the chemical fields live on."""

    spacing: float = _f(0.1, "Distance between field nodes, dx = dy (paper: 0.1).", gt=0.0)


@dataclass(frozen=True)
class Sdf1Config:
    """The ``[sdf1]`` table: the stationary chemo-attractant held by the placodes (paper 2.2)."""

    diffusivity: float = _f(1.0, "D (paper: 1).", gt=0.0)
    dt: float = _f(0.001, "FTCS time step (paper: 0.001).", gt=0.0)
    boundary: Literal["zero_flux", "absorbing"] = _f(
        "zero_flux", "Wall condition: zero flux (paper) or C = 0 (authors' code)."
    )
    decay: float = _f(0.0, "Linear decay rate k in dC/dt = D lap C - k C.", min=0.0)
    source_value: float = _f(1.0, "Value held on the nodes a placode covers (paper: 1).", gt=0.0)
    warmup_time: float = _f(
        1.0,
        "Diffusion time before the field is frozen (docs/model/physics.md 2.3; the code used 1). "
        "At most 100 box.size^2 / diffusivity (1e4 for the default box): by then the field has "
        "reached its steady state, so a longer warm-up changes nothing and only costs time "
        "(warmup_time / dt grid passes before the first step).",
        gt=0.0,
    )


@dataclass(frozen=True)
class C3aConfig:
    """The ``[c3a]`` table: the co-attractant every NC cell secretes (paper 2.2, 3.2)."""

    enabled: bool = _f(False, "Cells secrete C3a (co-attraction); off for 'CIL without CoA'.")
    diffusivity: float = _f(1.0, "D (paper: 1).", gt=0.0)
    dt: float = _f(0.001, "FTCS time step; dt_particle / dt substeps per particle step.", gt=0.0)
    boundary: Literal["zero_flux", "absorbing"] = _f("zero_flux", "Wall condition.")
    decay: float = _f(0.0, "Linear decay rate k.", min=0.0)
    source_value: float = _f(1.0, "Value held on the nodes a cell covers (paper: 1).", gt=0.0)
    leader_source_factor: float = _f(
        1.0,
        "A leader holds the nodes it covers at leader_source_factor source_value; 0 = leaders "
        "secrete nothing (they hold no node: not a sink at 0). Where two cells' disks share a "
        "node, the larger value is held (docs/model/open-choices.md 2.19).",
        min=0.0,
        max=1.0,
    )
    follower_source_factor: float = _f(
        1.0,
        "As leader_source_factor, for the followers.",
        min=0.0,
        max=1.0,
    )
    sensing: Literal["others", "ring"] = _f(
        "others",
        "How a cell reads C3a without its own secretion (docs/model/physics.md 2.4): 'others' "
        "keeps one field per cell made by all other cells (exact, N fields); 'ring' averages the "
        "shared field on a ring around the cell (cheap, biased by the cell's own trail).",
    )
    ring_radius: float = _f(0.5, "Radius of the sensing ring for sensing = 'ring'.", gt=0.0)
    leader_sources: Literal["all", "leaders"] = _f(
        "all",
        "Whose C3a a leader senses (docs/model/collective.md 2.10): 'all' other NC cells (paper "
        "2.4: follower C3a attracts 'the other followers and the leaders') or the other 'leaders' "
        "only (paper 3.3: leaders are driven by Sdf1 'and the C3a secreted by other leader "
        "cells').",
    )
    follower_sources: Literal["all", "leaders"] = _f(
        "all",
        "Whose C3a a follower senses (docs/model/collective.md 2.10): 'all' other NC cells (the "
        "paper's rule), or 'leaders' only (one leader-made field per world; an option outside the "
        "paper for studying why followers do or do not follow).",
    )
    scheme: Literal["paper", "coarse", "window"] = _f(
        "paper",
        "How the per-cell fields are solved (docs/model/cheap-fields.md 2.18). 'paper': eq. 9 on "
        "the grid, the reference, always used by evaluation and reproduce. 'coarse': a coarser "
        "grid (coarse_spacing, coarse_substeps), disks held in proportion to the area they cover. "
        "'window': that coarse far field plus a window of the paper's grid around each sensing "
        "cell (window_half_width, window_substeps) with the other disks held exactly. The "
        "cheap schemes are for training (train.paper_fields_fraction).",
    )
    coarse_spacing: float = _f(
        0.25, "Node distance of the coarse field of the cheap schemes.", gt=0.0
    )
    coarse_substeps: int = _f(
        8,
        "FTCS substeps of the coarse field per particle step (at least 4 D physics.dt / "
        "coarse_spacing^2 for stability).",
        min=1,
        max=MAX_C3A_SUBSTEPS,
    )
    window_half_width: int = _f(
        10,
        "Scheme 'window': the window spans 2 w + 1 grid nodes a side around the sensing cell.",
        min=3,
        max=MAX_GRID_INTERVALS // 2,
    )
    window_substeps: int = _f(
        50,
        "Scheme 'window': FTCS substeps of the window per particle step (at least 4 D "
        "physics.dt / grid.spacing^2 for stability; the paper's dt gives 100).",
        min=1,
        max=MAX_C3A_SUBSTEPS,
    )


@dataclass(frozen=True)
class ArrivalConfig:
    """The ``[arrival]`` table: when a cell has arrived and what it does then."""

    rule: Literal["remove", "stay", "chain"] = _f(
        "remove",
        "What an arrived cell does (docs/model/physics.md 2.5): 'remove' leaves the box; 'stay' is "
        "frozen where it touched; 'chain' is frozen and counts as a target for later cells.",
    )
    required: Literal["all", "leaders"] = _f(
        "all", "Which NC cells must arrive for the episode to end early."
    )
    chain_max_distance: float = _f(
        0.0,
        "Rule 'chain': touching an arrived cell counts as arriving only for a cell whose centre "
        "lies within this distance of the nearest placode centre (touching a placode always "
        "counts); 0 = any distance, as before (docs/model/open-choices.md 2.19).",
        min=0.0,
    )


@dataclass(frozen=True)
class EpisodeConfig:
    """The ``[episode]`` table: the length of an episode."""

    max_steps: int = _f(
        10000,
        "Particle steps before an episode is truncated (paper: 10,000).",
        min=1,
        max=MAX_EPISODE_STEPS,
    )


@dataclass(frozen=True)
class DDPGConfig:
    """Hyper-parameters of one DDPG learner (actor, critic, replay, exploration)."""

    hidden: tuple[int, ...] = _f(
        (64, 128, 64),
        "Widths of the hidden ReLU layers of actor and critic (paper: 64-128-64, He init).",
    )
    action: Literal["angle", "direction"] = _f(
        "angle",
        "Action parameterisation. 'angle' (paper): one tanh output a in [-1, 1], force angle "
        "psi = pi (a + 1); it wraps at psi = 0 / 2 pi, which a continuous actor cannot follow "
        "(docs/model/agents.md 2.9). 'direction': two unbounded outputs u, the force points along "
        "u / |u|; the critic sees that unit vector.",
    )
    direction_norm_penalty: float = _f(
        1e-2,
        "Weight of (|u| - 1)^2 in the actor loss for action 'direction': keeps |u| near 1 so "
        "u / |u| stays well conditioned.",
        min=0.0,
    )
    actor_lr: float = _f(1e-4, "Adam learning rate of the actor (paper: 1e-4).", gt=0.0)
    critic_lr: float = _f(
        1e-4,
        "Adam learning rate of the critic (paper: 1e-4; the authors' code used 1e-3).",
        gt=0.0,
    )
    target_rate: float = _f(
        0.1,
        "Soft target update rate phi, theta' <- phi theta + (1 - phi) theta' (paper eq. 14: 0.1).",
        gt=0.0,
        max=1.0,
    )
    gamma: float = _f(
        1.0,
        "Discount factor (paper: 1.0 for leaders, 0.0 for followers). gamma = 1 has no finite "
        "value for states that never terminate (the trials of docs/model/measured.md 2.16 used "
        "0.99-0.995).",
        min=0.0,
        max=1.0,
    )
    time_input: bool = _f(
        False,
        "The critic also sees the time left of its training episode (a fraction of "
        "train.episode_max_steps; the actor does not), and a decision cut by that limit does "
        "not bootstrap (Pardo et al. 2018, 'Time Limits in Reinforcement Learning'): every "
        "value is then finite, gamma = 1 included (docs/model/agents.md 2.9).",
    )
    batch_size: int = _f(64, "Minibatch size of one update.", min=1, max=1_000_000)
    memory_size: int = _f(
        10000,
        "Replay capacity in transitions (authors' code: 10,000).",
        min=1,
        max=MAX_MEMORY_SIZE,
    )
    learning_starts: int = _f(
        10000,
        "Transitions stored before updates begin (paper: training starts when the memory is "
        "full, so the default equals memory_size). Must not exceed memory_size.",
        min=0,
        max=MAX_MEMORY_SIZE,
    )
    updates_per_step: int = _f(
        1,
        "Gradient updates per call of DDPG.train_step (one per env step by default).",
        min=0,
        max=1000,
    )
    reward_scale: float = _f(
        1.0, "Factor applied to rewards when they are stored in the replay memory.", gt=0.0
    )
    grad_clip: float = _f(
        0.0,
        "Maximum global gradient norm of each network per update; 0 turns clipping off.",
        min=0.0,
    )
    noise: Literal["ou", "gaussian_angle"] = _f(
        "ou",
        "Exploration noise. 'ou' (paper): an Ornstein-Uhlenbeck process per slot, added to the "
        "angle action a (then clipped to [-1, 1]) or, for action 'direction', pi times its value "
        "used as a rotation angle. 'gaussian_angle': independent normal rotations of the force "
        "direction with standard deviation angle_sigma.",
    )
    ou_theta: float = _f(0.15, "OU mean-reversion rate theta (paper: 0.15).", gt=0.0)
    ou_sigma: float = _f(0.2, "OU diffusion sigma (paper's delta: 0.2).", min=0.0)
    ou_dt: float = _f(
        1.0,
        "OU time step: x += theta (0 - x) dt + sigma sqrt(dt) N(0, 1) per decision. The "
        "stationary std stays sigma / sqrt(2 theta); a smaller dt only lengthens the correlation "
        "(1 / (theta dt) decisions). Must keep theta dt <= 1.",
        gt=0.0,
    )
    angle_sigma: float = _f(
        0.5,
        "Standard deviation in radians of the rotation drawn by noise 'gaussian_angle' "
        "(the trials of docs/model/measured.md 2.16 decayed it 0.5 -> 0.05).",
        min=0.0,
    )
    sigma_final: float = _f(
        0.01,
        "Noise sigma (ou_sigma or angle_sigma, whichever noise is active) reached at the end of "
        "the linear decay (authors' code: OU 0.2 -> 0.01). Unused when sigma_decay_steps = 0.",
        min=0.0,
    )
    sigma_decay_steps: int = _f(
        0,
        "Env steps over which the noise sigma decays linearly to sigma_final; 0 = no decay "
        "(the paper states none).",
        min=0,
        max=MAX_ENV_STEPS,
    )
    torch_threads: int = _f(
        1,
        "torch.set_num_threads value applied when an agent is built (small MLPs run fastest on "
        "one thread); backend 'numba' sets the threads of SciPy's OpenBLAS to it as well. 0 "
        "leaves both settings alone.",
        min=0,
        max=MAX_THREADS,
    )
    backend: Literal["torch", "numba"] = _f(
        "torch",
        "Implementation of the update and of acting. 'torch': the reference (autograd and "
        "torch's fused Adam). 'numba': the same arithmetic compiled into one call per update on "
        "float32 buffers (crestrl.agents.backends.numba_backend), equal to torch up to float32 "
        "rounding and several times faster at small batches; checkpoints of either load into "
        "the other.",
    )

    def __post_init__(self) -> None:
        # Learners are also built directly (not through the loader): the same per-field checks
        # as the loader's, then the checks that involve several fields.
        _check_fields(self)
        if any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in self.hidden):
            raise ConfigError(f"hidden = {shown(list(self.hidden))} must list positive integers")
        check_network_shape(MAX_OBS_DIM, self.hidden)
        if self.learning_starts > self.memory_size:
            raise ConfigError(
                f"learning_starts = {self.learning_starts} exceeds memory_size = "
                f"{self.memory_size}; updates would never begin"
            )
        if self.batch_size > self.memory_size:
            raise ConfigError(
                f"batch_size = {self.batch_size} exceeds memory_size = {self.memory_size}"
            )
        if self.ou_theta * self.ou_dt > 1.0:
            raise ConfigError(
                f"ou_theta * ou_dt = {self.ou_theta * self.ou_dt:g} must be <= 1 (the Euler OU "
                "step overshoots the mean otherwise)"
            )

    @property
    def sigma(self) -> float:
        """Initial noise sigma of the active noise (ou_sigma or angle_sigma)."""
        return self.ou_sigma if self.noise == "ou" else self.angle_sigma


@dataclass(frozen=True)
class TrainConfig:
    """How training gathers data and when it stops (the learner itself: [leader_agent])."""

    n_worlds: int = _f(
        1,
        "Worlds stepped together to collect transitions (paper: 1; docs/model/measured.md 2.16: 32 "
        "worlds through the compiled simulator gave far more data per minute).",
        min=1,
        max=4096,
    )
    action_repeat: int = _f(
        1,
        "Env steps each training decision is held for; its reward is the discounted sum over "
        "those steps and it bootstraps with gamma^k (docs/model/measured.md 2.16: the decisive "
        "change). Evaluation always decides every step.",
        min=1,
        max=1000,
    )
    episode_max_steps: int = _f(
        0,
        "Cap on training episodes, which are then truncated and bootstrapped (0 = "
        "episode.max_steps, as in the paper). Evaluation uses episode.max_steps.",
        min=0,
        max=MAX_EPISODE_STEPS,
    )
    total_env_steps: int = _f(
        1_000_000,
        "Training budget in env steps, summed over worlds (one world-step each).",
        min=1,
        max=MAX_ENV_STEPS,
    )
    max_episodes: int = _f(
        0,
        "Also stop after this many finished training episodes (0 = no cap).",
        min=0,
        max=MAX_ENV_STEPS,
    )
    max_minutes: float = _f(
        0.0, "Also stop after this much wall time (0 = no limit; not reproducible).", min=0.0
    )
    finetune_fraction: float = _f(
        0.0,
        "Final fraction of total_env_steps trained with learning rates times "
        "finetune_lr_factor (the trials of docs/model/measured.md 2.16 cut them 5x).",
        min=0.0,
        max=1.0,
    )
    finetune_lr_factor: float = _f(0.2, "Learning-rate factor of the fine-tuning phase.", gt=0.0)
    paper_fields_fraction: float = _f(
        0.0,
        "Multi-fidelity training: the final fraction of total_env_steps trained on the paper's "
        "C3a fields when c3a.scheme is a cheap one (the fields are carried over); 0 trains on "
        "c3a.scheme throughout. Evaluation always uses the paper's fields "
        "(docs/model/cheap-fields.md 2.18).",
        min=0.0,
        max=1.0,
    )
    checkpoint_every: int = _f(
        500, "Write a checkpoint every this many finished episodes.", min=1, max=MAX_ENV_STEPS
    )
    log_every: int = _f(
        20_000,
        "Write scalar logs (CSV, TensorBoard) every this many env steps.",
        min=1,
        max=MAX_ENV_STEPS,
    )
    eval_every: int = _f(
        0,
        "Run a quick evaluation (direction error, arrival on eval_episodes starts) every this "
        "many env steps (0 = only at the end).",
        min=0,
        max=MAX_ENV_STEPS,
    )
    eval_episodes: int = _f(500, "Episodes of each quick evaluation.", min=1, max=MAX_EPISODES)
    init_from: str = _f(
        "", "A previous run directory whose final networks initialise this run (paper 3.2)."
    )
    continue_from: str = _f(
        "",
        "A previous run of the same learners that this run continues: each learning type "
        "takes its whole learner from there (networks, targets, optimisers, noise, counters; "
        "not the replay memory, refilled here), after init_from. How the budget study trains "
        "2x from 1x, 4x from 2x and so on.",
    )
    learn: tuple[Literal["leader", "follower"], ...] = _flist(
        (),
        "Cell types that learn (empty = every type present). The others act without noise "
        "and store nothing: with the networks of init_from when it holds that type, else by "
        "the agent-based rule; this is how 3.3 trains leaders and followers separately.",
    )
    sim_threads: int = _f(
        0,
        "numba threads of the simulator in training and evaluation. 0 = automatic: every "
        "numba thread (all cores, or NUMBA_NUM_THREADS) when the scenario diffuses C3a, else "
        "one (a C3a-free step is too little work to share); always one under numba's spinning "
        "'omp' threading layer. Torch keeps its own setting (*_agent.torch_threads).",
        min=0,
        max=MAX_THREADS,
    )
    use_target_actor: bool = _f(
        False,
        "Evaluate and export the target actor (a Polyak average of the actor) instead of the "
        "online one: it does not swing between updates.",
    )


@dataclass(frozen=True)
class EnvConfig:
    """The ``[env]`` table: observations, actions and rewards of the RL environments."""

    observation: tuple[Literal["position", "sdf1", "c3a"], ...] = _flist(
        (),
        "Observed features, in this order (docs/model/physics.md 2.6): 'position' (x, y rescaled "
        "to (-0.5, 0.5)), 'sdf1' and 'c3a' (unit gradient directions). Empty = per cell type: "
        "position, then sdf1 unless w_local = 1, then c3a when w_local > 0 (what the reward "
        "needs).",
    )
    action: Literal["angle", "direction"] = _f(
        "angle",
        "Action of the Gymnasium and PettingZoo envs, for learners outside crestrl. 'angle': "
        "one value a in [-1, 1] mapped to psi = pi (a + 1) (paper); 'direction': a 2-D vector "
        "whose direction is the force direction (no wrap, no saturation). crestrl train does "
        "not read it: each learner's [*_agent].action sets its actor's output, and the trainer "
        "hands the worlds the unit directions that output maps to (docs/model/agents.md 2.9).",
    )
    step_reward: float = _f(-0.1, "R_step for every step that does not arrive (paper: -0.1).")
    arrival_reward: float = _f(0.0, "R_step on the step a cell arrives (paper: 0).")
    action_repeat: int = _f(
        1,
        "World steps each env step holds its action for, rewards summed (paper: 1). For "
        "learners brought from outside; the trainer's own hold is train.action_repeat.",
        min=1,
        max=1000,
    )


@dataclass(frozen=True)
class NumericsConfig:
    """The ``[numerics]`` table: which code paths the numerical libraries take."""

    portable: bool = _f(
        False,
        "Portable numerics: every library held to code paths all x86-64 CPUs have, and the "
        "field kernels compiled without FMA contraction, so that a seed gives the same bits on "
        "any of them (crestrl.numerics; docs/model/seeds.md 3.1). The crestrl commands restart "
        "themselves in this mode; false: each library takes the fastest path of this CPU.",
    )


@dataclass(frozen=True)
class Config:
    """The whole scenario. Sections mirror the TOML tables."""

    seed: int = _f(
        0, "Root seed; every generator of a run is spawned from it.", min=0, max=MAX_SEED
    )
    scenario: ScenarioInfo = field(default_factory=ScenarioInfo)
    box: BoxConfig = field(default_factory=BoxConfig)
    cells: CellsConfig = field(default_factory=CellsConfig)
    leaders: CellTypeConfig = field(default_factory=lambda: CellTypeConfig(count=1))
    followers: FollowerTypeConfig = field(default_factory=lambda: FollowerTypeConfig(w_local=1.0))
    start: StartConfig = field(default_factory=StartConfig)
    placodes: PlacodeConfig = field(default_factory=PlacodeConfig)
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    sdf1: Sdf1Config = field(default_factory=Sdf1Config)
    c3a: C3aConfig = field(default_factory=C3aConfig)
    arrival: ArrivalConfig = field(default_factory=ArrivalConfig)
    episode: EpisodeConfig = field(default_factory=EpisodeConfig)
    env: EnvConfig = field(default_factory=EnvConfig)
    leader_agent: DDPGConfig = field(default_factory=DDPGConfig)
    follower_agent: DDPGConfig = field(default_factory=lambda: DDPGConfig(gamma=0.0))
    train: TrainConfig = field(default_factory=TrainConfig)
    numerics: NumericsConfig = field(default_factory=NumericsConfig)

    def __post_init__(self) -> None:
        # followers.per_leader derives the count here, whatever built the config.
        f = self.followers
        if f.per_leader > 0:
            count = math.floor(f.per_leader * self.leaders.count + 0.5)  # half up
            if count != f.count:
                object.__setattr__(self, "followers", dataclasses.replace(f, count=count))

    @property
    def n_cells(self) -> int:
        """Number of NC cells, leaders plus followers."""
        return self.leaders.count + self.followers.count

    @property
    def c3a_substeps(self) -> int:
        """FTCS substeps of C3a per particle step (physics.dt / c3a.dt)."""
        return round(self.physics.dt / self.c3a.dt)

    @property
    def sdf1_substeps(self) -> int:
        """FTCS steps of the Sdf1 warm-up (sdf1.warmup_time / sdf1.dt)."""
        return round(self.sdf1.warmup_time / self.sdf1.dt)

    def placode_positions(self) -> tuple[tuple[float, float], ...]:
        """Centres of the placode cells, (P, 2)."""
        p = self.placodes
        if p.layout == "top_row":
            size, d = self.box.size, p.diameter
            spacing = size / p.count
            y = size - d / 2
            return tuple(((i + 0.5) * spacing, y) for i in range(p.count))
        return tuple((float(x), float(y)) for x, y in p.positions)

    def to_dict(self) -> dict[str, Any]:
        """The config as nested plain dicts (sections as tables)."""
        return dataclasses.asdict(self)

    def to_toml(self) -> str:
        """The config as TOML text (what ``config.toml`` of a run holds)."""
        return tomli_w.dumps(_tomlable(self.to_dict()))

    def replace(self, **sections: Any) -> Config:
        """A copy with whole sections (or ``seed``) replaced; not validated again."""
        return dataclasses.replace(self, **sections)


# ----------------------------------------------------------------------------- loading


def bundled_scenarios() -> list[str]:
    """Names of the scenario files shipped in ``crestrl/configs``."""
    root = resources.files("crestrl") / "configs"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _read_source(source: str | Path) -> tuple[dict[str, Any], str]:
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        if path.is_dir():
            raise ConfigError(f"config file {str(source)!r} is a directory; give a .toml file")
        if not path.is_file():
            raise ConfigError(f"config file {str(source)!r} does not exist")
        try:
            # Refused before it is read or parsed: the size alone bounds what parsing costs.
            size = path.stat().st_size
            if size > MAX_CONFIG_BYTES:
                raise ConfigError(
                    f"config file {shown(str(source))} is {size / 2**20:.3g} MiB; at most "
                    f"{MAX_CONFIG_BYTES // 2**20} MiB (a scenario is a few KB)"
                )
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ConfigError(
                f"config file {str(source)!r} is not UTF-8 text (byte 0x{exc.object[exc.start]:02x}"
                f" at offset {exc.start}); TOML files must be UTF-8"
            ) from None
        except OSError as exc:
            raise ConfigError(
                f"config file {str(source)!r} cannot be read ({exc.strerror or exc})"
            ) from None
        label = str(path)
    else:
        name = str(source)
        if name not in bundled_scenarios():
            raise ConfigError(
                f"unknown scenario {name!r}: give a .toml path or one of "
                f"{', '.join(bundled_scenarios())}"
            )
        text = (resources.files("crestrl") / "configs" / f"{name}.toml").read_text("utf-8")
        label = name
    try:
        return tomllib.loads(text), label
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{label}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ConfigError(f"{label}: not valid TOML (arrays or tables nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"{label}: not valid TOML ({shown(str(exc), 120, bare=True)})") from None


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # bare words such as chain or zero_flux
    except RecursionError:
        raise ConfigError(f"--set value {shown(text)}: arrays nested too deeply") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError(f"--set value {shown(text)}: {shown(str(exc), 120, bare=True)}") from None


def apply_overrides(raw: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``section.key=value`` strings (value in TOML syntax, bare words allowed)."""
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in raw.items()}
    for item in overrides:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--set {shown(item)}: expected section.key=value")
        parts = key.split(".")
        if len(parts) == 1:
            out[parts[0]] = _parse_value(value.strip())
        elif len(parts) == 2:
            section = out.setdefault(parts[0], {})
            if not isinstance(section, dict):
                raise ConfigError(f"--set {shown(item)}: {shown(parts[0])} is not a section")
            section[parts[1]] = _parse_value(value.strip())
        else:
            raise ConfigError(f"--set {shown(item)}: expected section.key=value")
    return out


def load_config(source: str | Path, overrides: Sequence[str] = ()) -> Config:
    """Load a TOML path or a bundled scenario name, apply overrides, validate."""
    raw, label = _read_source(source)
    raw = apply_overrides(raw, overrides)
    return resolve_config(raw, label=label)


def resolve_config(raw: Mapping[str, Any], *, label: str = "config") -> Config:
    """Build and validate a :class:`Config` from a raw nested mapping."""
    try:
        cfg = _build(Config, raw, "")
        _validate(cfg)
    except ConfigError as exc:
        raise ConfigError(f"{label}: {exc}") from None
    return cfg


def _type_name(tp: Any) -> str:
    if tp is float:
        return "a number"
    if tp is int:
        return "an integer"
    if tp is bool:
        return "true or false"
    if tp is str:
        return "a string"
    return str(tp)


def _check_choice(tp: Any, value: Any, key: str) -> None:
    """Refuse a value outside a ``Literal[...]`` type's choices."""
    choices = typing.get_args(tp)
    if value not in choices:
        allowed = ", ".join(repr(c) for c in choices)
        raise ConfigError(f"{key} = {shown(value)} is not allowed; choose one of {allowed}")


def _convert(tp: Any, value: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if origin is Literal:
        _check_choice(tp, value, key)
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key} = {shown(value)} must be a list")
        if len(value) > MAX_LIST_LENGTH:  # before its entries are converted one by one
            raise ConfigError(
                f"{key} has {len(value)} entries; at most {MAX_LIST_LENGTH} (a config list)"
            )
        inner = args[0]
        return tuple(_convert(inner, v, f"{key}[{i}]") for i, v in enumerate(value))
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key} = {shown(value)} must be true or false")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key} = {shown(value)} must be an integer")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key} = {shown(value)} must be a number")
        if not math.isfinite(value):
            raise ConfigError(f"{key} = {shown(value)} must be a finite number")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key} = {shown(value)} must be a string")
        return value
    raise TypeError(f"unsupported config type {tp!r} for {key}")  # pragma: no cover


def _check_limits(meta: Mapping[str, Any], value: Any, key: str) -> None:
    if not isinstance(value, int | float) or isinstance(value, bool):
        return
    lo, hi = meta.get("min"), meta.get("max")
    gt, lt = meta.get("gt"), meta.get("lt")
    why = f" ({meta['why']})" if "why" in meta else ""
    if lo is not None and value < lo:
        raise ConfigError(f"{key} = {shown(value)} is out of range; it must be >= {lo}{why}")
    if hi is not None and value > hi:
        raise ConfigError(f"{key} = {shown(value)} is out of range; it must be <= {hi}{why}")
    if gt is not None and value <= gt:
        raise ConfigError(f"{key} = {shown(value)} is out of range; it must be > {gt}{why}")
    if lt is not None and value >= lt:
        raise ConfigError(f"{key} = {shown(value)} is out of range; it must be < {lt}{why}")


def _check_fields(obj: Any) -> None:
    """The loader's per-field checks (choices, numeric limits) on a built section."""
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if typing.get_origin(hints[f.name]) is Literal:
            _check_choice(hints[f.name], value, f.name)
        _check_limits(f.metadata, value, f.name)


def _build(cls: Any, raw: Any, prefix: str) -> Any:
    if not isinstance(raw, Mapping):
        raise ConfigError(f"{prefix.rstrip('.')} must be a table, got {shown(raw)}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(raw) - set(fields))
    if unknown:
        where = f"section [{prefix.rstrip('.')}]" if prefix else "the top level"
        raise ConfigError(
            f"unknown key {shown(prefix + str(unknown[0]), bare=True)} in {where}; allowed: "
            f"{', '.join(sorted(fields))}"
        )
    kwargs: dict[str, Any] = {}
    for name, value in raw.items():
        tp = hints[name]
        key = f"{prefix}{name}"
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            default = fields[name].default_factory()  # type: ignore[operator]
            merged = value
            if isinstance(value, Mapping):
                merged = {**dataclasses.asdict(default), **value}
            kwargs[name] = _build(tp, merged, f"{key}.")
        else:
            converted = _convert(tp, value, key)
            _check_limits(fields[name].metadata, converted, key)
            kwargs[name] = converted
    return cls(**kwargs)


def _validate(cfg: Config) -> None:
    size, d = cfg.box.size, cfg.cells.diameter
    _validate_open_choices(cfg)
    if cfg.n_cells < 1:
        raise ConfigError("leaders.count + followers.count must be at least 1")
    substeps = cfg.physics.dt / cfg.c3a.dt
    if substeps > MAX_C3A_SUBSTEPS:
        raise ConfigError(
            f"physics.dt / c3a.dt = {substeps:g} diffusion substeps per particle step; at most "
            f"{MAX_C3A_SUBSTEPS} (each is a pass over the grid)"
        )
    if abs(substeps - round(substeps)) > 1e-9 or round(substeps) < 1:
        raise ConfigError(
            f"physics.dt / c3a.dt = {substeps:g} must be a whole number of diffusion substeps"
        )
    ratio = cfg.box.size / cfg.grid.spacing
    if not ratio <= MAX_GRID_INTERVALS:  # also inf, e.g. box.size = 1e308
        raise ConfigError(
            f"box.size / grid.spacing = {ratio:g} grid intervals per side; at most "
            f"{MAX_GRID_INTERVALS} (the fields hold (size / spacing + 1)^2 nodes)"
        )
    if abs(ratio - round(ratio)) > 1e-9:
        raise ConfigError(
            f"box.size / grid.spacing = {ratio:g} must be a whole number of grid intervals"
        )
    check_stability(
        cfg.sdf1.diffusivity, cfg.sdf1.dt, cfg.grid.spacing, cfg.sdf1.decay, name="sdf1"
    )
    longest = MAX_WARMUP_DIFFUSION_TIMES * cfg.box.size**2 / cfg.sdf1.diffusivity
    if cfg.sdf1.warmup_time > longest:
        raise ConfigError(
            f"sdf1.warmup_time = {cfg.sdf1.warmup_time:g} is out of range; it must be <= "
            f"{longest:g} ({MAX_WARMUP_DIFFUSION_TIMES:g} box.size^2 / sdf1.diffusivity): the "
            "field is at its steady state by then, a longer warm-up only costs time"
        )
    if cfg.sdf1.warmup_time / cfg.sdf1.dt > MAX_SDF1_SUBSTEPS:
        raise ConfigError(
            f"sdf1.warmup_time / sdf1.dt = {cfg.sdf1.warmup_time / cfg.sdf1.dt:g} warm-up steps; "
            f"at most {MAX_SDF1_SUBSTEPS:g} (each is a pass over the grid)"
        )
    if cfg.c3a.leader_sources == "leaders" and cfg.c3a.sensing == "ring":
        raise ConfigError(
            "c3a.leader_sources = 'leaders' needs c3a.sensing = 'others' (the ring reads the "
            "shared field of every cell)"
        )
    if cfg.c3a.enabled:
        check_stability(
            cfg.c3a.diffusivity, cfg.c3a.dt, cfg.grid.spacing, cfg.c3a.decay, name="c3a"
        )
        if cfg.c3a.scheme != "paper":
            _validate_cheap_c3a(cfg)
    for kind in ("leaders", "followers"):
        t: CellTypeConfig = getattr(cfg, kind)
        if t.count and t.w_local > 0 and not cfg.c3a.enabled:
            raise ConfigError(
                f"{kind}.w_local = {t.w_local} needs c3a.enabled = true (C3a is what the local "
                "cue reads); set it to 0 or enable C3a"
            )
    placodes = cfg.placode_positions()
    if not placodes:
        raise ConfigError("placodes.positions must list at least one placode")
    for i, centre in enumerate(placodes):
        _check_point(centre, f"placodes.positions[{i}]", size, cfg.placodes.diameter)
    for key in ("region", "leader_region", "follower_region"):
        region = getattr(cfg.start, key)
        if key != "region" and not region:
            continue
        if len(region) != 4 or not (region[0] < region[1] and region[2] < region[3]):
            raise ConfigError(
                f"start.{key} = {list(region)} must be [xmin, xmax, ymin, ymax] with "
                "xmin < xmax and ymin < ymax"
            )
        if cfg.start.layout == "region" and (
            region[0] < 0 or region[2] < 0 or region[1] > size or region[3] > size
        ):
            raise ConfigError(f"start.{key} = {list(region)} must lie inside the box [0, {size}]")
    if cfg.start.layout == "explicit":
        pos: Sequence[Sequence[float]] = cfg.start.positions
        if len(pos) != cfg.n_cells:
            raise ConfigError(
                f"start.positions has {len(pos)} entries; layout 'explicit' needs one [x, y] per "
                f"NC cell ({cfg.n_cells})"
            )
        for i, p in enumerate(pos):
            _check_point(p, f"start.positions[{i}]", size, d)
        contact = (d + cfg.placodes.diameter) / 2
        for i, p in enumerate(pos):
            for j in range(i):
                gap = math.dist(p, pos[j])
                if gap < d:
                    raise ConfigError(
                        f"start.positions[{j}] and [{i}] overlap (centre distance {gap:.3g} < "
                        f"diameter {d})"
                    )
            for k, q in enumerate(placodes):
                if math.dist(p, q) <= contact:
                    raise ConfigError(
                        f"start.positions[{i}] = {list(p)} touches placode {k} (distance "
                        f"{math.dist(p, q):.3g} <= {contact})"
                    )


def _validate_open_choices(cfg: Config) -> None:
    """The keys that derive other values (docs/model/open-choices.md 2.19): refuse what they would
    make."""
    f, most = cfg.followers, _field_meta(CellTypeConfig, "count")["max"]
    if f.per_leader > 0 and f.count > most:
        raise ConfigError(
            f"followers.per_leader = {f.per_leader:g} is out of range: it makes "
            f"followers.count = {f.count} for {cfg.leaders.count} leaders; at most {most}"
        )
    st = cfg.start
    if st.region_height > 0 and st.layout != "region":
        raise ConfigError(
            f"start.region_height = {st.region_height:g} acts only with start.layout = "
            f"'region', and this config's layout is {st.layout!r}: leave it 0 or set "
            "start.layout = 'region'"
        )
    if st.region_height > 0 and len(st.region) == 4 and st.region[3] > cfg.box.size:
        raise ConfigError(
            f"start.region_height = {st.region_height:g} is out of range; it must be <= "
            f"{cfg.box.size - st.region[2]:g} (box.size - ymin of start.region)"
        )


def _field_meta(cls: type, name: str) -> Mapping[str, Any]:
    return next(f.metadata for f in dataclasses.fields(cls) if f.name == name)


# ----------------------------------------------------------------------------- memory

#: Bytes held per finished episode of a simulation, and per NC cell of it: the Python objects
#: of the results, of the summary and of the CSV rows, all in memory before they are written.
_EPISODE_BYTES, _EPISODE_CELL_BYTES = 400, 150
#: Bytes of one saved trajectory frame per particle (positions, velocities, state, copies).
_FRAME_PARTICLE_BYTES = 80
#: Copies of every network parameter a DDPG learner holds: actor and critic, their targets,
#: gradients and Adam's two moments, and the numba backend's float32 mirrors.
_PARAMETER_COPIES = 12


def _mlp_parameters(sizes: Sequence[int]) -> int:
    return sum((a + 1) * b for a, b in itertools.pairwise(sizes))


def estimate_memory(
    cfg: Config,
    *,
    worlds: int = 1,
    episodes: int = 0,
    saved_trajectories: int = 0,
    training: bool = False,
) -> dict[str, int]:
    """Bytes a run of ``cfg`` will allocate, by part: an upper estimate made from the config
    alone, before any work, so that a run that cannot fit is refused at once.

    ``worlds``: boxes stepped together; ``episodes``: finished episodes kept in memory (a
    simulation or evaluation); ``saved_trajectories``: episodes whose frames are kept;
    ``training``: add the replay memories and networks of the DDPG learners.
    """
    nodes = (round(cfg.box.size / cfg.grid.spacing) + 1) ** 2
    nc, m = cfg.n_cells, cfg.n_cells + len(cfg.placode_positions())
    # Sdf1: the field, its work buffer and the source table; C3a: the shared field, one per
    # sensing cell for sensing 'others', the leader-made one and the work buffers.
    per_world = 0
    if cfg.c3a.enabled:
        own = nc if cfg.c3a.sensing == "others" else 0
        per_world = (2 + own) * nodes * 8
    parts = {
        "fields": 3 * nodes * 8 + (worlds + 1) * per_world,
        "episodes": episodes * (_EPISODE_BYTES + _EPISODE_CELL_BYTES * nc),
        "trajectories": saved_trajectories
        * (cfg.episode.max_steps + 1)
        * m
        * _FRAME_PARTICLE_BYTES,
    }
    if training:
        obs, act = 6, 2  # at most: position, sdf1 and c3a directions; a direction action
        replay = params = 0
        kinds = [("leaders", cfg.leader_agent), ("followers", cfg.follower_agent)]
        for kind, agent in kinds:
            if getattr(cfg, kind).count == 0:
                continue
            replay += agent.memory_size * (2 * obs + act + 2) * 4
            hidden = list(agent.hidden)
            n = _mlp_parameters([obs, *hidden, act]) + _mlp_parameters([obs + act, *hidden, 1])
            # Activations of one minibatch (forward and backward) beside the parameter copies.
            params += n * _PARAMETER_COPIES * 4 + agent.batch_size * sum(hidden) * 4 * 8
        parts["replay memory"] = replay
        parts["networks"] = params
    return parts


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None


def check_network_shape(obs_dim: int, hidden: Sequence[int]) -> None:
    """Refuse, before anything is built, networks beyond the limits: an observation wider
    than :data:`MAX_OBS_DIM`, more than :data:`MAX_HIDDEN_LAYERS` hidden layers, one wider
    than :data:`MAX_HIDDEN_WIDTH` or more than :data:`MAX_NETWORK_PARAMETERS` parameters."""
    if isinstance(obs_dim, bool) or not isinstance(obs_dim, int):
        raise ConfigError(f"obs_dim = {shown(obs_dim)} must be an integer")
    if not 1 <= obs_dim <= MAX_OBS_DIM:
        raise ConfigError(f"obs_dim = {obs_dim} is out of range; it must be in 1..{MAX_OBS_DIM}")
    if len(hidden) > MAX_HIDDEN_LAYERS:
        raise ConfigError(
            f"hidden has {len(hidden)} layers; at most {MAX_HIDDEN_LAYERS} (limits before work)"
        )
    widest = max(hidden, default=0)
    if widest > MAX_HIDDEN_WIDTH:
        raise ConfigError(
            f"hidden = {shown(list(hidden))} has a layer of {widest} units; at most "
            f"{MAX_HIDDEN_WIDTH}"
        )
    n = _mlp_parameters([obs_dim + MAX_ACT_DIM, *hidden, MAX_ACT_DIM])
    if n > MAX_NETWORK_PARAMETERS:
        raise ConfigError(
            f"hidden = {shown(list(hidden))} makes networks of {n} parameters; at most "
            f"{MAX_NETWORK_PARAMETERS}"
        )


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_memory(cfg: Config, what: str, **sizes: Any) -> None:
    """Refuse, with one line naming the estimate and the memory available, a run whose
    :func:`estimate_memory` (``sizes`` are its keywords) exceeds the memory available."""
    check_bytes(what, estimate_memory(cfg, **sizes))


def check_bytes(what: str, parts: Mapping[str, int]) -> None:
    """Refuse, in one line, work whose memory estimate (bytes by part) exceeds what is free."""
    total = sum(parts.values())
    free = available_memory()
    if free is None or total <= free:
        return
    largest = max(parts, key=lambda k: parts[k])
    raise ConfigError(
        f"{what} needs about {_gib(total)} of memory ({largest}: {_gib(parts[largest])}), more "
        f"than the {_gib(free)} available; make the run smaller"
    )


def _validate_cheap_c3a(cfg: Config) -> None:
    """The cheap C3a schemes (c3a.scheme 'coarse' or 'window'): what they need, and stability."""
    c = cfg.c3a
    key = f"c3a.scheme = {c.scheme!r}"
    if c.sensing != "others" or c.follower_sources != "all":
        raise ConfigError(
            f"{key} needs c3a.sensing = 'others' and c3a.follower_sources = 'all' (it "
            "approximates the per-cell fields; the ring and the leader-made field read the "
            "shared field of the paper's grid)"
        )
    ratio = cfg.box.size / c.coarse_spacing
    if abs(ratio - round(ratio)) > 1e-9 or c.coarse_spacing < cfg.grid.spacing:
        raise ConfigError(
            f"c3a.coarse_spacing = {c.coarse_spacing:g} must divide box.size = {cfg.box.size:g} "
            f"into whole intervals and be at least grid.spacing = {cfg.grid.spacing:g}"
        )
    steps = [("coarse_substeps", c.coarse_spacing)]
    if c.scheme == "window":
        steps.append(("window_substeps", cfg.grid.spacing))
        n = round(cfg.box.size / cfg.grid.spacing) + 1
        if 2 * c.window_half_width + 1 > n:
            raise ConfigError(
                f"c3a.window_half_width = {c.window_half_width} makes a window wider than the "
                f"grid ({n} nodes a side); at most {(n - 1) // 2}"
            )
    for name, spacing in steps:
        substeps = getattr(c, name)
        dt = cfg.physics.dt / substeps
        if stability_number(c.diffusivity, dt, spacing, c.decay) > 1.0 + 1e-12:
            least = math.ceil(cfg.physics.dt * (4.0 * c.diffusivity / spacing**2 + c.decay) - 1e-9)
            raise ConfigError(
                f"c3a.{name} = {substeps} is unstable: 4 D dt / dx^2 + decay dt = "
                f"{stability_number(c.diffusivity, dt, spacing, c.decay):.4g} > 1 with dt = "
                f"physics.dt / {substeps} and dx = {spacing:g}; use at least {least}"
            )


def with_paper_fields(cfg: Config) -> Config:
    """``cfg`` with the paper's C3a fields (c3a.scheme = 'paper'): what every evaluation runs."""
    if cfg.c3a.scheme == "paper":
        return cfg
    return cfg.replace(c3a=dataclasses.replace(cfg.c3a, scheme="paper"))


def _check_point(p: Sequence[float], key: str, size: float, diameter: float) -> None:
    if len(p) != 2:
        raise ConfigError(f"{key} = {list(p)} must be [x, y]")
    r = diameter / 2
    if not all(r <= c <= size - r for c in p):
        raise ConfigError(
            f"{key} = {list(p)} must keep the whole cell inside the box: each coordinate in "
            f"[{r}, {size - r}]"
        )


def _tomlable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _tomlable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_tomlable(v) for v in obj]
    return obj


def field_docs(cls: type = Config) -> dict[str, str]:
    """``section.key -> docstring`` for every documented field (used by the docs and --help)."""
    out: dict[str, str] = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp) and isinstance(tp, type):
            for k, v in field_docs(tp).items():
                out[f"{f.name}.{k}"] = v
        elif "doc" in f.metadata:
            out[f.name] = f.metadata["doc"]
    return out
