"""Kill a short ``crestrl train`` at every file-system step it takes, resume it, compare.

The random kills of ``tools/fault_injection.py`` land where the time goes (training), and only
rarely on one of the few milliseconds in which a file or a directory changes. This script
counts those steps instead: every ``open`` for writing, ``os.open`` that may create,
``mkdir``, ``os.replace`` / ``os.rename``, ``unlink`` and ``rmdir`` (those of
``shutil.rmtree`` included) that the main thread makes below the run's parent folder (``tb/``
left out: TensorBoard writes from a thread of its own). A child run ends itself with
``os._exit(137)`` just before step N, as kill -9 would at that moment: no ``finally``, no
``atexit``, no clean-up. The run is then continued as ``tools/fault_injection.py`` continues
one (``--resume`` once ``config.toml`` exists, else a fresh start with ``--force``), and its
final networks, ``episodes.csv`` and ``progress.csv`` (without its two wall-clock columns) must
have the sha256 of an uninterrupted twin.

Usage::

    python tools/kill_points.py --list              # the numbered steps of one run
    python tools/kill_points.py                     # kill before each of them in turn
    python tools/kill_points.py --steps 3 7 40-60   # only these
    python tools/kill_points.py --then 5            # and kill each resume before its step 5

Exit status 0 when every killed run ended like the twin, 1 otherwise.
"""

from __future__ import annotations

import argparse
import builtins
import importlib.util
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

#: A run of a few seconds: learning starts, log rows, a checkpoint every three episodes.
SETTINGS = [
    "leader_agent.action=direction",
    "leader_agent.memory_size=5000",
    "leader_agent.learning_starts=200",
    "leader_agent.batch_size=32",
    "leader_agent.hidden=[32, 32]",
    "leader_agent.noise=gaussian_angle",
    "train.n_worlds=8",
    "train.action_repeat=5",
    "train.episode_max_steps=150",
    "train.total_env_steps=3200",
    "train.log_every=800",
    "train.checkpoint_every=3",
    "train.eval_every=0",
    "seed=9",
]
KILLED = 137
HERE = Path(__file__).resolve()


# ----------------------------------------------------------------------------- the child


class _Steps:
    """Counts the file-system steps below ``root``; ends the process before step ``kill_at``."""

    def __init__(self, root: Path, kill_at: int, trace: Path | None) -> None:
        self.root = str(root)
        self.skip = str(root / "run" / "tb")
        self.kill_at = kill_at
        self.trace = open(trace, "a") if trace is not None else None
        self.n = 0
        self.in_rmtree: list[str] = []

    def mine(self, path: Any) -> bool:
        if threading.current_thread() is not threading.main_thread():
            return False
        try:
            p = os.path.abspath(os.fspath(path))
        except TypeError:  # a descriptor
            return False
        return (p == self.root or p.startswith(self.root + os.sep)) and not (
            p == self.skip or p.startswith(self.skip + os.sep)
        )

    def step(self, what: str) -> None:
        self.n += 1
        if self.trace is not None:
            self.trace.write(f"{self.n} {what}\n")
            self.trace.flush()
        if self.n == self.kill_at:
            os._exit(KILLED)


