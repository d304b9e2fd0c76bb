"""The ``crestrl`` command line. It only parses arguments and calls the experiments.

Every user error is reported as one line on stderr with exit code 2 and no traceback, and is
detected before anything is written.
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NoReturn

from crestrl import __version__
from crestrl.errors import ConfigError, CrestrlError, escaped, shown

EXIT_USAGE = 2

#: Write errors the user can fix (disk full, read-only file system, permissions): one line.
_WRITE_ERRNOS = frozenset(
    {errno.ENOSPC, errno.EROFS, errno.EACCES, errno.EPERM, errno.EDQUOT, errno.EFBIG}
)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One line, as for every other user error (argparse prints usage too by default);
        # escaped, since argparse echoes unrecognized arguments as they were typed.
        self.exit(EXIT_USAGE, f"{self.prog}: error: {escaped(message)} (see --help)\n")


# Limits before work: every integer option has a maximum, checked while parsing, so that no
# number given on the command line sizes memory or time without bound (docs/guide/cli.md).
#: Most episodes of one simulation or evaluation (and the C3a/frame intervals, in frames).
MAX_EPISODES = 1_000_000
#: Largest seed: TOML integers are signed 64-bit, and the seed goes into config.toml.
MAX_SEED = 2**63 - 1
#: Most processes, Ray actors or training seeds one command starts.
MAX_JOBS = 1024
MAX_TRAIN_SEEDS = 100
#: Most seeds per sweep combination (the sweep's runs are limited too: sweep.MAX_SWEEP_RUNS).
MAX_SWEEP_SEEDS = 1000
#: Most env steps of the demo's training.
MAX_TRAIN_STEPS = 10**12
#: Video: playback rate, frame stride, panels per row (the pixels: video.MAX_PIXELS).
MAX_FPS, MAX_STRIDE, MAX_COLUMNS = 1000, 10_000_000, 100


def _int_in(low: int, high: int) -> Any:
    """An argparse type: an integer in ``low..high``, refused with a one-line message
    otherwise; its ``low`` and ``high`` are kept on it (for --help and the tests)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{shown(text)} is not an integer") from None
        if value < low:
            raise argparse.ArgumentTypeError(
                f"{value} must be at least 1" if low == 1 else f"{value} must be {low} or more"
            )
        if value > high:
            raise argparse.ArgumentTypeError(f"{value} must be at most {high}")
        return value

    parse.low, parse.high = low, high  # type: ignore[attr-defined]
    return parse


_seed = _int_in(0, MAX_SEED)
_episodes = _int_in(1, MAX_EPISODES)
_jobs = _int_in(1, MAX_JOBS)


def _episode_arg(text: str) -> int | str:
    """An argparse type: 'all' or an episode index >= 0."""
    return "all" if text == "all" else _episode_index(text)


_episode_index = _int_in(0, MAX_EPISODES)
_episode_arg.low, _episode_arg.high = 0, MAX_EPISODES  # type: ignore[attr-defined]


def _add_set_arg(p: argparse.ArgumentParser, example: str) -> None:
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help=f"override one config value (TOML syntax, bare words allowed); repeatable, e.g. "
        f"{example}",
    )


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "config",
        metavar="CONFIG",
        help="a scenario TOML file or a bundled scenario name (see `crestrl scenarios`)",
    )
    _add_set_arg(p, "--set c3a.enabled=true --set leaders.count=5")


_CONFIG_SEED = "root seed (default: the config's seed)"


