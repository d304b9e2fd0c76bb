"""``crestrl map``: the agent-based claims of 3.2 and 3.3 over a space-filling design.

:func:`add_parser` builds the subcommand's options, :func:`run` checks them (one line,
exit 2, before any work) and runs :func:`crestrl.reproduce.mapping.run_map`.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crestrl.commands.common import study_numerics
from crestrl.errors import CrestrlError

__all__ = ["add_parser", "run"]


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def _indices(text: str) -> list[int]:
    try:
        out = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected point numbers I,J,...") from None
    if not out:
        raise argparse.ArgumentTypeError(f"{text!r}: expected point numbers I,J,...")
    return out


def add_parser(sub: Any) -> argparse.ArgumentParser:
    """Add ``map`` to the subparsers ``sub``."""
    from crestrl.cli import shared_options
    from crestrl.reproduce.mapping import DESIGNS, MAX_POINTS

    shared = shared_options(
        force="start over: delete what DIR holds (finished points included)",
        seed=(None, "root seed of the starts and the design (default: the config's)"),
    )
    p: argparse.ArgumentParser = sub.add_parser(
        "map",
        parents=[shared],
        help="decide the agent-based claims of 3.2 and 3.3 over a space-filling design of "
        "config values, with global sensitivity",
        description="Run the agent-based model at every point of a space-filling design of "
        "the --param values (K shared starts per point) and decide there every claim of 3.2 "
        "(a config with leaders only and C3a on, against its no-CoA pair) or 3.3 (a config with "
        "followers, with and without its leaders). Writes DIR/map.csv (one row per point), "
        "DIR/sensitivity.csv (SALib), DIR/figures/<claim>.png (verdicts over the two most "
        "influential values) and DIR/map.md. Running the same command again (or --resume) "
        "continues a killed map. See docs/guide/map.md.",
    )
    p.add_argument(
        "config",
        metavar="CONFIG",
        nargs="?",
        help="a scenario TOML file or a bundled scenario name; omit with --resume",
    )
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value of every point (TOML syntax, bare words allowed); "
        "repeatable, e.g. --set c3a.scheme=window",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=LO:HI[:log]|KEY=A,B",
        help="one mapped key: a range (log-scaled with :log; integer keys rounded) or "
        "choices; repeatable, e.g. --param leaders.w_local=0:1 --param c3a.decay=0.01:1:log",
    )
    p.add_argument(
        "--points",
        type=_count,
        default=64,
        metavar="N",
        help=f"points of the design (64; saltelli: N (D + 2) points; at most {MAX_POINTS})",
    )
    p.add_argument(
        "--starts", type=_count, default=8, metavar="K", help="starts per point, shared (8)"
    )
    p.add_argument(
        "--design",
        choices=DESIGNS,
        default="sobol",
        help="sobol: scrambled Sobol points (default; N a power of two); lhs: a Latin "
        "hypercube; saltelli: SALib's scheme for Sobol total-order indices",
    )
    p.add_argument(
        "--control-steps",
        type=_count,
        default=None,
        metavar="T",
        help="3.3: compare the followers with and without leaders at step T (default: the "
        "config's episode.max_steps)",
    )
    p.add_argument(
        "--confirm",
        type=_indices,
        action="append",
        default=[],
        metavar="I,J,...",
        help="also rerun these points on the paper's C3a fields into DIR/confirm/ "
        "(DIR/confirm.csv; map.md compares the verdicts)",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="map directory (with --summarize --from MAP: where the summary goes)",
    )
    p.add_argument(
        "--summarize",
        action="store_true",
        help="write map.csv, sensitivity.csv, the figures and map.md from the points finished "
        "so far (of an unfinished map too; each says how many of how many) into --out DIR, "
        "or, with --from MAP, of the map in MAP into DIR (MAP may be running); runs no point",
    )
    p.add_argument(
        "--page",
        type=Path,
        default=None,
        metavar="PAGE",
        help="write the page 'Where the paper's claims hold' (PAGE.md and its figures in the "
        "folder PAGE without .md) from the maps of --from; runs no point",
    )
    p.add_argument(
        "--from",
        dest="sources",
        type=Path,
        action="append",
        default=[],
        metavar="MAP",
        help="a map directory to read: one with --summarize, one or more with --page",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the map in DIR (CONFIG and --param may then be left out)",
    )
    p.add_argument(
        "--executor",
        choices=("local", "ray"),
        default="local",
        help="local: a pool of --jobs processes (default); ray: Ray Tune trials on an embedded "
        "Ray or on the cluster at --address (needs the 'ray' extra)",
    )
    p.add_argument(
        "--jobs",
        type=_count,
        default=None,
        metavar="N",
        help="points at once with --executor local (default: the CPUs / the CPUs a point uses)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="HOST:PORT",
        help="run on the Ray cluster started with `ray start --head` there",
    )
    p.add_argument(
        "--listen",
        default=None,
        metavar="ADDR",
        help="start the embedded Ray with this machine's address ADDR so other machines can "
        "join it (unauthenticated)",
    )
    return p


def _only(args: argparse.Namespace, mode: str) -> None:
    """Refuse (one line) the options that run points beside --summarize or --page."""
    given = [
        name
        for name, on in (
            ("CONFIG", args.config is not None),
            ("--param", bool(args.param)),
            ("--set", bool(args.overrides)),
            ("--seed", args.seed is not None),
            ("--resume", args.resume),
            ("--confirm", bool(args.confirm)),
        )
        if on
    ]
    if given:
        raise CrestrlError(f"{mode} runs no point; it takes no {', '.join(given)}")


def _summarize(args: argparse.Namespace) -> int:
    from crestrl.reproduce.mapping import require_salib, summarize_map

    _only(args, "--summarize")
    if args.page is not None:
        raise CrestrlError("give --summarize or --page, not both")
    if len(args.sources) > 1:
        raise CrestrlError("--summarize reads one map: give --from MAP once")
    if args.out is None:
        raise CrestrlError("--summarize needs --out DIR (the map, or with --from MAP the summary)")
    require_salib()
    source = args.sources[0] if args.sources else args.out
    target = args.out if args.sources else None
    done, total, written = summarize_map(source, target, force=args.force)
    where = args.out / "map.md"
    print(f"map: summary of {done} of {total} points ({len(written)} files) -> {where}")
    return 0


def _page(args: argparse.Namespace) -> int:
    from crestrl.reproduce.claims_page import write_page
    from crestrl.reproduce.mapping import require_salib

    _only(args, "--page")
    if not args.sources:
        raise CrestrlError("--page needs the maps it rests on: --from MAP (repeatable)")
    if args.out is not None:
        raise CrestrlError("--page writes PAGE and its figures beside it; it takes no --out")
    require_salib()
    written = write_page(args.page, args.sources, force=args.force)
    print(f"page: {written[0]} ({len(written) - 1} figures)")
    return 0


def run(args: argparse.Namespace) -> int:
    """``crestrl map``: check everything, then run the map's missing points into DIR (or,
    with ``--summarize`` / ``--page``, write the outputs of points finished before)."""
    from tqdm import tqdm

    from crestrl.config import load_config
    from crestrl.experiments.executors import LocalExecutor, available_cpus, make_executor
    from crestrl.reproduce.mapping import (
        check_confirm,
        make_map_spec,
        plan_map,
        prepare_map_out,
        require_salib,
        run_map,
    )

    if args.summarize:
        return _summarize(args)
    if args.page is not None:
        return _page(args)
    if args.sources:
        raise CrestrlError("--from MAP goes with --summarize or --page")
    if args.out is None:
        raise CrestrlError("map needs --out DIR")
    require_salib()
    confirm = [i for group in args.confirm for i in group]
    spec = None
    if args.config is None:
        if not args.resume:
            raise CrestrlError("map needs CONFIG and --param KEY=LO:HI (or --resume)")
        if args.param or args.overrides or args.seed is not None:
            raise CrestrlError("--resume without CONFIG takes no --param, --set or --seed")
    else:
        overrides = list(args.overrides)
        if args.seed is not None:
            overrides.append(f"seed={args.seed}")
        spec = make_map_spec(
            load_config(args.config, overrides),
            args.param,
            points=args.points,
            starts=args.starts,
            design=args.design,
            control_steps=args.control_steps,
            source=str(args.config),
        )
        plan_map(spec)  # every point validated before DIR is looked at
        check_confirm(spec, confirm)
    study_numerics(spec, args.out, "map.json", args, f"map into {args.out}")
    # Built once, before DIR is looked at: its options are checked here.
    executor = make_executor(
        args.executor, jobs=args.jobs, address=args.address, listen=args.listen
    )
    spec = prepare_map_out(args.out, spec, force=args.force, resume=args.resume)
    check_confirm(spec, confirm)
    if isinstance(executor, LocalExecutor) and args.jobs is None:
        executor.jobs = max(1, available_cpus() // max(p.cpus for p in plan_map(spec)))
    bar: list[Any] = []

    def start(total: int, skipped: int) -> None:
        from crestrl.experiments.executors import describe

        where = describe(executor)
        extra = f" + {len(set(confirm))} on the paper's fields" if confirm else ""
        print(
            f"map: {spec.total} points{extra} ({spec.design}, {len(spec.axes)} axes, "
            f"{spec.starts} starts each); {skipped} finished before (skipped), "
            f"{total - skipped} to run ({where})"
        )
        bar.append(tqdm(total=total - skipped, desc="map", unit="pt", disable=args.quiet))

    try:
        outcome = run_map(
            spec,
            args.out,
            executor,
            force=args.force,
            confirm=confirm,
            on_done=lambda result: bar[0].update(1),
            on_start=start,
        )
    finally:
        for b in bar:
            b.close()
    print(
        f"{outcome.ran} points done in {outcome.seconds:.1f} s, {outcome.skipped} finished "
        f"before -> {args.out / 'map.md'}"
    )
    return 0
