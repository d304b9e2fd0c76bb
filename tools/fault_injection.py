"""Kill -9 a short training run at random moments, resume it, compare with an uninterrupted twin.

One cycle trains a fresh run directory with ``crestrl train``, sends SIGKILL after a random
delay, resumes it with ``crestrl train --resume`` (killed again, up to ``--kills-per-cycle``
times) and lets the last resume finish. The final networks, ``episodes.csv`` and
``progress.csv`` (without its two wall-clock columns, the only ones an uninterrupted twin
differs in) must then have the same sha256 as the twin's. A cycle whose run ended before its
kill is repeated, so ``--cycles N`` means N cycles with at least one kill. The delays are
drawn uniformly between 80 % of the twin's time to its first checkpoint and the twin's whole
wall time, so kills land in start-up, in training and in checkpoint writes (checkpoints are
frequent). The window follows the machine's load: when a fresh run ends before its kill, its
own wall time replaces the twin's in the draws that follow (the twin may have run on a busier
machine).

Usage::

    python tools/fault_injection.py --cycles 20
    python tools/fault_injection.py --cycles 2 --kills-per-cycle 5 --seed 1

Exit status 0 when every cycle matched the twin, 1 otherwise.
"""

from __future__ import annotations

import argparse
import hashlib
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

#: A run of about ten seconds with a checkpoint every three episodes.
SETTINGS = [
    "leader_agent.action=direction",
    "leader_agent.memory_size=50000",
    "leader_agent.learning_starts=500",
    "leader_agent.batch_size=64",
    "leader_agent.noise=gaussian_angle",
    "train.n_worlds=8",
    "train.action_repeat=5",
    "train.episode_max_steps=200",
    "train.total_env_steps=24000",
    "train.log_every=1600",
    "train.checkpoint_every=3",
    "train.eval_every=0",
    "seed=9",
]
TIMING_COLUMNS = (b"wall_seconds", b"charts/steps_per_second")


def _cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "crestrl", *args]


def train_cmd(run: Path, settings: list[str]) -> list[str]:
    flags = [x for s in settings for x in ("--set", s)]
    return _cmd("train", "single_leader", "--out", str(run), "--quiet", *flags)


def fingerprint(run: Path) -> dict[str, str]:
    """sha256 of the final networks, episodes.csv and progress.csv without timing columns."""
    out = {}
    for pt in sorted((run / "final").glob("*.pt")):
        out[f"final/{pt.name}"] = hashlib.sha256(pt.read_bytes()).hexdigest()
    out["episodes.csv"] = hashlib.sha256((run / "episodes.csv").read_bytes()).hexdigest()
    lines = (run / "progress.csv").read_bytes().split(b"\r\n")
    drop = {lines[0].split(b",").index(c) for c in TIMING_COLUMNS}
    kept = b"\r\n".join(
        b",".join(f for i, f in enumerate(ln.split(b",")) if i not in drop) for ln in lines
    )
    out["progress.csv (timing columns dropped)"] = hashlib.sha256(kept).hexdigest()
    return out


@dataclass
class Twin:
    run: Path
    seconds: float
    first_checkpoint: float
    prints: dict[str, str]


def twin_run(run: Path, settings: list[str]) -> Twin:
    t0 = time.perf_counter()
    proc = subprocess.Popen(train_cmd(run, settings), stdout=subprocess.DEVNULL)
    first = None
    while proc.poll() is None:
        if first is None and (run / "checkpoint" / "manifest.json").exists():
            first = time.perf_counter() - t0
        time.sleep(0.02)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"the twin run failed with exit status {proc.returncode}")
    return Twin(run, seconds, first if first is not None else seconds / 2, fingerprint(run))


@dataclass
class Cycle:
    delays: list[float] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    starts: int = 0
    same: bool = False
    differs: list[str] = field(default_factory=list)
    #: Wall time of a fresh run that ended before its kill (None when a kill landed).
    unkilled_seconds: float | None = None


