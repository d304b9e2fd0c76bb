"""Checkpoints: verified by a manifest, kept until the next is complete, exact logs on resume."""

import errno
import hashlib
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from tiny_training import TINY_LEARNER

from crestrl import cli
from crestrl.config import load_config
from crestrl.io import atomic
from crestrl.io.manifest import verify_manifest
from crestrl.training import checkpoint as ck_mod
from crestrl.training.checkpoint import (
    CHECKPOINT_DIR,
    PREVIOUS_DIR,
    STAGING_DIR,
    CheckpointError,
    Checkpoints,
)
from crestrl.training.logs import truncate_csv
from crestrl.training.trainer import Trainer

# A run of a few seconds with many checkpoints, and log rows far enough apart that loss sums
# are pending at most checkpoints.
TINY = [
    *TINY_LEARNER,
    "leader_agent.noise=gaussian_angle",
    "train.total_env_steps=12000",
    "train.log_every=1600",
    "train.checkpoint_every=7",
    "train.eval_every=0",
    "train.finetune_fraction=0",
    "seed=4",
]
TIMING_COLUMNS = ("wall_seconds", "charts/steps_per_second")


def _config(*sets):
    return load_config("single_leader", [*TINY, *sets])


def _train(run: Path, *sets) -> Trainer:
    cfg = _config(*sets)
    run.mkdir(parents=True, exist_ok=True)
    atomic.write_text(run / "config.toml", cfg.to_toml())
    trainer = Trainer(cfg, run)
    trainer.run()
    return trainer


def _resume(run: Path) -> Trainer:
    trainer = Trainer(load_config(run / "config.toml"), run)
    trainer.restore()
    trainer.run()
    return trainer


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _progress_without_timing(path: Path) -> bytes:
    """progress.csv without its wall-clock columns (the only ones a twin may differ in)."""
    lines = path.read_bytes().split(b"\r\n")
    header = lines[0].split(b",")
    drop = {header.index(c.encode()) for c in TIMING_COLUMNS}
    return b"\r\n".join(
        b",".join(f for i, f in enumerate(ln.split(b",")) if i not in drop) for ln in lines
    )


def assert_same_run(a: Path, b: Path) -> None:
    """Networks and logs byte for byte (progress.csv outside its timing columns)."""
    for pt in sorted((a / "final").glob("*.pt")):
        assert _sha(pt) == _sha(b / "final" / pt.name), pt.name
    assert _sha(a / "episodes.csv") == _sha(b / "episodes.csv")
    assert _progress_without_timing(a / "progress.csv") == _progress_without_timing(
        b / "progress.csv"
    )
    for name in ("episodes.csv", "progress.csv"):
        body = (b / name).read_bytes()
        assert body.count(b"\n") == body.count(b"\r\n") > 1, f"{name} mixes line endings"


@pytest.fixture(scope="module")
def twin(tmp_path_factory) -> Path:
    run = tmp_path_factory.mktemp("twin") / "run"
    _train(run)
    return run


