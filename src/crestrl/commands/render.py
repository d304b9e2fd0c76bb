"""``crestrl render``: trajectories as an MP4 or GIF video."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crestrl.cli import MAX_COLUMNS, MAX_FPS, MAX_STRIDE, episode_arg, int_in, shared_options

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add ``render`` to the subparsers ``sub``."""
    from crestrl.drawing.video import MAX_PIXELS

    ren = sub.add_parser(
        "render",
        parents=[shared_options(force="replace FILE if it exists")],
        help="render trajectories as an MP4 or GIF video (side by side when several)",
        description="Render a trajectory .npz, or a run directory written by `crestrl simulate "
        "--save-trajectories K` (its first saved episode, or --episode K), as a video: the "
        "C3a field (when stored with `simulate --c3a-every K`) or Sdf1 as a heat map, leaders "
        "red, followers blue, placodes green, arrived cells pale. Several inputs or episodes "
        "are put side by side in one video, e.g. leaders_cil and leaders_coa from the same "
        "seed (paper Videos S1/S2). FILE must end in .mp4 (H.264) or .gif.",
    )
    ren.add_argument(
        "inputs",
        metavar="RUN_OR_TRAJECTORY",
        nargs="+",
        type=Path,
        help="a trajectory .npz or a run directory; several for a side-by-side video",
    )
    ren.add_argument("--out", type=Path, required=True, help="video file: .mp4 or .gif")
    ren.add_argument(
        "--episode",
        dest="episodes",
        action="append",
        type=episode_arg,
        default=[],
        metavar="K",
        help="episode of a run directory to render (repeatable; 'all' for every saved one; "
        "default: the first saved)",
    )
    ren.add_argument("--fps", type=int_in(1, MAX_FPS), default=30, help="frames per second (30)")
    ren.add_argument(
        "--stride",
        type=int_in(1, MAX_STRIDE),
        default=1,
        metavar="K",
        help="draw every K-th frame (1)",
    )
    ren.add_argument(
        "--field",
        choices=("auto", "c3a", "sdf1", "none"),
        default="auto",
        help="heat map under the cells (default auto: C3a when stored, else Sdf1)",
    )
    ren.add_argument(
        "--pixels",
        type=int_in(64, MAX_PIXELS),
        default=480,
        help=f"side of each box in pixels (480; at most {MAX_PIXELS})",
    )
    ren.add_argument(
        "--columns",
        type=int_in(1, MAX_COLUMNS),
        default=None,
        help="panels per row (default: one row)",
    )


def run(args: argparse.Namespace) -> int:
    """``crestrl render``: check ``args`` (one line, exit 2, before any work), then run."""
    from crestrl.commands.runs import render_command
    from crestrl.io.rundir import check_writable

    check_writable(args.out)
    return render_command(
        list(args.inputs),
        args.out,
        episodes=list(args.episodes),
        fps=args.fps,
        stride=args.stride,
        pixels=args.pixels,
        field=args.field,
        columns=args.columns,
        force=args.force,
        progress=not args.quiet,
    )
