"""The cheap C3a schemes in the world: what cells sense along real trajectories, the switch to
the paper's fields, evaluation on the paper's fields only, and the config's refusals."""

from __future__ import annotations

import numpy as np
import pytest

from crestrl.config import load_config, with_paper_fields
from crestrl.errors import ConfigError
from crestrl.experiments.fidelity import compare, record, replay
from crestrl.experiments.simulate import simulate
from crestrl.policies.rules import GradientPolicy
from crestrl.training.trainer import Trainer
from crestrl.world import World

SMALL = ["leaders.count=3", "followers.count=5", "episode.max_steps=60"]


@pytest.fixture(scope="module")
def recording():
    cfg = load_config("leaders_followers", SMALL)
    return cfg, record(cfg, 2, 7, 40)


def test_replay_on_the_paper_fields_senses_what_was_recorded(recording):
    cfg, rec = recording
    got = compare(rec, replay(cfg, rec))
    assert got["cell_steps"] > 400
    assert got["mean_deg"] < 1e-5 and got["no_cue_disagreement"] == 0.0  # arccos rounding


def test_window_senses_close_to_the_paper_fields_and_coarse_alone_does_not(recording):
    _, rec = recording
    window = compare(
        rec, replay(load_config("leaders_followers", [*SMALL, "c3a.scheme=window"]), rec)
    )
    coarse = compare(
        rec, replay(load_config("leaders_followers", [*SMALL, "c3a.scheme=coarse"]), rec)
    )
    assert window["mean_deg"] < 3.0 and window["no_cue_disagreement"] < 0.01, window
    # The coarse grid cannot hold the neighbours' disks where the cell senses.
    assert coarse["mean_deg"] > 2 * window["mean_deg"], (coarse, window)
    # A wider window over a finer far field is closer still.
    fine = load_config(
        "leaders_followers",
        [
            *SMALL,
            "c3a.scheme=window",
            "c3a.window_half_width=20",
            "c3a.coarse_spacing=0.2",
            "c3a.coarse_substeps=13",
        ],
    )
    assert compare(rec, replay(fine, rec))["mean_deg"] < window["mean_deg"]


def test_use_paper_fields_carries_the_fields_over():
    cfg = load_config("leaders_followers", [*SMALL, "c3a.scheme=window"])
    world = World(cfg, 2)
    sensing = world.reset([np.random.default_rng(k) for k in range(2)])
    policy = GradientPolicy(world.w_local)
    for b in range(2):
        policy.reset(b, np.random.default_rng(10 + b))
    for _ in range(15):
        world.step(policy.act(sensing), sensing)
        sensing = world.sense()
    window, origin = world.c3a_window.copy(), world.c3a_origin.copy()
    before = sensing.c3a.copy()
    world.use_paper_fields()
    assert world.c3a_scheme == "paper" and world.config.c3a.scheme == "paper"
    assert world.c3a_others.shape == (2, 8, 101, 101) and world.c3a.shape == (2, 101, 101)
    w = window.shape[2]
    for b in range(2):
        for f in range(8):
            oy, ox = origin[b, f]
            np.testing.assert_array_equal(
                world.c3a_others[b, f, oy : oy + w, ox : ox + w], window[b, f]
            )
    after = world.sense()
    moving = after.moving
    np.testing.assert_allclose(after.c3a[moving], before[moving], atol=1e-12)
    world.step(policy.act(after), after)  # runs eq. 9 on the grid from here
    assert np.isfinite(world.c3a_others).all()


def test_evaluation_runs_on_the_paper_fields_whatever_the_config_declares():
    paper = load_config("leaders_coa", ["episode.max_steps=30"])
    cheap = load_config("leaders_coa", ["episode.max_steps=30", "c3a.scheme=coarse"])
    factory = lambda w: GradientPolicy(w.w_local)  # noqa: E731
    a = simulate(paper, factory, 3, 4, save_trajectories=3)
    b = simulate(cheap, factory, 3, 4, save_trajectories=3)
    c = simulate(cheap, factory, 3, 4, save_trajectories=3, c3a_fields="declared")
    for ea, eb in zip(a.episodes, b.episodes, strict=True):
        np.testing.assert_array_equal(ea.trajectory.positions, eb.trajectory.positions)
    moved = [
        not np.array_equal(ea.trajectory.positions, ec.trajectory.positions)
        for ea, ec in zip(a.episodes, c.episodes, strict=True)
    ]
    assert any(moved)  # the declared cheap fields do steer differently
    assert with_paper_fields(cheap) == paper