@pytest.fixture
def finished(twin, tmp_path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(twin, run)
    return run


def _resume_cli(run: Path, capsys) -> tuple[int, list[str]]:
    code = cli.main(["train", "--resume", str(run), "--quiet"])
    captured = capsys.readouterr()
    err = [ln for ln in captured.err.splitlines() if ln.strip()]
    if code:  # a refused resume must not announce that it resumes
        assert "resuming" not in captured.out, captured.out
    return code, err


def test_checkpoint_has_a_manifest_and_the_previous_one_is_kept(finished):
    cur = verify_manifest(finished / CHECKPOINT_DIR, kind="crestrl-checkpoint", version=1)
    old = verify_manifest(finished / PREVIOUS_DIR, kind="crestrl-checkpoint", version=1)
    assert set(cur["files"]) == {"leader.pt", "state.npz", "state.json", "config.toml"}
    assert cur["env_steps"] == 12000 and old["env_steps"] <= cur["env_steps"]
    assert cur["config_sha256"] == ck_mod.config_digest(_config())
    assert not (finished / STAGING_DIR).exists()


def _flip(path: Path, nbytes: int) -> None:
    data = bytearray(path.read_bytes())
    mid = len(data) // 2
    data[mid : mid + nbytes] = bytes(b ^ 0xFF for b in data[mid : mid + nbytes])
    path.write_bytes(bytes(data))


@pytest.mark.parametrize("nbytes", [1, 8, 64])
def test_flipped_bytes_are_never_trained_on(finished, capsys, nbytes):
    prev = json.loads((finished / PREVIOUS_DIR / "manifest.json").read_text())
    pt = finished / CHECKPOINT_DIR / "leader.pt"
    _flip(pt, nbytes)
    trainer = Trainer(load_config(finished / "config.toml"), finished)
    trainer.restore()
    err = capsys.readouterr().err
    assert "leader.pt is damaged" in err and "resuming from" in err and PREVIOUS_DIR in err
    assert trainer.c.env_steps == prev["env_steps"]
    # With the previous one damaged too, resume refuses in one line naming the newest file.
    _flip(finished / PREVIOUS_DIR / "leader.pt", nbytes)
    before = {p: _sha(p) for p in finished.rglob("*") if p.is_file()}
    code, lines = _resume_cli(finished, capsys)
    assert code == 2 and len(lines) == 1, lines
    assert str(pt) in lines[0] and "damaged" in lines[0]
    assert {p: _sha(p) for p in finished.rglob("*") if p.is_file()} == before


def test_refused_fallback_does_not_announce_resuming(finished, capsys, monkeypatch):
    """Newest checkpoint damaged, the previous one unreadable: no "resuming from" line first."""
    _flip(finished / CHECKPOINT_DIR / "leader.pt", 1)

    def unreadable(self, found, *args):
        raise CheckpointError(f"{found.path / 'state.json'} is not readable (test)")

    monkeypatch.setattr(Checkpoints, "load", unreadable)
    code, lines = _resume_cli(finished, capsys)
    assert code == 2 and len(lines) == 1, lines
    assert "resuming" not in lines[0] and PREVIOUS_DIR in lines[0]


def _truncate(p):
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


DAMAGE = {
    "truncated pt": ("leader.pt", _truncate),
    "empty pt": ("leader.pt", lambda p: p.write_bytes(b"")),
    "missing pt": ("leader.pt", lambda p: p.unlink()),
    "broken npz": ("state.npz", lambda p: p.write_bytes(b"PK\x03\x04 not a zip")),
    "broken json": ("state.json", lambda p: p.write_text('{"env_steps": 3', "utf-8")),
    "no manifest": ("manifest.json", lambda p: p.unlink()),
    "bad manifest": ("manifest.json", lambda p: p.write_bytes(b"\xff\xfe")),
}


@pytest.mark.parametrize("case", sorted(DAMAGE))
def test_damaged_checkpoint_is_refused_in_one_line(finished, capsys, case):
    name, damage = DAMAGE[case]
    shutil.rmtree(finished / PREVIOUS_DIR)
    damage(finished / CHECKPOINT_DIR / name)
    before = {p: _sha(p) for p in finished.rglob("*") if p.is_file()}
    code, lines = _resume_cli(finished, capsys)
    assert code == 2 and len(lines) == 1, lines
    assert name in lines[0] and str(finished) in lines[0]
    assert "Traceback" not in lines[0] and "--force" not in lines[0]
    assert {p: _sha(p) for p in finished.rglob("*") if p.is_file()} == before


def test_damaged_newest_falls_back_for_every_kind_of_damage(finished, capsys):
    for i, (name, damage) in enumerate(DAMAGE.values()):
        run = finished.with_name(f"run-{i}")
        shutil.copytree(finished, run)
        damage(run / CHECKPOINT_DIR / name)
        trainer = Trainer(load_config(run / "config.toml"), run)
        trainer.restore()
        assert "resuming from" in capsys.readouterr().err, name


def test_changed_network_setting_is_refused_naming_it(finished, capsys):
    cfg = finished / "config.toml"
    text = cfg.read_text()
    assert "hidden = [\n    32,\n    32,\n]" in text
    cfg.write_text(text.replace("hidden = [\n    32,\n    32,\n]", "hidden = [\n    64,\n]"))
    code, lines = _resume_cli(finished, capsys)
    assert code == 2 and len(lines) == 1, lines
    assert "leader_agent.hidden" in lines[0] and "config.toml" in lines[0]


class _Killed(BaseException):
    """Stands for kill -9: nothing catches it, so no clean-up runs."""


def _kill_on_call(monkeypatch, module, name, hit):
    """Once armed, make the first call of ``module.name`` whose arguments ``hit`` raise _Killed."""
    real = getattr(module, name)
    calls = {"armed": False}

    def fake(*args, **kwargs):
        if calls["armed"] and hit(*args):
            raise _Killed
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, fake)
    return calls


