"""progress.csv's columns per learning cell type, and older runs' progress.csv on resume."""

import csv
from pathlib import Path

import pytest

from crestrl import cli
from crestrl.config import load_config
from crestrl.errors import CrestrlError
from crestrl.io import atomic
from crestrl.training.logs import (
    GROUP_KEYS,
    PROGRESS_KEYS,
    UPDATE_KEYS,
    added_columns,
    group_key,
    widen_csv,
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
# single_leader, a checkpoint every few episodes and rows after them.
SMALL_SL = [
    "leader_agent.memory_size=5000",
    "leader_agent.learning_starts=200",
    "leader_agent.batch_size=16",
    "leader_agent.hidden=[16, 16]",
    "train.n_worlds=4",
    "train.action_repeat=5",
    "train.episode_max_steps=100",
    "train.log_every=400",
    "train.checkpoint_every=4",
    "train.eval_every=0",
    "train.finetune_fraction=0",
    "seed=2",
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


def _drop_new_columns(path: Path) -> bytes:
    """``path`` as the crestrl before the per-type columns wrote it (in place); its bytes."""
    n_old = PROGRESS_KEYS.index(group_key("leader", "charts/noise_sigma"))
    lines = path.read_bytes().split(b"\r\n")
    old = b"\r\n".join(b",".join(ln.split(b",")[:n_old]) if ln else ln for ln in lines)
    path.write_bytes(old)
    return old


def test_a_progress_csv_from_before_the_per_type_columns_is_widened_on_resume(tmp_path, capsys):
    half = tmp_path / "half"
    half.mkdir()
    Trainer(load_config("single_leader", [*SMALL_SL, "train.total_env_steps=2400"]), half).run()
    old = _drop_new_columns(half / "progress.csv")
    with (half / "progress.csv").open("ab") as fh:  # what a kill after the checkpoint left
        fh.write(b"999999" + b"," * 19 + b"\r\n123,")
    full = load_config("single_leader", [*SMALL_SL, "train.total_env_steps=4800"])
    rest = Trainer(full, half)
    rest.restore()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "was written before its columns" in err[0], err
    kept = rest.c.progress_rows
    assert kept > 0
    rest.run()
    rows = _rows(half)
    old_rows = list(csv.reader(old.decode().splitlines()))
    n_old = len(old_rows[0])
    for row, before in zip(rows[:kept], old_rows[1 : kept + 1], strict=True):
        assert [row[k] for k in PROGRESS_KEYS[:n_old]] == before
        assert all(row[k] == "" for k in PROGRESS_KEYS[n_old:])
    after = rows[kept:]
    assert after and all(r["charts/leader/noise_sigma"] != "" for r in after)
    assert after[-1]["losses/leader/critic"] == after[-1]["losses/critic"] != ""
    assert all(r[c] == "" for r in rows for c in _columns("follower"))
    assert b"\r\n" in (half / "progress.csv").read_bytes()  # line endings as written


def test_widen_csv_pads_rows_and_keeps_line_endings(tmp_path):
    p = tmp_path / "log.csv"
    p.write_bytes(b"a,b\r\n1,2\r\n,3\r\n")
    header = ("a", "b", "c", "d")
    assert added_columns(p, header) == ("c", "d")
    widen_csv(p, header)
    assert p.read_bytes() == b"a,b,c,d\r\n1,2,,\r\n,3,,\r\n"
    assert added_columns(p, header) == ()


@pytest.mark.parametrize(
    "first", [b"env_steps,x", b"episodes,env_steps", b""], ids=["unknown", "order", "empty"]
)
def test_a_progress_csv_of_other_columns_is_refused_before_anything_is_cut(tmp_path, capsys, first):
    run = tmp_path / "run"
    run.mkdir()
    cfg = load_config("single_leader", [*SMALL_SL, "train.total_env_steps=400"])
    atomic.write_text(run / "config.toml", cfg.to_toml())  # killed before its first checkpoint
    data = first + b"\r\n1,2\r\n"
    (run / "progress.csv").write_bytes(data)
    (run / "episodes.csv").write_bytes(b"episode,env_steps\r\n0,1\r\n")
    assert cli.main(["train", "--resume", str(run), "--quiet"]) == 2
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and "progress.csv: its header" in err[0], err  # and nothing else
    assert (run / "progress.csv").read_bytes() == data
    assert (run / "episodes.csv").read_bytes() == b"episode,env_steps\r\n0,1\r\n"
    with pytest.raises(CrestrlError, match=r"resume it with the crestrl that wrote it"):
        Trainer(cfg, run).log.truncate(0, 0)
