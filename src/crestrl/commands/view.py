"""``crestrl view``: a saved trajectory as one self-contained HTML page that plays it."""

from __future__ import annotations

import argparse
import os
from pathlib import Path
from typing import Any

from crestrl.cli import MAX_STRIDE, episode_index_type, int_in, shared_options
from crestrl.errors import CrestrlError, OutputExistsError

__all__ = ["add_parser", "find_trajectory", "run"]

#: Where ``crestrl reproduce`` keeps the trajectory of each video (``videos/S1_leaders_cil.npz``
#: beside ``S1_leaders_cil.mp4``, with its config as ``S1_leaders_cil.toml``).
VIDEO_DIR = "videos"


def add_parser(sub: Any) -> None:
    """Add ``view`` to the subparsers ``sub``."""
    v = sub.add_parser(
        "view",
        parents=[shared_options(force="replace FILE if it exists (a file only)", quiet=None)],
        help="write one HTML page that plays a saved trajectory in a browser (no server)",
        description="Write FILE.html, one self-contained page (no server, no network: the data "
        "is inside it) that plays a saved trajectory: cells coloured by kind and arrival, "
        "play/pause, a time slider, the speed, Sdf1 or C3a as the background, the step and "
        "the measures at that step. RUN is a run directory of `crestrl simulate "
        "--save-trajectories K` (its first saved episode, or --episode K), the output "
        "directory of `crestrl reproduce` with videos (the trajectory of one video, "
        "--video NAME; default the first), either's trajectories/ or videos/ folder, or a "
        "trajectory .npz.",
    )
    v.add_argument("run", metavar="RUN", type=Path, help="a run directory or a trajectory .npz")
    v.add_argument("--out", type=Path, required=True, help="the page to write: FILE.html")
    v.add_argument(
        "--episode",
        type=episode_index_type,
        default=None,
        metavar="K",
        help="the saved episode of a simulate run (default: the first saved)",
    )
    v.add_argument(
        "--video",
        default=None,
        metavar="NAME",
        help="the video of a reproduce output whose trajectory to show, e.g. S2_leaders_coa "
        "(default: the first)",
    )
    v.add_argument(
        "--stride",
        type=int_in(1, MAX_STRIDE),
        default=1,
        metavar="K",
        help="show every K-th frame and the last (default 1: every frame); for long "
        "trajectories, whose page would be too big",
    )
    v.add_argument(
        "--title", default=None, help="the page's heading (default: the run and episode)"
    )


def _config_of(path: Path) -> Any:
    """The config of a trajectory file: ``NAME.toml`` beside it (reproduce's videos), else the
    ``config.toml`` of the run whose ``trajectories/`` holds it (simulate); None if neither."""
    from crestrl.commands.runs import TRAJECTORY_DIR
    from crestrl.config import load_config

    beside = path.with_suffix(".toml")
    if beside.is_file():
        return load_config(beside)
    run_config = path.parent.parent / "config.toml"
    if path.parent.name == TRAJECTORY_DIR and run_config.is_file():
        return load_config(run_config)
    return None


def _source(path: Path) -> str:
    """How the page names its trajectory: relative to the output directory that holds it (the
    run of ``trajectories/`` or the reproduce output of ``videos/``), so that no folder of
    this machine, above that directory, is named; a file elsewhere by its own name."""
    from crestrl.commands.runs import TRAJECTORY_DIR

    folder = path.parent.name
    return f"{folder}/{path.name}" if folder in (TRAJECTORY_DIR, VIDEO_DIR) else path.name


def _named(folder: Path) -> dict[str, Path]:
    return {p.stem: p for p in sorted(folder.glob("*.npz")) if p.is_file()}


def find_trajectory(
    run: Path, *, episode: int | None = None, video: str | None = None
) -> tuple[Path, str]:
    """The trajectory file ``crestrl view`` shows for ``run`` and a title for it; every refusal
    is a :class:`CrestrlError` naming what was found instead."""
    from crestrl.commands.runs import TRAJECTORY_DIR, run_trajectory_files

    if not os.path.lexists(run):
        raise CrestrlError(f"{run} does not exist")
    if not run.is_dir():
        if episode is not None or video is not None:
            raise CrestrlError(f"--episode and --video choose inside a directory; {run} is a file")
        return run, run.stem
    saved = run_trajectory_files(run)
    videos_dir = run / VIDEO_DIR if (run / VIDEO_DIR).is_dir() else run
    named = {k: v for k, v in _named(videos_dir).items() if not k.startswith("episode_")}
    if saved and (video is None or not named):
        if video is not None:
            raise CrestrlError(f"--video chooses a video of a reproduce output; {run} is a run")
        k = next(iter(saved)) if episode is None else episode
        if k not in saved:
            raise CrestrlError(
                f"{run} has no trajectory of episode {k}; saved episodes: "
                f"{', '.join(map(str, saved))}"
            )
        name = (run.parent if run.name == TRAJECTORY_DIR else run).resolve().name
        return saved[k], f"{name}: episode {k}"
    if named:
        if episode is not None:
            raise CrestrlError(
                f"--episode chooses a saved episode of a simulate run; {run} holds the "
                "trajectories of videos: choose one with --video NAME"
            )
        pick = next(iter(named)) if video is None else video
        if pick not in named:
            raise CrestrlError(
                f"{videos_dir} has no trajectory of video {pick!r}; there are: {', '.join(named)}"
            )
        return named[pick], pick
    raise CrestrlError(
        f"{run} holds no trajectories: neither trajectories/episode_XXXX.npz (save some with "
        "`crestrl simulate ... --save-trajectories K`) nor videos/NAME.npz (`crestrl reproduce "
        "videos`)"
    )


def _check_out(out: Path, force: bool) -> None:
    """Before any work: ``out`` is an .html file that may be written (or replaced, --force)."""
    from crestrl.drawing.viewer import GENERATOR
    from crestrl.io.rundir import check_writable

    if out.suffix.lower() not in (".html", ".htm"):
        raise CrestrlError(f"--out {out}: the page must end in .html")
    if out.is_dir():
        raise CrestrlError(f"output {out} is a directory; give a file name ending in .html")
    if os.path.lexists(out):
        if not force:
            raise OutputExistsError(f"output file {out} already exists; pass --force to replace it")
        if out.is_symlink() or not out.is_file():
            raise CrestrlError(
                f"output {out} is not a regular file; --force replaces only a page crestrl wrote"
            )
        with open(out, "rb") as fh:
            head = fh.read(4096)
        if GENERATOR.encode() not in head:
            raise CrestrlError(
                f"output file {out} is not a page of `crestrl view` (no {GENERATOR} in it); "
                "--force replaces only those: choose another --out or remove it yourself"
            )
    check_writable(out)


def run(args: argparse.Namespace) -> int:
    """``crestrl view``: check ``args`` (one line, exit 2, before any work), then write."""
    from crestrl.commands.runs import load_trajectory_input
    from crestrl.drawing.viewer import frame_indices, viewer_html
    from crestrl.io.atomic import write_text

    _check_out(args.out, args.force)
    path, title = find_trajectory(args.run, episode=args.episode, video=args.video)
    traj = load_trajectory_input(path)
    page = viewer_html(
        traj,
        config=_config_of(path),
        stride=args.stride,
        title=args.title if args.title is not None else title,
        source=_source(path),
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    write_text(args.out, page)
    shown = len(frame_indices(traj.n_frames, args.stride))
    size = len(page.encode("utf-8")) / 2**20
    print(f"{shown} of {traj.n_frames} frames of {path} ({size:.1f} MB) -> {args.out}")
    return 0