# Kill points inside Trainer.checkpoint (Checkpoints.save), reached once checkpoint/ and
# checkpoint.prev/ exist: deleting checkpoint.prev/, writing the new files, and between the two
# renames.
KILL_POINTS = {
    "deleting checkpoint.prev": (ck_mod.shutil, "rmtree", lambda p, *a: p.name == PREVIOUS_DIR),
    "writing state.npz": (ck_mod.atomic, "save_npz", lambda *a: True),
    "writing the manifest": (ck_mod, "write_manifest", lambda *a: True),
    "between the renames": (
        ck_mod.os,
        "replace",
        lambda src, dst: Path(src).name == STAGING_DIR,
    ),
}


@pytest.mark.parametrize("point", sorted(KILL_POINTS))
def test_kill_inside_checkpoint_leaves_a_resumable_run(twin, tmp_path, monkeypatch, point):
    module, name, hit = KILL_POINTS[point]
    run = tmp_path / "run"
    calls = _kill_on_call(monkeypatch, module, name, hit)
    real_checkpoint = Trainer.checkpoint
    count = {"n": 0}

    def checkpoint(self, started):
        count["n"] += 1
        calls["armed"] = count["n"] == 6  # the sixth checkpoint of the run
        real_checkpoint(self, started)

    monkeypatch.setattr(Trainer, "checkpoint", checkpoint)
    with pytest.raises(_Killed):
        _train(run)
    monkeypatch.undo()
    if point == "between the renames":
        assert not (run / CHECKPOINT_DIR).exists() and (run / PREVIOUS_DIR).is_dir()
    _resume(run)
    assert_same_run(twin, run)