@dataclass
class Window:
    """Kill delays, uniform in [0.8 first checkpoint, whole run], scaled to the current load."""

    twin: Twin
    scale: float = 1.0

    @property
    def bounds(self) -> tuple[float, float]:
        return 0.8 * self.twin.first_checkpoint * self.scale, self.twin.seconds * self.scale

    def update(self, res: Cycle) -> None:
        # a fresh run that outran its kill measured how long a whole run takes now
        if res.unkilled_seconds is not None:
            self.scale = res.unkilled_seconds / self.twin.seconds


def cycle(
    run: Path,
    twin: Twin,
    settings: list[str],
    kills: int,
    rng: random.Random,
    window: Window | None = None,
) -> Cycle:
    """Train ``run`` with up to ``kills`` kill -9 and resumes; compare with the twin."""
    result = Cycle()
    lo, hi = (window or Window(twin)).bounds
    while True:
        if (run / "config.toml").exists():
            cmd = _cmd("train", "--resume", str(run), "--quiet")
        else:  # killed before the run directory was set up: start it again
            cmd = [*train_cmd(run, settings), "--force"]
        result.starts += 1
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if len(result.delays) < kills:
            delay = rng.uniform(lo, hi)
            try:
                proc.wait(timeout=delay)
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGKILL)
                result.delays.append(round(delay, 2))
        _, err = proc.communicate()
        result.notes += [ln for ln in err.splitlines() if ln.strip()]
        if proc.returncode == 0:
            if not result.delays and result.starts == 1:
                result.unkilled_seconds = time.perf_counter() - t0
            break
        if proc.returncode != -signal.SIGKILL:
            result.notes.append(f"exit status {proc.returncode}")
            return result
    mine = fingerprint(run)
    result.differs = [k for k, v in twin.prints.items() if mine.get(k) != v]
    result.same = not result.differs and mine.keys() == twin.prints.keys()
    return result


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cycles", type=int, default=20)
    ap.add_argument("--kills-per-cycle", type=int, default=1)
    ap.add_argument("--seed", type=int, default=None, help="of the kill delays (default: random)")
    ap.add_argument("--workdir", type=Path, default=None, help="keep the runs here")
    args = ap.parse_args(argv)
    seed = args.seed if args.seed is not None else random.SystemRandom().randrange(2**32)
    rng = random.Random(seed)
    work = args.workdir or Path(tempfile.mkdtemp(prefix="crestrl-faults-"))
    work.mkdir(parents=True, exist_ok=True)
    twin = twin_run(work / "twin", SETTINGS)
    window = Window(twin)
    print(
        f"twin: {twin.seconds:.1f} s, first checkpoint after {twin.first_checkpoint:.1f} s; "
        f"kill delays uniform in [{0.8 * twin.first_checkpoint:.1f}, {twin.seconds:.1f}] s "
        f"(seed {seed})",
        flush=True,
    )
    kills = same = k = tries = 0
    while k < args.cycles and tries < 3 * args.cycles:
        tries += 1
        run = work / f"cycle_{k:03d}"
        shutil.rmtree(run, ignore_errors=True)
        res = cycle(run, twin, SETTINGS, args.kills_per_cycle, rng, window)
        window.update(res)
        if not res.delays and res.same:
            lo, hi = window.bounds
            print(
                f"  the run ended before its kill; cycle repeated with delays in "
                f"[{lo:.1f}, {hi:.1f}] s",
                flush=True,
            )
            continue
        kills += len(res.delays)
        same += res.same
        verdict = "identical" if res.same else f"DIFFERS: {', '.join(res.differs) or 'failed'}"
        note = f"; {res.notes[0]}" if res.notes else ""
        print(
            f"cycle {k + 1}/{args.cycles}: killed at {res.delays} s, {res.starts} starts, "
            f"{verdict}{note}",
            flush=True,
        )
        if args.workdir is None and res.same:
            shutil.rmtree(run)
        k += 1
    if k < args.cycles:
        print(f"only {k} of {tries} cycles had a kill land before the run ended")
    print(f"{same}/{args.cycles} cycles identical to the twin after {kills} kills (seed {seed})")
    if args.workdir is None and same == args.cycles:
        shutil.rmtree(work, ignore_errors=True)
    elif same != args.cycles:
        print(f"the runs that differ are kept in {work}")
    return 0 if same == args.cycles else 1


if __name__ == "__main__":
    sys.exit(main())