def test_training_switches_to_the_paper_fields_for_its_last_fraction(tmp_path):
    sets = [
        "c3a.scheme=window",
        "train.paper_fields_fraction=0.5",
        "train.total_env_steps=400",
        "train.n_worlds=4",
        "train.action_repeat=5",
        "train.episode_max_steps=50",
        "leader_agent.learning_starts=50",
        "leader_agent.batch_size=16",
        "train.checkpoint_every=1",
    ]
    cfg = load_config("leaders_coa", [*sets, "leaders.count=4"])
    (tmp_path / "run").mkdir()
    t = Trainer(cfg, tmp_path / "run")
    seen = []
    saved = None
    while t.c.env_steps < 400:
        t._apply_fidelity(t.c.env_steps)
        seen.append((t.c.env_steps, t.env.world.c3a_scheme))
        if saved is None and t.c.env_steps >= 100:
            t.checkpoint(None)  # taken on the cheap fields
            saved = (t.c.env_steps, t.env.world.c3a_window.copy())
        t.step()
    assert all(s == "window" for n, s in seen if n < 200)
    assert all(s == "paper" for n, s in seen if n >= 200)
    assert saved is not None
    again = Trainer(cfg, tmp_path / "run")
    again.restore()
    assert again.c.env_steps == saved[0] and again.env.world.c3a_scheme == "window"
    np.testing.assert_array_equal(again.env.world.c3a_window, saved[1])
    # A checkpoint taken on the paper's fields restores onto them.
    t.checkpoint(None)
    last = Trainer(cfg, tmp_path / "run")
    last.restore()
    assert last.env.world.c3a_scheme == "paper"
    np.testing.assert_array_equal(last.env.world.c3a_others, t.env.world.c3a_others)


@pytest.mark.parametrize(
    ("sets", "fragment"),
    [
        (["c3a.sensing=ring"], "needs c3a.sensing = 'others'"),
        (["c3a.follower_sources=leaders"], "c3a.follower_sources = 'all'"),
        (["c3a.coarse_spacing=0.3"], "must divide box.size"),
        (["c3a.coarse_spacing=0.05"], "at least grid.spacing"),
        (["c3a.coarse_substeps=3"], "use at least 7"),
        (["c3a.window_substeps=30"], "use at least 40"),
        (["c3a.window_half_width=51"], "at most 50"),
    ],
)
def test_cheap_schemes_refuse_what_they_cannot_do(sets, fragment):
    with pytest.raises(ConfigError, match=fragment.replace("(", r"\(").replace(".", r"\.")):
        load_config("leaders_followers", ["c3a.scheme=window", *sets])


def test_paper_scheme_ignores_the_cheap_keys():
    cfg = load_config("leaders_coa", ["c3a.coarse_substeps=1", "c3a.coarse_spacing=0.3"])
    assert cfg.c3a.scheme == "paper"
    world = World(cfg)
    assert world.c3a is not None and world.c3a.shape == (1, 101, 101)
    assert world.c3a_coarse is None


def test_a_checkpoint_taken_in_the_step_that_reaches_the_switch_resumes(tmp_path):
    """A checkpoint written after the step that reaches the paper-fields point but before the
    switch (the loop switches at the top of its next round) holds the cheap fields: resume
    restores them, and the switch comes as it would have in the uninterrupted run."""
    sets = [
        "c3a.scheme=window",
        "train.paper_fields_fraction=0.5",
        "train.total_env_steps=400",
        "train.n_worlds=4",
        "train.action_repeat=5",
        "train.episode_max_steps=50",
        "leader_agent.learning_starts=50",
        "leader_agent.batch_size=16",
        "train.checkpoint_every=1000",
    ]
    cfg = load_config("leaders_coa", [*sets, "leaders.count=4"])
    (tmp_path / "run").mkdir()
    t = Trainer(cfg, tmp_path / "run")
    while t.c.env_steps < 200:
        t._apply_fidelity(t.c.env_steps)
        t.step()
    assert t.env.world.c3a_scheme == "window"
    t.checkpoint(None)
    again = Trainer(cfg, tmp_path / "run")
    again.restore()
    assert again.c.env_steps == 200 and again.env.world.c3a_scheme == "window"
    np.testing.assert_array_equal(again.env.world.c3a_window, t.env.world.c3a_window)
    for trainer in (t, again):
        trainer._apply_fidelity(trainer.c.env_steps)
        trainer.step()
    np.testing.assert_array_equal(again.env.world.c3a_others, t.env.world.c3a_others)
