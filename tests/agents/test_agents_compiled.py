"""The numba backend (crestrl.agents.backends.numba_backend) against the torch reference.

Both backends build identical networks from the same seed; from there every update of the numba
backend must give the torch backend's actor, critic, targets and Adam moments to float32
rounding. The tolerance is rtol 1e-4 with atol 1e-6 on the weights (weights are O(0.1-1) and an
update moves them by ~lr = 1e-3; the two differ only in the order of float32 sums, which is
~1e-7 relative, so 1e-4 leaves room for 20 updates of drift yet is ten times smaller than one
Adam step of a weight). Adam moments are compared with rtol 1e-4 and an atol of 1e-6 times the
largest entry of that moment over the network, because the second moments are ~1e-8 in absolute
terms and a layer far from the output gets gradients orders of magnitude below the others.
"""

import numpy as np
import pytest
import torch

from crestrl.agents.ddpg import DDPG
from crestrl.agents.replay import ReplaySample
from crestrl.config import DDPGConfig

OBS = 6
NETS = ("actor", "critic", "actor_target", "critic_target")
# The paper's networks at the benchmark batch; critic_lr 1e-3 as in single_leader makes the
# updates large enough to show a difference.
BASE = {
    "hidden": (64, 128, 64),
    "batch_size": 64,
    "memory_size": 1000,
    "learning_starts": 64,
    "critic_lr": 1e-3,
    "gamma": 0.99,
}


def _pair(action, **extra):
    cfg = {**BASE, "action": action, **extra}
    ref = DDPG(OBS, DDPGConfig(**cfg), seed=7)
    fast = DDPG(OBS, DDPGConfig(**cfg, backend="numba"), seed=7)
    return ref, fast


def _sample(seed, act_dim, transitions, n=64, obs_dim=OBS):
    g = torch.Generator().manual_seed(seed)
    act = torch.rand(n, act_dim, generator=g) * 2 - 1
    if act_dim == 2:  # the direction critic is trained on stored unit vectors
        act = act / torch.linalg.vector_norm(act, dim=1, keepdim=True)
    if transitions == "terminated":
        discount = torch.zeros(n)
    elif transitions == "truncated":  # bootstraps like any non-terminal decision (gamma^k)
        discount = torch.full((n,), 0.99**3)
    else:
        discount = torch.where(torch.rand(n, generator=g) < 0.5, 0.0, 0.99)
    return ReplaySample(
        obs=torch.randn(n, obs_dim, generator=g),
        act=act,
        reward=torch.randn(n, generator=g),
        next_obs=torch.randn(n, obs_dim, generator=g),
        discount=discount,
    )


def _assert_same_state(ref, fast):
    a, b = ref.state_dict(include_replay=False), fast.state_dict(include_replay=False)
    for net in NETS:
        assert a[net].keys() == b[net].keys()
        for k in a[net]:
            torch.testing.assert_close(b[net][k], a[net][k], rtol=1e-4, atol=1e-6, msg=net + k)
    for opt in ("actor_opt", "critic_opt"):
        assert a[opt]["state"].keys() == b[opt]["state"].keys()
        # The atol scales with the network's largest moment: the float32 sums of backprop
        # round relative to the gradients upstream, which can be far larger than a layer's own.
        scale = {
            k: max(float(st[k].abs().max()) for st in a[opt]["state"].values())
            for k in ("exp_avg", "exp_avg_sq")
        }
        for i, st in a[opt]["state"].items():
            assert float(b[opt]["state"][i]["step"]) == float(st["step"])
            for k in ("exp_avg", "exp_avg_sq"):
                ref_t = st[k]
                atol = 1e-6 * scale[k]
                got = b[opt]["state"][i][k]
                torch.testing.assert_close(got, ref_t, rtol=1e-4, atol=atol, msg=f"{opt}{i}{k}")


@pytest.mark.parametrize(
    ("transitions", "time_input"),
    [("terminated", False), ("truncated", False), ("mixed", False), ("mixed", True)],
)
@pytest.mark.parametrize("action", ["angle", "direction"])
def test_updates_match_torch(action, transitions, time_input):
    ref, fast = _pair(action, time_input=time_input, gamma=1.0 if time_input else 0.99)
    for net in NETS:  # same seed, same initial weights
        pairs = zip(getattr(ref, net).parameters(), getattr(fast, net).parameters(), strict=True)
        assert all(torch.equal(p, q) for p, q in pairs)
    for i in range(20):
        s = _sample(i, ref.critic_dim, transitions, obs_dim=ref.critic_obs_dim)
        la, lb = ref.update(s), fast.update(s)
        assert la.keys() == lb.keys()
        for k in la:
            assert lb[k] == pytest.approx(la[k], rel=1e-4, abs=1e-6), k
        if i == 0:
            _assert_same_state(ref, fast)
    _assert_same_state(ref, fast)
    assert ref.updates == fast.updates == 20


@pytest.mark.parametrize("action", ["angle", "direction"])
def test_gradient_clipping_and_target_rate_match_torch(action):
    # A clip small enough to act on every update, and a rate >= 0.5 (torch.lerp's second form).
    ref, fast = _pair(action, grad_clip=0.05, target_rate=0.7, direction_norm_penalty=0.1)
    for i in range(20):
        s = _sample(100 + i, ref.critic_dim, "mixed")
        ref.update(s)
        fast.update(s)
    _assert_same_state(ref, fast)