def _add_ray_args(p: argparse.ArgumentParser, *, listen: bool) -> None:
    p.add_argument(
        "--address",
        default=None,
        metavar="HOST:PORT",
        help="run on the Ray cluster started with `ray start --head` there (default: an "
        "embedded Ray on this machine, listening on 127.0.0.1 only). What that cluster "
        "exposes is set by its `ray start`, not by crestrl: Ray binds every interface of its "
        "nodes, and whoever reaches them with the cluster's token (RAY_AUTH_MODE=token, Ray's "
        "default, sent unencrypted; none if the cluster disabled it) runs code there; see "
        "docs/distributed.md",
    )
    if listen:
        p.add_argument(
            "--listen",
            default=None,
            metavar="ADDR",
            help="start the embedded Ray with node address ADDR, an IP address of this machine, "
            "so other machines can join it with `ray start --address ADDR:PORT`. Ray then binds "
            "its servers (GCS, raylet, object manager, workers) on every interface of this "
            "machine, not on ADDR alone; they check only Ray's token (unencrypted), and whoever "
            "reaches them with it runs code as you. Refused without "
            "--listen-all-interfaces-i-understand, except for ADDR 127.0.0.1 (Ray keeps that "
            "on the loopback)",
        )
        p.add_argument(
            "--listen-all-interfaces-i-understand",
            dest="listen_all_interfaces",
            action="store_true",
            help="confirm --listen ADDR, knowing that Ray binds every interface, not ADDR",
        )


def _shared(
    *,
    force: str,
    quiet: str | None = "no progress bar",
    seed: tuple[int | None, str] | None = None,
) -> _Parser:
    """A parent parser with the options most commands share: ``--force`` (with what it
    replaces), ``--quiet`` unless None, and ``--seed`` as ``(default, help)`` when given."""
    p = _Parser(add_help=False)
    if seed is not None:
        p.add_argument("--seed", type=_seed, default=seed[0], help=seed[1])
    p.add_argument("--force", action="store_true", help=force)
    if quiet is not None:
        p.add_argument("--quiet", action="store_true", help=quiet)
    return p


def _add_pretrained_args(p: argparse.ArgumentParser, metavar: str | None, text: str) -> None:
    if metavar is None:
        p.add_argument("--pretrained", action="store_true", help=text)
    else:
        p.add_argument("--pretrained", metavar=metavar, default=None, help=text)
    p.add_argument(
        "--pretrained-dir",
        type=Path,
        default=None,
        metavar="SET",
        help="a pretrained set made by `crestrl export-pretrained` instead of the shipped one",
    )


