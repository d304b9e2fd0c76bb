"""One root seed, spread into independent per-episode, per-component generators.

Episode ``k`` of a run with root seed ``s`` always gets the same generators, whatever ran
before it or in parallel with it, so a start configuration can be replayed by index (the
learned policy and the agent-based model are compared on the same starts this way).
"""

from __future__ import annotations

import numpy as np

# Component keys: fixed small integers so that adding a component never shifts the others.
START, POLICY, NOISE, TRAIN, TRAIN_SEEDS = 0, 1, 2, 3, 4


def generator(seed: int, *key: int) -> np.random.Generator:
    """A generator for ``(seed, key...)``, e.g. ``generator(seed, START, episode)``."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=tuple(key)))


def episode_generators(seed: int, episode: int) -> tuple[np.random.Generator, np.random.Generator]:
    """(start, policy) generators of one evaluation episode."""
    return generator(seed, START, episode), generator(seed, POLICY, episode)


def derived_seed(seed: int, *key: int) -> int:
    """The integer seed of a training component ``(TRAIN, *key)`` of root ``seed``, e.g. a
    learner's (one key per cell type) or a rollout worker's."""
    seq = np.random.SeedSequence(seed, spawn_key=(TRAIN, *key))
    return int(seq.generate_state(1, np.uint64)[0] % (2**62))


def training_seeds(seed: int, count: int) -> list[int]:
    """``count`` independent training seeds from one root seed (``crestrl reproduce
    --train-seeds``): seed i is drawn from ``SeedSequence(seed, spawn_key=(TRAIN_SEEDS, i))``,
    so adding seeds never changes the first ones."""
    out = []
    for i in range(count):
        seq = np.random.SeedSequence(seed, spawn_key=(TRAIN_SEEDS, i))
        out.append(int(seq.generate_state(1, np.uint32)[0] % (2**31)))
    return out
