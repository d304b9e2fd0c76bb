"""progress.csv's loss, value and noise columns per learning cell type."""

import csv
from pathlib import Path

import pytest

from crestrl.config import load_config
from crestrl.training.logs import (
    GROUP_KEYS,
    PROGRESS_KEYS,
    UPDATE_KEYS,
    group_key,
)
from crestrl.training.trainer import Trainer

# Two leaders and three followers, updates from the tenth decision on: a few seconds.
SMALL_LF = [
    "leaders.count=2",
    "followers.count=3",
    "train.n_worlds=2",
    "train.action_repeat=5",
    "train.episode_max_steps=60",
    "train.total_env_steps=400",
    "train.log_every=100",
    "train.eval_every=0",
    "train.finetune_fraction=0",
    "leader_agent.memory_size=2000",
    "leader_agent.learning_starts=50",
    "leader_agent.batch_size=16",
    "leader_agent.updates_per_step=1",
    "leader_agent.hidden=[16, 16]",
    "follower_agent.memory_size=2000",
    "follower_agent.learning_starts=50",
    "follower_agent.batch_size=16",
    "follower_agent.updates_per_step=1",
    "follower_agent.hidden=[16, 16]",
]


def _rows(run: Path) -> list[dict[str, str]]:
    with (run / "progress.csv").open(newline="") as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames or ()) == PROGRESS_KEYS
        return list(reader)


def _columns(group: str) -> list[str]:
    return [group_key(group, k) for k in GROUP_KEYS]


def _train(tmp_path: Path, scenario: str, sets: list[str]):
    """The trainer, its progress rows and each type's noise sigma as each row was written."""
    run = tmp_path / "run"
    run.mkdir()
    t = Trainer(load_config(scenario, sets), run)
    sigmas: list[dict[str, float]] = []
    t.run(lambda tr: sigmas.append({n: tr._noise_sigma(n) for n in tr.agents}))
    rows = _rows(run)
    assert len(rows) == len(sigmas) >= 3
    return t, rows, sigmas


def test_follower_only_training_logs_the_followers_losses_and_noise(tmp_path):
    t, rows, sigmas = _train(tmp_path, "leaders_followers", [*SMALL_LF, 'train.learn=["follower"]'])
    assert t.agents["follower"].updates > 0 and t.agents["leader"].updates == 0
    last = rows[-1]
    for key in UPDATE_KEYS:
        assert last[group_key("follower", key)] != "", key  # the followers learn: logged
    for row, sigma_now in zip(rows, sigmas, strict=True):
        assert all(row[c] == "" for c in _columns("leader"))  # frozen leaders: empty
        # the follower's own sigma (0.5 decaying), not the leaders' (0.2)
        sigma = float(row["charts/follower/noise_sigma"])
        assert sigma == pytest.approx(sigma_now["follower"], rel=1e-12)
        assert 0.45 < sigma <= 0.5
        # the unprefixed columns stay the first type's, the leaders', as before
        assert float(row["charts/noise_sigma"]) == pytest.approx(sigma_now["leader"])
        assert all(row[k] == "" for k in UPDATE_KEYS)
    assert t.last_logs[group_key("follower", "losses/critic")] == float(
        last["losses/follower/critic"]
    )


def test_both_types_learning_log_both_and_the_old_columns_are_the_leaders(tmp_path):
    t, rows, sigmas = _train(tmp_path, "leaders_followers", SMALL_LF)
    assert t.agents["follower"].updates > 0 and t.agents["leader"].updates > 0
    for group in ("leader", "follower"):
        assert all(rows[-1][group_key(group, k)] != "" for k in UPDATE_KEYS), group
    assert rows[-1]["losses/leader/critic"] != rows[-1]["losses/follower/critic"]
    for row, sigma_now in zip(rows, sigmas, strict=True):
        for group, sigma in (("leader", 0.2), ("follower", 0.5)):
            value = float(row[group_key(group, "charts/noise_sigma")])
            assert value == pytest.approx(sigma_now[group], rel=1e-12)
            assert 0.9 * sigma < value <= sigma
        for key in GROUP_KEYS:  # the unprefixed columns: the first type's, byte for byte
            assert row[key] == row[group_key("leader", key)], key
