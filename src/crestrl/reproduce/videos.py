"""Videos S1-S7 of ``crestrl reproduce``: 3.2 without / with CoA, 3.3 from four kinds of start.

Beside each video ``videos/NAME.mp4`` of one trajectory are that trajectory, ``NAME.npz`` (for
``crestrl view``, ``crestrl render`` and the metrics), and its config, ``NAME.toml``. The file
keeps the frames the video shows (every ``video_stride``-th and the last) and the C3a field at
every :data:`C3A_EVERY`-th of them: a 6,000-step 3.3 episode with C3a at every frame would be
about 60 MB, this way it is a few MB. S3's agent-based panel is ``S3_leaders_followers_
agent_based.npz``; its DDPG panel is S4's trajectory.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.config import Config, load_config
from crestrl.io import atomic
from crestrl.io.trajectory import Trajectory, save_npz
from crestrl.reproduce.cases import learned_factory, rule_factory, run_episodes
from crestrl.reproduce.planning import START_KINDS, Budget

__all__ = ["C3A_EVERY", "kept_trajectory", "videos"]

#: The saved trajectory of a video keeps the C3a field at every this-many-th of its frames.
C3A_EVERY = 10


def kept_trajectory(traj: Trajectory, stride: int, c3a_every: int = C3A_EVERY) -> Trajectory:
    """``traj`` at frames ``0, stride, 2 stride, ...`` and the last (those a video of that
    stride shows), with the C3a field, where stored, at every ``c3a_every``-th of them and the
    last: the latest stored at or before each of those frames."""
    from crestrl.drawing.viewer import frame_indices

    idx = np.asarray(frame_indices(traj.n_frames, stride), dtype=np.int64)
    c3a = c3a_frames = None
    if traj.c3a is not None and traj.c3a_frames is not None:
        picked = [i for i in range(len(idx)) if i % c3a_every == 0 or i == len(idx) - 1]
        stored = np.searchsorted(traj.c3a_frames, idx[picked], side="right") - 1
        keep = [(i, int(k)) for i, k in zip(picked, stored, strict=True) if k >= 0]
        if keep:
            c3a = traj.c3a[[k for _, k in keep]]
            c3a_frames = np.array([i for i, _ in keep], dtype=np.int64)
    return Trajectory(
        positions=traj.positions[idx],
        velocities=traj.velocities[idx],
        states=traj.states[idx],
        kinds=traj.kinds,
        diameters=traj.diameters,
        steps=traj.steps[idx],
        dt=traj.dt,
        box=traj.box,
        c3a=c3a,
        c3a_frames=c3a_frames,
        sdf1=traj.sdf1,
        field_spacing=traj.field_spacing,
    )


def videos(runs: dict[str, Path] | None, out: Path, budget: Budget, seed: int) -> list[Path]:
    """S1-S2 (3.2 without / with CoA, same start), S3 (3.3: the agent-based model beside the
    learned agents, written with learned ``runs`` only) and S4-S7 (four kinds of start): MP4
    and GIF of S1 and S2, MP4 of the others and of the S1-S2 pair side by side."""
    from crestrl.drawing.video import render_many

    d = out / "videos"
    d.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def one(
        scen: str, sets: Sequence[str], max_steps: int, rule: bool = False
    ) -> tuple[Any, Config]:
        cfg = load_config(scen, [*sets, f"episode.max_steps={max_steps}"]).replace(seed=seed)
        factory = rule_factory if runs is None or rule else learned_factory(cfg, runs[scen])
        every = 1 if cfg.c3a.enabled else 0
        res = run_episodes(cfg, factory, 1, seed, f"video {scen}", c3a_every=every)
        return res.episodes[0].trajectory, cfg

    who = "learned" if runs is not None else "agent-based"

    def render(name: str, trajs: list[Any], titles: list[str], cfgs: list[Config]) -> Path:
        path = d / name
        render_many(trajs, path, titles=titles, configs=cfgs, stride=budget.video_stride)
        return path

    def keep(stem: str, traj: Any, cfg: Config) -> None:
        """The trajectory of video ``stem`` beside it, with its config."""
        save_npz(kept_trajectory(traj, budget.video_stride), d / f"{stem}.npz")
        atomic.write_text(d / f"{stem}.toml", cfg.to_toml())

    t1, c1 = one("leaders_cil", (), budget.max_steps_32)
    t2, c2 = one("leaders_coa", (), budget.max_steps_32)
    for name, traj, cfg, title in (
        ("S1_leaders_cil", t1, c1, f"S1: CIL, no CoA ({who})"),
        ("S2_leaders_coa", t2, c2, f"S2: CIL + CoA ({who})"),
    ):
        written += [render(f"{name}{ext}", [traj], [title], [cfg]) for ext in (".mp4", ".gif")]
        keep(name, traj, cfg)
    written.append(render("S1_S2_side_by_side.mp4", [t1, t2], ["CIL only", "CIL + CoA"], [c1, c2]))
    for i, (kind, sets) in enumerate(START_KINDS.items()):
        traj, cfg = one("leaders_followers", sets, budget.max_steps_33)
        if kind == "mixed" and runs is not None:
            # S3, as the paper's: the agent-based model beside the DDPG agents, same start
            rule, _ = one("leaders_followers", sets, budget.max_steps_33, rule=True)
            titles = ["S3: agent-based model", "S3: DDPG agents"]
            written.append(render("S3_leaders_followers.mp4", [rule, traj], titles, [cfg, cfg]))
            keep("S3_leaders_followers_agent_based", rule, cfg)
        # MP4 only: a GIF of a 6,000-step episode is about 20 MB
        title = f"S{4 + i}: leaders and followers, {kind} ({who})"
        written.append(render(f"S{4 + i}_leaders_followers_{kind}.mp4", [traj], [title], [cfg]))
        keep(f"S{4 + i}_leaders_followers_{kind}", traj, cfg)
    return written
