"""physics.rest_without_cue: a cell that senses none of the gradients it weighs does not push."""

import numpy as np

from crestrl.config import load_config
from crestrl.policies import GradientPolicy
from crestrl.world import World

# One leader and one follower far apart and far from the walls: before any C3a has spread, the
# follower (w_l = 1, C3a only) has no cue at all; the leader (w_l = 0.3) always has Sdf1.
SETS = [
    "leaders.count=1",
    "followers.count=1",
    "start.layout=explicit",
    "start.positions=[[3.0, 5.0], [7.0, 5.0]]",
]


def _one_step(rest: bool) -> tuple[np.ndarray, np.ndarray]:
    cfg = load_config("leaders_followers", [*SETS, f"physics.rest_without_cue={str(rest).lower()}"])
    w = World(cfg)
    s = w.reset()
    assert s.c3a_norm[0, 1] == 0.0 and s.sdf1_norm[0, 0] > 0.0
    w.step(np.array([[[1.0, 0.0], [1.0, 0.0]]]), s)
    return w.velocities[0, 0].copy(), w.velocities[0, 1].copy()


def test_a_follower_without_cue_rests_and_a_leader_with_sdf1_moves():
    leader, follower = _one_step(rest=True)
    assert leader[0] > 0.0
    np.testing.assert_array_equal(follower, 0.0)


def test_without_the_option_every_cell_pushes_the_way_it_was_told():
    leader, follower = _one_step(rest=False)
    assert follower[0] > 0.0
    np.testing.assert_allclose(follower, leader)


def test_the_agent_based_rule_moves_the_same_with_and_without_the_option():
    """The rule gives a cell without a cue no direction, so the option changes nothing for it."""
    out = []
    for rest in (True, False):
        flag = f"physics.rest_without_cue={str(rest).lower()}"
        cfg = load_config("leaders_followers", ["leaders.count=2", "followers.count=6", flag])
        w = World(cfg)
        s = w.reset([np.random.default_rng(3)])
        rule = GradientPolicy(w.w_local)
        for _ in range(40):
            w.step(rule.act(s), s)
            s = w.sense()
        out.append(w.positions.copy())
    np.testing.assert_array_equal(out[0], out[1])