def _pretrained_set(args: argparse.Namespace) -> Any:
    from crestrl.reproduce.pretrained import PACKAGE_SET, load_set

    path = args.pretrained_dir if args.pretrained_dir is not None else PACKAGE_SET
    return load_set(path)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every ``crestrl`` subcommand."""
    from crestrl.bench import SECTIONS
    from crestrl.drawing.video import MAX_PIXELS
    from crestrl.reproduce.planning import BUDGETS, STAGES, TARGETS

    parser = _Parser(
        prog="crestrl",
        description="Collective neural crest cell migration: particle dynamics, diffusing "
        "chemicals and reinforcement learning (Zhang, Chai, Sun & Lykotrafitis).",
    )
    parser.add_argument("--version", action="version", version=f"crestrl {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    sim = sub.add_parser(
        "simulate",
        parents=[
            _shared(
                force="replace OUT if it exists (only once the run is done)",
                seed=(None, _CONFIG_SEED),
            )
        ],
        help="run a rule-based policy for many episodes and write arrivals and trajectories",
        description="Run the agent-based model (or a random policy) on a scenario. Writes "
        "OUT/config.toml (resolved, with the seed), OUT/run.json, OUT/summary.json, "
        "OUT/arrivals.csv and, for the first K episodes, OUT/trajectories/episode_XXXX.npz "
        "and .extxyz (OVITO/ASE).",
    )
    _add_config_args(sim)
    sim.add_argument(
        "--policy",
        choices=("gradient", "random"),
        default="gradient",
        help="gradient: the agent-based model (paper's theoretical solution); random: uniform "
        "random directions (default: gradient)",
    )
    sim.add_argument(
        "--episodes", type=_episodes, default=100, help="number of episodes (default 100)"
    )
    sim.add_argument("--out", type=Path, required=True, help="output directory (must not exist)")
    sim.add_argument(
        "--save-trajectories",
        type=_int_in(0, MAX_EPISODES),
        default=0,
        metavar="K",
        help="save full trajectories of the first K episodes (default 0)",
    )
    sim.add_argument(
        "--c3a-every",
        type=_int_in(0, MAX_EPISODES),
        default=0,
        metavar="K",
        help="store the C3a field in the saved trajectories every K frames, for videos "
        "(0 = none, default; 51 x 51 nodes, about 10 KB a stored frame)",
    )

    tr = sub.add_parser(
        "train",
        parents=[_shared(force="replace an existing run directory", seed=(None, _CONFIG_SEED))],
        help="train DDPG agents on a scenario (checkpoints, CSV and TensorBoard logs)",
        description="Train one DDPG learner per cell type. RUN receives config.toml, run.json, "
        "progress.csv, episodes.csv, tb/ (TensorBoard), checkpoint/ (every "
        "train.checkpoint_every episodes, enough to continue exactly) and final/. "
        "`crestrl train --resume RUN` continues a killed run from its last checkpoint.",
    )
    tr.add_argument(
        "config",
        metavar="CONFIG",
        nargs="?",
        help="a scenario TOML file or a bundled name (e.g. single_leader); omit with --resume",
    )
    _add_set_arg(tr, "--set train.total_env_steps=200000")
    tr.add_argument("--out", type=Path, help="run directory to create")
    tr.add_argument("--resume", type=Path, metavar="RUN", help="continue RUN from its checkpoint")
    tr.add_argument(
        "--rollout-workers",
        type=_jobs,
        default=None,
        metavar="N",
        help="collect transitions with N Ray actors, each stepping train.n_worlds worlds with "
        "the latest actor weights, while this process learns (needs the 'ray' extra)",
    )
    tr.add_argument(
        "--deterministic",
        action="store_true",
        help="with --rollout-workers: rounds in lock step, so the same seed and N give the "
        "same run (slower: the learner waits for every worker)",
    )
    _add_ray_args(tr, listen=False)

    ev = sub.add_parser(
        "evaluate",
        parents=[
            _shared(force="replace an existing OUT", seed=(2020, "seed of the starts (2020)"))
        ],
        help="evaluate a trained run against the agent-based model (Fig. 4 and S1)",
        description="Evaluate RUN's final networks: direction error against the Sdf1 gradient "
        "on a 20 x 20 grid, and arrival steps of the learned policy and of the agent-based "
        "model from the same starts (two-sided Mann-Whitney U). Writes OUT/summary.json, "
        "OUT/arrivals.csv, OUT/directions.csv and the figures (default OUT: RUN/eval).",
    )
    ev.add_argument(
        "run",
        metavar="RUN",
        type=Path,
        nargs="?",
        help="a run directory made by crestrl train (or an exported actor directory)",
    )
    ev.add_argument("--episodes", type=_episodes, default=10000, help="episodes (10000)")
    ev.add_argument("--out", type=Path, default=None, help="output directory (RUN/eval)")
    _add_pretrained_args(
        ev,
        "STAGE",
        "evaluate the shipped actors of STAGE (e.g. single_leader, "
        "or seed1/leaders_coa) instead of RUN; needs --out",
    )

    sw = sub.add_parser(
        "sweep",
        parents=[
            _shared(
                force="start over: delete what DIR holds (finished runs included)",
                seed=(None, "root seed the run seeds are spawned from (default: the config's)"),
            )
        ],
        help="train and evaluate every combination of a grid of config values, K seeds each",
        description="Train and evaluate CONFIG for every combination of the --grid values, "
        "with K seeds each (spawned from the root seed with numpy's SeedSequence). Each run is "
        "a normal run directory DIR/runs/cCCC_sSS with its resolved config and evaluation; "
        "DIR/sweep.csv has one row per run, DIR/sweep.md the mean and spread over seeds and "
        "DIR/sweep.png each metric against each swept key. Running the same command again "
        "(or --resume) continues a killed sweep without redoing finished runs. See "
        "docs/distributed.md.",
    )
    sw.add_argument(
        "config",
        metavar="CONFIG",
        nargs="?",
        help="a scenario TOML file or a bundled scenario name; omit with --resume",
    )
    _add_set_arg(sw, "--set train.total_env_steps=200000")
    sw.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="SECTION.KEY=V1,V2,...",
        help="values of one config key to sweep (TOML syntax, bare words allowed); repeatable, "
        "every combination runs, e.g. --grid leaders.w_local=0,0.5,1",
    )
    sw.add_argument(
        "--seeds",
        type=_int_in(1, MAX_SWEEP_SEEDS),
        default=1,
        metavar="K",
        help="seeds per combination (1)",
    )
    sw.add_argument("--out", type=Path, required=True, metavar="DIR", help="sweep directory")
    sw.add_argument(
        "--resume",
        action="store_true",
        help="continue the sweep in DIR (CONFIG and --grid may then be left out)",
    )
    sw.add_argument(
        "--eval-episodes",
        type=_episodes,
        default=1000,
        help="evaluation episodes of every run (1000)",
    )
    sw.add_argument(
        "--eval-seed", type=_seed, default=2020, help="seed of the evaluation starts (2020)"
    )
    sw.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="local: a pool of --jobs processes (default); ray: Ray Tune trials on an embedded "
        "Ray or on the cluster at --address (needs the 'ray' extra)",
    )
    sw.add_argument(
        "--jobs",
        type=_jobs,
        default=None,
        metavar="N",
        help="runs at once with --executor local (default: the CPUs / the CPUs a run uses)",
    )
    _add_ray_args(sw, listen=True)

    from crestrl.commands.map import add_parser as add_map_parser

    add_map_parser(
        sub,
        _shared(
            force="start over: delete what DIR holds (finished points included)",
            seed=(None, "root seed of the starts and the design (default: the config's)"),
        ),
    )

    demo = sub.add_parser(
        "demo",
        parents=[
            _shared(
                force="replace OUT if it exists",
                quiet="no progress bars",
                seed=(0, "root seed (default 0)"),
            )
        ],
        help="the main job of `make demo`: baseline, DDPG training and evaluation",
        description="Simulate the agent-based model (single_leader, and leaders_cil / "
        "leaders_coa from one start) with a figure, then train DDPG on single_leader for "
        "--train-steps env steps and evaluate it against the agent-based model (Fig. 4, S1).",
    )
    demo.add_argument("--out", type=Path, default=Path("runs/demo"), help="output directory")
    demo.add_argument("--episodes", type=_episodes, default=200, help="episodes (default 200)")
    demo.add_argument(
        "--train-steps",
        type=_int_in(1, MAX_TRAIN_STEPS),
        default=3_000_000,
        help="DDPG training budget in env steps (default 3,000,000: a few minutes)",
    )
    demo.add_argument(
        "--eval-episodes", type=_episodes, default=2000, help="evaluation episodes (2000)"
    )

    ren = sub.add_parser(
        "render",
        parents=[_shared(force="replace FILE if it exists")],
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
        type=_episode_arg,
        default=[],
        metavar="K",
        help="episode of a run directory to render (repeatable; 'all' for every saved one; "
        "default: the first saved)",
    )
    ren.add_argument("--fps", type=_int_in(1, MAX_FPS), default=30, help="frames per second (30)")
    ren.add_argument(
        "--stride",
        type=_int_in(1, MAX_STRIDE),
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
        type=_int_in(64, MAX_PIXELS),
        default=480,
        help=f"side of each box in pixels (480; at most {MAX_PIXELS})",
    )
    ren.add_argument(
        "--columns",
        type=_int_in(1, MAX_COLUMNS),
        default=None,
        help="panels per row (default: one row)",
    )

    rep = sub.add_parser(
        "reproduce",
        parents=[
            _shared(
                force="write into an existing DIR (finished stages there with the same config "
                "are reused)",
                quiet=None,
                seed=(2024, "root seed (default 2024)"),
            )
        ],
        help="train, evaluate and report the paper's figures and claims (Fig. 4, S1, 5, 6, videos)",
        description="Train the runs the chosen figures need (3.1 networks -> 3.2; 3.3 leaders, "
        "then followers), evaluate the learned policies and the agent-based model on the same "
        "starts, and write DIR/report.md and DIR/report.json (every paper claim with our "
        "numbers, the test and whether it holds), each figure as PNG with its numbers as "
        "CSV/JSON beside it, and the videos. Each learned stage is trained from --train-seeds "
        "seeds (runs in DIR/runs/seed{i}/); target budget trains the collective stages again at "
        "2x and 4x (DIR/runs/budget{m}x/). --budget quick or tiny uses small budgets (minutes); "
        "--pretrained evaluates shipped agents without training.",
    )
    rep.add_argument(
        "targets",
        nargs="+",
        choices=(*TARGETS, "all"),
        metavar="TARGET",
        help=f"{', '.join(TARGETS)} or all",
    )
    rep.add_argument("--out", type=Path, required=True, help="output directory")
    rep.add_argument(
        "--budget",
        choices=tuple(BUDGETS),
        default=None,
        help="training and evaluation budgets: full (default; hours), quick (minutes), tiny "
        "(a smoke run of every code path)",
    )
    rep.add_argument("--quick", action="store_true", help="the same as --budget quick")
    rep.add_argument(
        "--train-seeds",
        type=_int_in(1, MAX_TRAIN_SEEDS),
        default=None,
        metavar="K",
        help="train each learned stage from K independent seeds (default 3 for the full "
        "budget, 1 for quick and tiny); a learned claim holds when it holds for every seed",
    )
    _add_pretrained_args(
        rep,
        None,
        "evaluate the shipped trained agents (every stage, "
        "seed and budget-study run) instead of training",
    )
    rep.add_argument(
        "--executor",
        choices=("local", "ray"),
        default=None,
        help="train the stages on a pool of --jobs processes (local) or on Ray (needs the "
        "'ray' extra), independent stages and seeds at once (default: one after another here)",
    )
    rep.add_argument(
        "--jobs",
        type=_jobs,
        default=None,
        metavar="N",
        help="stages trained at once with --executor local (default: the CPUs)",
    )
    _add_ray_args(rep, listen=True)
    rep.add_argument(
        "--runs",
        action="append",
        default=[],
        metavar="STAGE=RUN",
        help="reuse a finished training run for a stage (repeatable), e.g. "
        f"--runs single_leader=runs/sl_seed0; stages: {', '.join(STAGES)}",
    )
    rep.add_argument(
        "--rule-only",
        action="store_true",
        help="evaluate only the agent-based model (no training; not for fig4/figS1)",
    )

    exp = sub.add_parser(
        "export-pretrained",
        parents=[_shared(force="replace an existing set in OUT", quiet=None)],
        help="export the trained actors of a reproduce output as a pretrained set",
        description="Write the actors of every training run of DIR (the output of `crestrl "
        "reproduce`: every stage, training seed and budget-study run its report.json names) "
        "as small .npz files with their resolved configs, training budgets and sha256 "
        "manifests, into OUT (default: the set shipped with the package, "
        "crestrl/pretrained/agents). `crestrl evaluate --pretrained STAGE` and `crestrl "
        "reproduce --pretrained` evaluate them without training.",
    )
    exp.add_argument("dir", metavar="DIR", type=Path, help="output directory of crestrl reproduce")
    exp.add_argument("--out", type=Path, default=None, help="the set to write")

    bench = sub.add_parser(
        "bench",
        parents=[_shared(force="replace OUT if it exists", quiet="no progress lines")],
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

    scen = sub.add_parser("scenarios", help="list the bundled scenarios")
    scen.add_argument("--show", metavar="NAME", help="print one scenario's resolved config")
    return parser


def _check_out(out: Path, force: bool, *, hold: bool = False) -> None:
    """Before any work: ``out`` may be replaced (or ``force``), and can be created and written.

    ``hold``: also lock ``out`` until the process exits (for commands that work before they stage).
    """
    from crestrl.io.rundir import check_can_write, check_writable

    check_writable(out)  # first: its message names why out cannot be made, before any lock
    check_can_write(out, force, hold=hold)


def _cmd_simulate(args: argparse.Namespace) -> int:
    from crestrl.commands.runs import write_simulation
    from crestrl.config import check_memory, load_config
    from crestrl.experiments.simulate import DEFAULT_BATCH

    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    config = load_config(args.config, overrides)
    if args.save_trajectories > args.episodes:
        raise CrestrlError(
            f"--save-trajectories {args.save_trajectories} exceeds --episodes {args.episodes}"
        )
    if args.c3a_every and not args.save_trajectories:
        raise CrestrlError("--c3a-every needs --save-trajectories K (it stores into them)")
    if args.c3a_every and not config.c3a.enabled:
        raise CrestrlError(
            f"--c3a-every: scenario {config.scenario.name!r} has no C3a field (c3a.enabled = false)"
        )
    check_memory(
        config,
        f"simulate --episodes {args.episodes}",
        worlds=min(DEFAULT_BATCH, args.episodes),
        episodes=args.episodes,
        saved_trajectories=args.save_trajectories,
    )
    _check_out(args.out, args.force)
    summary = write_simulation(
        config,
        policy=args.policy,
        episodes=args.episodes,
        out=args.out,
        save_trajectories=args.save_trajectories,
        c3a_every=args.c3a_every,
        force=args.force,
        progress=not args.quiet,
        command=_command_line(),
    )
    mean = summary["mean_arrival_steps"]
    mean_text = f"{mean:.2f}" if isinstance(mean, float) else "n/a"
    print(
        f"{summary['episodes']} episodes of {config.scenario.name} ({args.policy}): mean arrival "
        f"{mean_text} steps, arrived fraction {summary['arrived_fraction']:.3f} -> {args.out}"
    )
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from crestrl.commands.runs import train_command

    distributed = args.rollout_workers is not None
    if not distributed and (args.address is not None or args.deterministic):
        raise CrestrlError("--address and --deterministic are options of --rollout-workers N")
    if args.resume is not None:
        if args.config or args.out or args.overrides or args.seed is not None or args.force:
            raise CrestrlError(
                "--resume RUN takes no CONFIG, --out, --set, --seed or --force: the run's own "
                "config.toml is used"
            )
        if distributed:
            raise CrestrlError(
                "--resume continues a run in this process; --rollout-workers starts new runs only"
            )
        return train_command(None, args.resume, resume=True, progress=not args.quiet)
    if distributed:
        from crestrl.experiments.executors import require_ray

        require_ray("--rollout-workers")
    if not args.config or args.out is None:
        raise CrestrlError("train needs CONFIG and --out RUN (or --resume RUN)")
    from crestrl.config import check_memory, load_config

    overrides = list(args.overrides)
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    config = load_config(args.config, overrides)
    check_memory(config, "train", worlds=config.train.n_worlds, training=True)
    _check_out(args.out, args.force)
    if distributed:
        from crestrl.commands.runs import distributed_train_command

        return distributed_train_command(
            config,
            args.out,
            workers=args.rollout_workers,
            address=args.address,
            deterministic=args.deterministic,
            force=args.force,
            progress=not args.quiet,
            command=_command_line(),
        )
    return train_command(
        config, args.out, force=args.force, progress=not args.quiet, command=_command_line()
    )


def _cmd_sweep(args: argparse.Namespace) -> int:
    from crestrl.commands.runs import sweep_command
    from crestrl.config import load_config
    from crestrl.experiments.executors import available_cpus, make_executor
    from crestrl.experiments.sweep import make_spec, plan_sweep, prepare_out

    spec = None
    if args.config is None:
        if not args.resume:
            raise CrestrlError("sweep needs CONFIG and --grid KEY=V1,V2,... (or --resume)")
        if args.grid or args.overrides or args.seed is not None:
            raise CrestrlError("--resume without CONFIG takes no --grid, --set or --seed")
    else:
        overrides = list(args.overrides)
        if args.seed is not None:
            overrides.append(f"seed={args.seed}")
        spec = make_spec(
            load_config(args.config, overrides),
            args.grid,
            seeds=args.seeds,
            eval_episodes=args.eval_episodes,
            eval_seed=args.eval_seed,
            source=str(args.config),
        )
        plan_sweep(spec)  # every combination validated before DIR is looked at
    jobs = args.jobs
    if args.executor == "ray" or args.jobs is not None:
        executor = make_executor(
            args.executor,
            jobs=jobs,
            address=args.address,
            listen=args.listen,
            all_interfaces=args.listen_all_interfaces,
        )
    spec = prepare_out(args.out, spec, force=args.force, resume=args.resume)
    if args.executor == "local" and jobs is None:
        # as many runs at once as the CPUs hold, each with the CPUs its config uses
        jobs = max(1, available_cpus() // max(t.cpus for t in plan_sweep(spec)))
    executor = make_executor(
        args.executor,
        jobs=jobs,
        address=args.address,
        listen=args.listen,
        all_interfaces=args.listen_all_interfaces,
    )
    return sweep_command(spec, args.out, executor, force=args.force, progress=not args.quiet)


def _cmd_map(args: argparse.Namespace) -> int:
    from crestrl.commands.map import map_command

    return map_command(args)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from crestrl.commands.runs import evaluate_command
    from crestrl.config import check_memory, load_config
    from crestrl.experiments.simulate import DEFAULT_BATCH

    if args.pretrained_dir is not None and args.pretrained is None:
        raise CrestrlError("--pretrained-dir needs --pretrained STAGE")
    if (args.run is None) == (args.pretrained is None):
        raise CrestrlError("evaluate needs RUN or --pretrained STAGE (one of them)")
    if args.pretrained is not None:
        if args.out is None:
            raise CrestrlError("--pretrained needs --out (the shipped actors are read-only)")
        args.run = _pretrained_set(args).run(args.pretrained)
    out = args.out = args.out if args.out is not None else args.run / "eval"
    if not (args.run / "config.toml").is_file():
        raise CrestrlError(f"{args.run} is not a run directory (no config.toml)")
    # The learned policy and the agent-based model each run every episode.
    check_memory(
        load_config(args.run / "config.toml"),
        f"evaluate --episodes {args.episodes}",
        worlds=min(DEFAULT_BATCH, args.episodes),
        episodes=2 * args.episodes,
    )
    _check_out(out, args.force)
    return evaluate_command(
        args.run,
        out,
        episodes=args.episodes,
        seed=args.seed,
        force=args.force,
        progress=not args.quiet,
    )


def _cmd_demo(args: argparse.Namespace) -> int:
    from crestrl.commands.demo import run_demo
    from crestrl.config import check_memory, load_config
    from crestrl.experiments.simulate import DEFAULT_BATCH

    episodes = max(args.episodes, 2 * args.eval_episodes)
    check_memory(
        load_config("single_leader"),
        "demo",
        worlds=min(DEFAULT_BATCH, episodes),
        episodes=episodes,
        training=True,
    )
    _check_out(args.out, args.force, hold=True)
    run_demo(
        args.out,
        episodes=args.episodes,
        seed=args.seed,
        force=args.force,
        train_steps=args.train_steps,
        eval_episodes=args.eval_episodes,
        progress=not args.quiet,
    )
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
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


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from crestrl.io.rundir import check_writable
    from crestrl.reproduce import parse_runs, reproduce

    runs = parse_runs(args.runs)
    check_writable(args.out)
    targets = list(args.targets)
    if args.rule_only and any(t in ("fig4", "figS1", "all") for t in targets):
        raise ConfigError("--rule-only has nothing to show for fig4/figS1 (they are learned)")
    if args.quick and args.budget not in (None, "quick"):
        raise ConfigError(f"--quick and --budget {args.budget} exclude each other")
    pretrained = args.pretrained or args.pretrained_dir is not None
    if pretrained and args.rule_only:
        raise ConfigError("--pretrained and --rule-only exclude each other")
    pset = _pretrained_set(args) if pretrained else None
    executor = None
    ray_options = (args.jobs, args.address, args.listen, args.listen_all_interfaces)
    if args.executor is None and ray_options != (None, None, None, False):
        raise ConfigError("--jobs, --address and --listen need --executor local or ray")
    if args.executor is not None:
        from crestrl.experiments.executors import make_executor

        executor = make_executor(
            args.executor,
            jobs=args.jobs,
            address=args.address,
            listen=args.listen,
            all_interfaces=args.listen_all_interfaces,
        )
    report = reproduce(
        targets,
        args.out,
        budget="quick" if args.quick else (args.budget or "full"),
        runs=runs,
        seed=args.seed,
        force=args.force,
        learned=not args.rule_only,
        train_seeds=args.train_seeds,
        pretrained=pset,
        executor=executor,
    )
    failed = [c for c in report["claims"] if c["holds"] is False]
    print(
        f"{len(report['claims'])} claims measured, {len(failed)} do not hold; report: "
        f"{args.out / 'report.md'}"
    )
    return 0


def _cmd_export_pretrained(args: argparse.Namespace) -> int:
    from crestrl.reproduce.pretrained import PACKAGE_SET, export_set

    out = args.out if args.out is not None else PACKAGE_SET
    _check_out(out, args.force)
    pset = export_set(args.dir, out, force=args.force)
    print(
        f"exported {len(set(pset.runs.values()))} runs ({len(pset.train_seeds)} training "
        f"seed(s), budget {pset.budget}) to {out}"
    )
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from crestrl.bench import SECTIONS, write_bench

    if args.quick and args.smoke:
        raise CrestrlError("--quick and --smoke exclude each other")
    for name in args.only:
        if name not in SECTIONS:
            raise CrestrlError(f"--only {name!r}: expected one of {', '.join(SECTIONS)}")
    _check_out(args.out, args.force)
    level = "smoke" if args.smoke else "quick" if args.quick else "full"
    result = write_bench(
        args.out,
        level,
        only=args.only or None,
        force=args.force,
        progress=not args.quiet,
        command=_command_line(),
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


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from crestrl.config import bundled_scenarios, load_config

    if args.show:
        print(load_config(args.show).to_toml(), end="")
        return 0
    names = bundled_scenarios()
    width = max(len(n) for n in names)
    for name in names:
        cfg = load_config(name)
        print(f"{name:{width}s}  {cfg.scenario.description}")
    return 0


def _command_line() -> list[str]:
    return ["crestrl", *sys.argv[1:]]


COMMANDS: dict[str, Any] = {
    "simulate": _cmd_simulate,
    "train": _cmd_train,
    "evaluate": _cmd_evaluate,
    "sweep": _cmd_sweep,
    "map": _cmd_map,
    "demo": _cmd_demo,
    "render": _cmd_render,
    "reproduce": _cmd_reproduce,
    "export-pretrained": _cmd_export_pretrained,
    "bench": _cmd_bench,
    "scenarios": _cmd_scenarios,
}


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``crestrl`` with ``argv``; returns the exit code (2 with one line on stderr for a user
    error).
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(COMMANDS[args.command](args))
    except CrestrlError as exc:
        # Escaped: a message may quote a path or value the user gave, and stays one line.
        print(f"crestrl: error: {escaped(str(exc))}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        if exc.errno not in _WRITE_ERRNOS:
            raise
        # Staged outputs are removed on the way out, so the previous output is still intact.
        # A failed write() names no file; the command's output is then the one to name.
        where = exc.filename if exc.filename is not None else getattr(args, "out", None)
        where = where if where is not None else "the output"
        print(
            f"crestrl: error: {escaped(f'cannot write {where}: {exc.strerror or exc}')}",
            file=sys.stderr,
        )
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("crestrl: interrupted; nothing was moved into the output directory", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `crestrl scenarios | head`: the reader left early
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
