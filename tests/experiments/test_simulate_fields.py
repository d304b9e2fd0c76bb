"""simulate stores Sdf1 once and, on request, the C3a field of the recorded world."""

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.errors import CrestrlError
from crestrl.experiments import simulate
from crestrl.policies import GradientPolicy
from crestrl.seeding import episode_generators
from crestrl.world import World, sdf1_field


def _policy(w: World) -> GradientPolicy:
    return GradientPolicy(w.w_local)


def test_c3a_frames_are_the_world_field_subsampled():
    cfg = load_config("leaders_coa", ["episode.max_steps=23", "leaders.count=3"])
    res = simulate(cfg, _policy, 2, 0, save_trajectories=2, c3a_every=5, batch=2)
    traj = res.episodes[1].trajectory
    assert traj is not None and traj.c3a is not None and traj.c3a_frames is not None
    assert traj.n_frames == 24
    # frames 0, 5, .., 20 and the last one
    assert traj.c3a_frames.tolist() == [0, 5, 10, 15, 20, 23]
    assert traj.c3a.shape == (6, 51, 51) and traj.c3a.dtype == np.float32
    assert traj.field_spacing == pytest.approx(0.2)
    np.testing.assert_array_equal(traj.c3a[0], 0.0)  # nothing secreted before the first step
    # the same episode alone, stopped at step 10, gives the stored frame 10
    world = World(cfg)
    start_rng, policy_rng = episode_generators(0, 1)
    policy = _policy(world)
    policy.reset(0, policy_rng)
    sensing = world.reset([start_rng])
    for _ in range(10):
        world.step(policy.act(sensing), sensing)
        sensing = world.sense()
    assert world.c3a is not None
    np.testing.assert_array_equal(traj.c3a[2], world.c3a[0, ::2, ::2].astype(np.float32))
    np.testing.assert_array_equal(traj.sdf1, sdf1_field(cfg)[::2, ::2].astype(np.float32))


def test_sdf1_only_by_default_and_c3a_needs_the_field():
    cfg = load_config("leaders_cil", ["episode.max_steps=5", "leaders.count=2"])
    traj = simulate(cfg, _policy, 1, 0, save_trajectories=1, field_stride=1).episodes[0].trajectory
    assert traj is not None and traj.c3a is None and traj.sdf1 is not None
    assert traj.sdf1.shape == (101, 101) and traj.field_spacing == pytest.approx(0.1)
    with pytest.raises(CrestrlError, match=r"c3a\.enabled"):
        simulate(cfg, _policy, 1, 0, save_trajectories=1, c3a_every=2)