def test_resume_before_the_first_checkpoint_starts_over(twin, tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    atomic.write_text(run / "config.toml", _config().to_toml())
    (run / STAGING_DIR).mkdir()  # a kill inside the very first checkpoint
    (run / "episodes.csv").write_bytes(b"episode,env_ste")
    _resume(run)
    assert "from the beginning" in capsys.readouterr().err
    assert_same_run(twin, run)


def test_truncate_csv_keeps_line_endings_and_drops_a_cut_row(tmp_path):
    p = tmp_path / "log.csv"
    p.write_bytes(b"a,b\r\n1,2\r\n3,4\r\n5,")
    truncate_csv(p, 2)
    assert p.read_bytes() == b"a,b\r\n1,2\r\n3,4\r\n"
    truncate_csv(p, 1)
    assert p.read_bytes() == b"a,b\r\n1,2\r\n"
    truncate_csv(p, 0)
    assert p.read_bytes() == b"a,b\r\n"
    p.write_bytes(b"a,")
    truncate_csv(p, 0)
    assert not p.exists()  # a header cut short: the next row writes it anew


@pytest.mark.parametrize(
    "code", [errno.ENOSPC, errno.EROFS, errno.EACCES], ids=["ENOSPC", "EROFS", "EACCES"]
)
def test_write_error_while_checkpointing_is_one_line(tmp_path, capsys, monkeypatch, code):
    run = tmp_path / "run"
    real_write = atomic._Writes.write
    state = {"checkpoints": 0}

    class Full:
        def write(self, data):
            raise OSError(code, os.strerror(code))

    def write(self, data):
        if state["checkpoints"] >= 3:
            self._fh = Full()  # the file under the writer fails, as a full disk does
        return real_write(self, data)

    real_checkpoint = Trainer.checkpoint

    def checkpoint(self, started):
        state["checkpoints"] += 1
        real_checkpoint(self, started)

    monkeypatch.setattr(atomic._Writes, "write", write)
    monkeypatch.setattr(Trainer, "checkpoint", checkpoint)
    flags = [x for s in TINY for x in ("--set", s)]
    rc = cli.main(["train", "single_leader", "--out", str(run), "--quiet", *flags])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, lines
    assert str(run / STAGING_DIR / "leader.pt") in lines[0]
    assert os.strerror(code) in lines[0] and "is kept" in lines[0]
    assert not (run / STAGING_DIR).exists()
    manifest = verify_manifest(run / CHECKPOINT_DIR, kind="crestrl-checkpoint", version=1)
    assert manifest["env_steps"] > 0
    monkeypatch.undo()
    # The kept checkpoint resumes once the disk has room again.
    assert cli.main(["train", "--resume", str(run), "--quiet"]) == 0


def _mount(point: Path, *options: str) -> bool:
    point.mkdir(parents=True, exist_ok=True)
    cmd = ["mount", "-t", "tmpfs", "-o", ",".join(options), "tmpfs", str(point)]
    try:
        return subprocess.run(cmd, capture_output=True, timeout=30).returncode == 0
    except (OSError, subprocess.SubprocessError):
        return False


@pytest.fixture
def small_disk(tmp_path, twin):
    """A tmpfs holding the run and one checkpoint, but not a second one beside it."""
    size = sum(p.stat().st_size for p in (twin / CHECKPOINT_DIR).iterdir())
    point = tmp_path / "disk"
    if not sys.platform.startswith("linux") or not _mount(point, f"size={size * 3 // 2}"):
        pytest.skip("cannot mount a tmpfs here (needs Linux and the right to mount)")
    yield point
    subprocess.run(["umount", "-l", str(point)], check=False, timeout=30)


def test_full_disk_while_training_is_one_line_and_keeps_the_checkpoint(small_disk, capsys):
    run = small_disk / "run"
    flags = [x for s in TINY for x in ("--set", s)]
    rc = cli.main(["train", "single_leader", "--out", str(run), "--quiet", *flags])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, lines
    assert "No space left on device" in lines[0] and str(run) in lines[0]
    assert not (run / STAGING_DIR).exists()
    verify_manifest(run / CHECKPOINT_DIR, kind="crestrl-checkpoint", version=1)


def test_read_only_run_is_refused_in_one_line(small_disk, capsys):
    run = small_disk / "run"
    flags = [x for s in [*TINY, "train.total_env_steps=400"] for x in ("--set", s)]
    assert cli.main(["train", "single_leader", "--out", str(run), "--quiet", *flags]) == 0
    capsys.readouterr()
    remount = ["mount", "-o", "remount,ro", str(small_disk)]
    assert subprocess.run(remount, capture_output=True, timeout=30).returncode == 0
    before = {p: _sha(p) for p in run.rglob("*") if p.is_file()}
    code, lines = _resume_cli(run, capsys)
    assert code == 2 and len(lines) == 1, lines
    assert "Read-only file system" in lines[0] and str(run) in lines[0]
    assert {p: _sha(p) for p in run.rglob("*") if p.is_file()} == before


@pytest.mark.parametrize("case", ["truncated pt", "empty pt"])
def test_damaged_final_network_is_one_line_for_evaluate(finished, capsys, case):
    _, damage = DAMAGE[case]
    damage(finished / "final" / "leader.pt")
    code = cli.main(["evaluate", str(finished), "--episodes", "2", "--quiet"])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1, lines
    assert str(finished / "final" / "leader.pt") in lines[0]
    assert not (finished / "eval").exists()
