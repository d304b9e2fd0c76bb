"""How long ``crestrl bench`` measures (:class:`BenchSettings`, :data:`LEVELS`) and what one
section of it is (:class:`Section`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["LEVELS", "BenchSettings", "Progress", "Section"]

#: A progress callback: one message per step of a section.
Progress = Callable[[str], None]


@dataclass(frozen=True)
class BenchSettings:
    """How long each section measures. ``LEVELS`` holds the named sets.

    Attributes:
        level: the set's name.
        repeats: timing samples (rounds of alternating measurements) for diffusion and scaling.
        diffusion_calls: compiled single-world calls averaged in one diffusion sample.
        batch_worlds: worlds of the batched diffusion rows.
        env_repeats: timing samples per env row (after one untimed warm-up).
        env_steps: calls per env sample, per (scenario, interface) as ``"scenario/kind"``.
        env_worlds: worlds of the BatchEnv rows, per scenario.
        train_steps: training steps per training sample.
        train_repeats: training samples (pairs when SB3 is installed).
        scaling_cells: cell counts of the world-step scaling rows.
        scaling_fit_from: smallest cell count used in the exponent fit.
        scaling_steps: world steps per scaling sample.
        grid_sizes: nodes a side of the C3a grid-size rows.
        video_frames: frames of the synthetic episode drawn per video sample.
        video_repeats: samples per video row.
        collective_steps: training steps (one env step of every world) per collective sample.
        collective_repeats: collective samples per training set-up.
        collective_worlds: worlds of the collective training rows (0 = the scenario's).
        collective_record: (episodes, steps) of the agent-based trajectories the sensed
            directions are compared along.
    """

    level: str
    repeats: int
    diffusion_calls: int
    batch_worlds: int
    env_repeats: int
    env_steps: dict[str, int]
    env_worlds: dict[str, int]
    train_steps: int
    train_repeats: int
    scaling_cells: tuple[int, ...]
    scaling_fit_from: int
    scaling_steps: int
    grid_sizes: tuple[int, ...]
    layer_rounds: int = 5
    layer_steps: int = 400
    layer_calls: int = 5
    video_frames: int = 600
    video_repeats: int = 3
    collective_steps: int = 20
    collective_repeats: int = 5
    collective_worlds: int = 0
    collective_record: tuple[int, int] = (4, 300)


def _env_steps(single_leader: tuple[int, int], coa: tuple[int, int], lf: tuple[int, int]) -> Any:
    return {
        "single_leader/single": single_leader[0],
        "single_leader/batch": single_leader[1],
        "leaders_coa/single": coa[0],
        "leaders_coa/batch": coa[1],
        "leaders_followers/single": lf[0],
        "leaders_followers/batch": lf[1],
    }


#: Sample counts and sizes of a full run and of ``--quick`` (and the test suite's smoke run).
LEVELS: dict[str, BenchSettings] = {
    "full": BenchSettings(
        level="full",
        repeats=40,
        diffusion_calls=10,
        batch_worlds=64,
        env_repeats=7,
        env_steps=_env_steps((4000, 2000), (200, 8), (100, 4)),
        env_worlds={"single_leader": 64, "leaders_coa": 64, "leaders_followers": 64},
        train_steps=2000,
        train_repeats=5,
        scaling_cells=(1, 10, 50, 200, 500),
        scaling_fit_from=10,
        scaling_steps=400,
        grid_sizes=(51, 101, 201),
    ),
    "quick": BenchSettings(
        level="quick",
        repeats=15,
        diffusion_calls=5,
        batch_worlds=64,
        env_repeats=5,
        env_steps=_env_steps((2000, 1000), (60, 4), (30, 2)),
        env_worlds={"single_leader": 64, "leaders_coa": 32, "leaders_followers": 32},
        train_steps=500,
        train_repeats=5,
        scaling_cells=(1, 10, 50, 200, 500),
        scaling_fit_from=10,
        scaling_steps=200,
        grid_sizes=(51, 101, 201),
        video_frames=300,
        video_repeats=2,
        collective_steps=10,
        collective_repeats=3,
        collective_record=(2, 200),
    ),
    # Hidden (for the test suite): every code path, a few samples each.
    "smoke": BenchSettings(
        level="smoke",
        repeats=2,
        diffusion_calls=1,
        batch_worlds=4,
        env_repeats=2,
        env_steps=_env_steps((20, 5), (2, 1), (2, 1)),
        env_worlds={"single_leader": 4, "leaders_coa": 2, "leaders_followers": 2},
        train_steps=20,
        train_repeats=2,
        scaling_cells=(1, 10, 50, 200, 500),
        scaling_fit_from=10,
        scaling_steps=5,
        grid_sizes=(51, 101, 201),
        layer_rounds=1,
        layer_steps=5,
        layer_calls=1,
        video_frames=10,
        video_repeats=2,
        collective_steps=2,
        collective_repeats=2,
        collective_worlds=2,
        collective_record=(1, 3),
    ),
}


@dataclass(frozen=True)
class Section:
    """One part of ``crestrl bench`` (``--only NAME``), as its module declares it.

    Attributes:
        name: the section's name in ``--only``, ``bench.json`` and ``bench.md``.
        title: its heading in ``bench.md``.
        summary_keys: the top-level keys of ``bench.json`` its ``run`` fills (None when it is
            skipped or not selected).
        run: measures at the given settings; returns the section's dict, whose ``summary``
            holds the values of ``summary_keys``.
        markdown: lines of ``bench.md`` after the section's tables, from the section's dict and
            the whole result; None for none.
    """

    name: str
    title: str
    summary_keys: tuple[str, ...]
    run: Callable[[BenchSettings, Progress], dict[str, Any]]
    markdown: Callable[[dict[str, Any], dict[str, Any]], list[str]] | None = None
