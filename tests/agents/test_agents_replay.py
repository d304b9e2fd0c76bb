"""Replay buffer: ring wraparound, batch adds, sampling and exact state round trip."""

import numpy as np
import pytest
import torch

from crestrl.agents.replay import ReplayBuffer


def _transitions(start, n, obs_dim=3, act_dim=2):
    k = np.arange(start, start + n, dtype=np.float32)
    obs = np.repeat(k[:, None], obs_dim, axis=1)
    return obs, np.repeat(k[:, None], act_dim, axis=1), k, obs + 0.5, np.full(n, 0.9)


def test_ring_wraparound_keeps_the_newest():
    buf = ReplayBuffer(5, 3, 2, np.random.default_rng(0))
    buf.add(*_transitions(0, 3))
    assert len(buf) == 3 and buf.pointer == 3
    buf.add(*_transitions(3, 4))  # 7 in total: 0 and 1 are overwritten
    assert len(buf) == 5 and buf.pointer == 2
    assert sorted(buf.reward.tolist()) == [2.0, 3.0, 4.0, 5.0, 6.0]
    np.testing.assert_array_equal(buf.reward, [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(buf.next_obs[:, 0], [5.5, 6.5, 2.5, 3.5, 4.5])


def test_batch_larger_than_capacity_is_as_if_added_one_by_one():
    a = ReplayBuffer(4, 3, 2, np.random.default_rng(0))
    b = ReplayBuffer(4, 3, 2, np.random.default_rng(0))
    a.add(*_transitions(0, 1))
    b.add(*_transitions(0, 1))
    a.add(*_transitions(1, 9))
    for i in range(1, 10):
        b.add(*_transitions(i, 1))
    np.testing.assert_array_equal(a.reward, b.reward)
    assert a.pointer == b.pointer == 2


def test_single_transition_without_batch_axis():
    buf = ReplayBuffer(4, 3, 2, np.random.default_rng(0))
    buf.add(np.ones(3), np.ones(2), 1.0, np.ones(3), 0.0)
    assert len(buf) == 1 and buf.reward[0] == 1.0


def test_sample_types_shapes_and_values():
    buf = ReplayBuffer(10, 3, 2, np.random.default_rng(0))
    buf.add(*_transitions(0, 6))
    s = buf.sample(32)
    assert s.obs.shape == (32, 3) and s.act.shape == (32, 2) and s.reward.shape == (32,)
    assert s.obs.dtype == torch.float32 and s.discount.dtype == torch.float32
    assert s.reward.max().item() <= 5.0  # only stored rows are drawn, never the zero padding
    torch.testing.assert_close(s.next_obs[:, 0], s.reward + 0.5)
    torch.testing.assert_close(s.discount, torch.full((32,), 0.9))


def test_empty_sample_raises():
    with pytest.raises(ValueError):
        ReplayBuffer(4, 3, 2, np.random.default_rng(0)).sample(1)


def test_state_dict_round_trip_gives_the_same_next_samples():
    buf = ReplayBuffer(8, 3, 2, np.random.default_rng(0))
    buf.add(*_transitions(0, 11))
    buf.sample(4)
    state = buf.state_dict()
    expected = [buf.sample(5) for _ in range(3)]
    other = ReplayBuffer(8, 3, 2, np.random.default_rng(12345))
    other.load_state_dict(state)
    assert (other.pointer, len(other)) == (buf.pointer, len(buf)) == (3, 8)
    for want in expected:
        got = other.sample(5)
        for g, w in zip(got, want, strict=True):
            assert torch.equal(g, w)
    # The restored buffer continues the ring exactly.
    buf.add(*_transitions(100, 2))
    other.add(*_transitions(100, 2))
    np.testing.assert_array_equal(other.reward, buf.reward)
