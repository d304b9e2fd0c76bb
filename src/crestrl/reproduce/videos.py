"""Videos S1-S7 of ``crestrl reproduce``: 3.2 without / with CoA, 3.3 from four kinds of start."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from crestrl.config import Config, load_config
from crestrl.reproduce.cases import learned_factory, rule_factory, run_episodes
from crestrl.reproduce.planning import START_KINDS, Budget

__all__ = ["videos"]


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

    t1, c1 = one("leaders_cil", (), budget.max_steps_32)
    t2, c2 = one("leaders_coa", (), budget.max_steps_32)
    for name, traj, cfg, title in (
        ("S1_leaders_cil", t1, c1, f"S1: CIL, no CoA ({who})"),
        ("S2_leaders_coa", t2, c2, f"S2: CIL + CoA ({who})"),
    ):
        written += [render(f"{name}{ext}", [traj], [title], [cfg]) for ext in (".mp4", ".gif")]
    written.append(render("S1_S2_side_by_side.mp4", [t1, t2], ["CIL only", "CIL + CoA"], [c1, c2]))
    for i, (kind, sets) in enumerate(START_KINDS.items()):
        traj, cfg = one("leaders_followers", sets, budget.max_steps_33)
        if kind == "mixed" and runs is not None:
            # S3, as the paper's: the agent-based model beside the DDPG agents, same start
            rule, _ = one("leaders_followers", sets, budget.max_steps_33, rule=True)
            titles = ["S3: agent-based model", "S3: DDPG agents"]
            written.append(render("S3_leaders_followers.mp4", [rule, traj], titles, [cfg, cfg]))
        # MP4 only: a GIF of a 6,000-step episode is about 20 MB
        title = f"S{4 + i}: leaders and followers, {kind} ({who})"
        written.append(render(f"S{4 + i}_leaders_followers_{kind}.mp4", [traj], [title], [cfg]))
    return written
