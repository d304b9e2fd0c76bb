"""``crestrl bench``: performance side by side."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crestrl.cli import shared_options
from crestrl.commands.common import check_out, command_line
from crestrl.errors import CrestrlError

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add ``bench`` to the subparsers ``sub``."""
    from crestrl.bench import SECTIONS

    bench = sub.add_parser(
        "bench",
        parents=[shared_options(force="replace OUT if it exists", quiet="no progress lines")],
        help="measure performance side by side (diffusion, envs, training, scaling, video)",
        description="Time the C3a diffusion kernel against its NumPy reference, the "
        "environments, training against Stable-Baselines3 (if installed: the 'bench' extra), "
        "the cost against the cell count and grid size, and video rendering (the 'video' "
        "extra). Writes OUT/bench.json and "
        "OUT/bench.md: every row with median, min and max over repeats, every comparison as "
        "a ratio of samples measured in alternation, the versions, CPUs and settings.",
    )
    bench.add_argument("--out", type=Path, required=True, help="output directory")
    bench.add_argument(
        "--quick", action="store_true", help="fewer, shorter samples (about two minutes)"
    )
    # Hidden: the smallest settings, for the test suite.
    bench.add_argument("--smoke", action="store_true", help=argparse.SUPPRESS)
    bench.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="SECTION",
        help=f"run only this section ({', '.join(SECTIONS)}); repeatable",
    )


def run(args: argparse.Namespace) -> int:
    """``crestrl bench``: check ``args`` (one line, exit 2, before any work), then run."""
    from crestrl.bench import SECTIONS, write_bench

    if args.quick and args.smoke:
        raise CrestrlError("--quick and --smoke exclude each other")
    for name in args.only:
        if name not in SECTIONS:
            raise CrestrlError(f"--only {name!r}: expected one of {', '.join(SECTIONS)}")
    check_out(args.out, args.force)
    level = "smoke" if args.smoke else "quick" if args.quick else "full"
    result = write_bench(
        args.out,
        level,
        only=args.only or None,
        force=args.force,
        progress=not args.quiet,
        command=command_line(),
    )

    def fmt(key: str, spec: str, unit: str = "") -> str:
        value = result[key]
        return "n/a" if value is None else format(value, spec) + unit

    print(
        f"bench ({level}): diffusion speedup {fmt('diffusion_speedup_f64', '.1f', 'x')} (f64), "
        f"{fmt('diffusion_speedup_f32', '.1f', 'x')} (f32); C3a step "
        f"{fmt('c3a_step_ms_f64', '.3f', ' ms')} (f64), {fmt('c3a_step_ms_f32', '.3f', ' ms')} "
        f"(f32); batched per-world ratio {fmt('batched_per_world_ratio', '.2f')}; training vs "
        f"SB3 {fmt('train_speedup_vs_sb3', '.2f', 'x')}; scaling exponent "
        f"{fmt('scaling_exponent_cells', '.2f')}; video "
        f"{fmt('video_frames_per_second', '.0f', ' frames/s')} -> {args.out}"
    )
    return 0