def test_replay_updates_draw_the_same_minibatches():
    # train_step gathers rows in the kernel from the same index draws as ReplayBuffer.sample.
    ref, fast = _pair("direction", updates_per_step=3)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((200, OBS)).astype(np.float32)
    raw = rng.standard_normal((200, 2)).astype(np.float32)
    reward = rng.standard_normal(200)
    disc = ref.discount(np.ones(200), rng.random(200) < 0.2)
    for agent in (ref, fast):
        agent.store(obs, raw, reward, obs[::-1], disc)
    np.testing.assert_allclose(fast.replay.act, ref.replay.act, rtol=1e-6, atol=1e-7)
    for _ in range(5):
        la, lb = ref.train_step(), fast.train_step()
        for k in la:
            assert lb[k] == pytest.approx(la[k], rel=1e-4, abs=1e-6), k
    _assert_same_state(ref, fast)
    assert fast.updates == 15


@pytest.mark.parametrize("action", ["angle", "direction"])
def test_compiled_actor_equals_torch_forward(action):
    ref, fast = _pair(action)
    for i in range(5):  # move the weights away from their initial values
        s = _sample(i, ref.critic_dim, "mixed")
        fast.update(s)
    ref.load_state_dict(fast.state_dict(include_replay=False))
    obs = np.random.default_rng(1).standard_normal((300, OBS)).astype(np.float32)
    obs[0] = 0.0
    for target in (False, True):
        actor = fast.actor_target if target else fast.actor
        with torch.no_grad():
            want = actor(torch.from_numpy(obs)).numpy()
            want_dir = actor.to_direction(torch.from_numpy(want)).numpy()
        got = fast.backend.raw_actions(obs, target)
        assert got.dtype == np.float32 and got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(fast.policy_directions(obs, target), want_dir, atol=1e-5)
        np.testing.assert_allclose(
            ref.policy_directions(obs, target), fast.policy_directions(obs, target), atol=1e-5
        )
    # Exploring actions: same seed, same noise; the stored critic input is the same too.
    ref.reset_noise(n_slots=300)
    fast.reset_noise(n_slots=300)
    for _ in range(3):
        ra, da = ref.act(obs, explore=True)
        rb, db = fast.act(obs, explore=True)
        np.testing.assert_allclose(rb, ra, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(db, da, atol=1e-5)
        np.testing.assert_allclose(fast.critic_input(rb), ref.critic_input(ra), atol=1e-5)


def test_direction_of_a_zero_output_is_no_force_on_both_backends():
    ref, fast = _pair("direction")
    raw = np.array([[0.0, 0.0], [3.0, -4.0], [1e-13, 0.0], [1e-9, 0.0]], dtype=np.float32)
    want = [[0.0, 0.0], [0.6, -0.8], [0.0, 0.0], [1.0, 0.0]]
    np.testing.assert_allclose(fast.backend.directions(raw), want, atol=1e-7)
    np.testing.assert_array_equal(fast.backend.directions(raw), ref.backend.directions(raw))
    np.testing.assert_array_equal(fast.critic_input(raw), ref.critic_input(raw))


@pytest.mark.parametrize(("src", "dst"), [("numba", "torch"), ("torch", "numba")])
def test_checkpoints_load_into_the_other_backend(tmp_path, src, dst):
    cfg = {**BASE, "action": "direction", "updates_per_step": 2}
    a = DDPG(OBS, DDPGConfig(**cfg, backend=src), seed=3)
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((100, OBS)).astype(np.float32)
    for _ in range(3):
        raw, _ = a.act(obs, explore=True)
        a.store(obs, raw, rng.standard_normal(100), obs, np.full(100, 0.9))
        a.train_step()
    a.save(tmp_path / "a.pt")
    b = DDPG(OBS, DDPGConfig(**cfg, backend=dst), seed=99)
    b.load(tmp_path / "a.pt")
    sa, sb = a.state_dict(), b.state_dict()
    for net in NETS:
        for k in sa[net]:
            assert torch.equal(sa[net][k], sb[net][k])
    for opt in ("actor_opt", "critic_opt"):
        for i, st in sa[opt]["state"].items():
            for k, v in st.items():
                assert torch.equal(sb[opt]["state"][i][k], v), (opt, i, k)
    assert b.updates == a.updates == 6
    # ... and both continue alike: same minibatches, same noise, updates equal to rounding.
    for _ in range(2):
        ra, _ = a.act(obs, explore=True)
        rb, _ = b.act(obs, explore=True)
        np.testing.assert_allclose(rb, ra, rtol=1e-5, atol=1e-5)
        la, lb = a.train_step(), b.train_step()
        for k in la:
            assert lb[k] == pytest.approx(la[k], rel=1e-4, abs=1e-6)
    _assert_same_state(*((a, b) if src == "torch" else (b, a)))
    assert DDPG.from_checkpoint(tmp_path / "a.pt").config.backend == src


def test_learning_rate_changes_reach_the_kernel():
    ref, fast = _pair("angle")
    for agent in (ref, fast):
        agent.set_learning_rates(3e-3, 2e-3)
    for i in range(3):
        s = _sample(i, 1, "mixed")
        ref.update(s)
        fast.update(s)
    _assert_same_state(ref, fast)