def _install(steps: _Steps) -> None:
    real_open, real_io_open = builtins.open, io.open
    real = {name: getattr(os, name) for name in ("replace", "rename", "unlink", "rmdir", "mkdir")}
    real_os_open = os.open
    real_rmtree = shutil.rmtree

    def rel(path: Any) -> str:
        return os.path.relpath(os.path.abspath(os.fspath(path)), steps.root)

    def opener(fn: Any) -> Any:
        def wrapped(file: Any, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
            if any(c in mode for c in "wax+") and steps.mine(file):
                steps.step(f"open({mode}) {rel(file)}")
            return fn(file, mode, *args, **kwargs)

        return wrapped

    def os_open(path: Any, flags: int, *args: Any, **kwargs: Any) -> Any:
        if flags & os.O_CREAT and kwargs.get("dir_fd") is None and steps.mine(path):
            steps.step(f"os.open(O_CREAT) {rel(path)}")
        return real_os_open(path, flags, *args, **kwargs)

    def two(name: str) -> Any:
        def wrapped(src: Any, dst: Any, *args: Any, **kwargs: Any) -> Any:
            if steps.mine(src):
                steps.step(f"{name} {rel(src)} -> {rel(dst)}")
            return real[name](src, dst, *args, **kwargs)

        return wrapped

    def one(name: str) -> Any:
        def wrapped(path: Any, *args: Any, **kwargs: Any) -> Any:
            if kwargs.get("dir_fd") is not None and steps.in_rmtree:
                if threading.current_thread() is threading.main_thread():
                    steps.step(f"{name} {os.fspath(path)} (in rmtree {steps.in_rmtree[-1]})")
            elif steps.mine(path):
                steps.step(f"{name} {rel(path)}")
            return real[name](path, *args, **kwargs)

        return wrapped

    def rmtree(path: Any, *args: Any, **kwargs: Any) -> Any:
        mine = steps.mine(path)
        if mine:
            steps.step(f"rmtree {rel(path)}")
            steps.in_rmtree.append(rel(path))
        try:
            return real_rmtree(path, *args, **kwargs)
        finally:
            if mine:
                steps.in_rmtree.pop()

    builtins.open = opener(real_open)
    os.open = os_open
    io.open = opener(real_io_open)
    os.replace, os.rename = two("replace"), two("rename")
    os.unlink, os.rmdir, os.mkdir = one("unlink"), one("rmdir"), one("mkdir")
    os.remove = os.unlink
    shutil.rmtree = rmtree  # type: ignore[assignment]


def child(root: Path, kill_at: int, trace: Path | None, argv: list[str]) -> int:
    """Run ``crestrl argv`` with the steps below ``root`` counted (and killed at ``kill_at``)."""
    import crestrl.cli  # every module the command needs is imported by then, before counting

    # shutil chose its fd-based rmtree at import; the counted os functions keep that choice
    _install(_Steps(root, kill_at, trace))
    return crestrl.cli.main(argv)


# ----------------------------------------------------------------------------- the parent


def _fault_injection() -> Any:
    spec = importlib.util.spec_from_file_location(
        "fault_injection", HERE.parent / "fault_injection.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def train_args(run: Path, settings: list[str]) -> list[str]:
    flags = [x for s in settings for x in ("--set", s)]
    return ["train", "single_leader", "--out", str(run), "--quiet", *flags]


def start(
    root: Path, argv: list[str], kill_at: int = 0, trace: Path | None = None
) -> subprocess.CompletedProcess[str]:
    """One child process: ``crestrl argv``, killed before its step ``kill_at`` (0: never)."""
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import kill_points as k; "
        "sys.exit(k.child(k.Path(sys.argv[2]), int(sys.argv[3]), "
        "k.Path(sys.argv[4]) if sys.argv[4] else None, sys.argv[5:]))"
    )
    cmd = [sys.executable, "-c", code, str(HERE.parent), str(root), str(kill_at)]
    cmd += [str(trace or ""), *argv]
    return subprocess.run(cmd, capture_output=True, text=True, check=False)


def continue_run(
    root: Path, settings: list[str], kill_at: int = 0
) -> subprocess.CompletedProcess[str]:
    """Go on with ``root/run`` as fault_injection.cycle does: resume, or start again."""
    run = root / "run"
    if (run / "config.toml").exists():
        return start(root, ["train", "--resume", str(run), "--quiet"], kill_at)
    return start(root, [*train_args(run, settings), "--force"], kill_at)


def steps_of(work: Path, root: Path, argv: list[str]) -> list[str]:
    """The steps (step i at index i - 1) of ``crestrl argv`` run to its end below ``root``."""
    trace = work / "trace.txt"
    trace.unlink(missing_ok=True)
    res = start(root, argv, 0, trace)
    if res.returncode != 0:
        raise SystemExit(f"the traced run failed ({res.returncode}): {_tail(res)}")
    return [ln.partition(" ")[2] for ln in trace.read_text().splitlines()]


def fingerprint(run: Path) -> dict[str, str]:
    """The sha256s tools/fault_injection.py compares with the twin."""
    return dict(_fault_injection().fingerprint(run))


def try_kill(
    work: Path, twin: dict[str, str], settings: list[str], n: int, then: int = 0
) -> tuple[bool, str]:
    """Kill a fresh run before its step ``n`` (its resume before step ``then``), finish it."""
    root = work / f"kill_{n}_{then}"
    shutil.rmtree(root, ignore_errors=True)
    root.mkdir(parents=True)
    run = root / "run"
    res = start(root, train_args(run, settings), n)
    if res.returncode != KILLED:
        return False, f"the killed run ended with {res.returncode}: {_tail(res)}"
    if then:
        res = continue_run(root, settings, then)
        if res.returncode not in (KILLED, 0):
            return False, f"the killed resume ended with {res.returncode}: {_tail(res)}"
    res = continue_run(root, settings)
    notes = [ln for ln in res.stderr.splitlines() if ln.strip()]
    if res.returncode != 0:
        return False, f"the resume ended with {res.returncode}: {_tail(res)}"
    mine = fingerprint(run)
    differs = [k for k, v in twin.items() if mine.get(k) != v]
    if differs or mine.keys() != twin.keys():
        return False, f"DIFFERS: {', '.join(differs)}; {'; '.join(notes[:2])}"
    shutil.rmtree(root)
    return True, "; ".join(notes[:1])


def _tail(res: subprocess.CompletedProcess[str]) -> str:
    return res.stderr.strip()[-300:]


def _ranges(specs: list[str]) -> list[int]:
    out: list[int] = []
    for s in specs:
        lo, _, hi = s.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--list", action="store_true", help="print the numbered steps and stop")
    ap.add_argument("--steps", nargs="*", default=None, help="step numbers or ranges (a-b)")
    ap.add_argument("--then", type=int, default=0, help="also kill each resume before this step")
    ap.add_argument("--workdir", type=Path, default=None)
    args = ap.parse_args(argv)
    work = args.workdir or Path(tempfile.mkdtemp(prefix="crestrl-killpoints-"))
    work.mkdir(parents=True, exist_ok=True)
    twin_root = work / "twin"
    shutil.rmtree(twin_root, ignore_errors=True)
    twin_root.mkdir()
    steps = steps_of(work, twin_root, train_args(twin_root / "run", SETTINGS))
    if args.list:
        print("\n".join(f"{i} {s}" for i, s in enumerate(steps, 1)))
        return 0
    twin = fingerprint(twin_root / "run")
    todo = _ranges(args.steps) if args.steps is not None else list(range(1, len(steps) + 1))
    print(f"{len(steps)} steps in one run; killing before {len(todo)} of them", flush=True)
    bad = []
    for n in todo:
        ok, note = try_kill(work, twin, SETTINGS, n, args.then)
        what = steps[n - 1] if n <= len(steps) else "?"
        verdict = "same" if ok else "FAILED"
        print(f"step {n} ({what}): {verdict}{'; ' + note if note else ''}", flush=True)
        if not ok:
            bad.append(n)
    print(json.dumps({"steps": len(steps), "tried": len(todo), "failed": bad}))
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
