"""``crestrl reproduce``: the paper's figures and claims."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from crestrl.cli import (
    MAX_TRAIN_SEEDS,
    add_pretrained_args,
    add_ray_args,
    int_in,
    jobs_type,
    shared_options,
)
from crestrl.commands.common import pretrained_set, use_numerics
from crestrl.errors import ConfigError

__all__ = ["add_parser", "run"]


def add_parser(sub: Any) -> None:
    """Add ``reproduce`` to the subparsers ``sub``."""
    from crestrl.reproduce.planning import BUDGETS, STAGES, TARGETS

    rep = sub.add_parser(
        "reproduce",
        parents=[
            shared_options(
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
        "2x, 4x, 8x and 16x (DIR/runs/budget{m}x/), the C3a stages at 1x on the paper's fields "
        "(DIR/runs/paperfields/) and each seed's 3.2 stages at the paper's gamma = 1 "
        "(DIR/runs/gamma1-seed{i}/). --budget quick or tiny uses small budgets "
        "(minutes); --pretrained evaluates shipped agents without training.",
    )
    rep.add_argument(
        "targets",
        nargs="+",
        choices=(*TARGETS, "all", "report"),
        metavar="TARGET",
        help=f"{', '.join(TARGETS)} or all; report alone writes DIR/report.md again from "
        "DIR/report.json (after an upgrade of crestrl), running nothing",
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
        type=int_in(1, MAX_TRAIN_SEEDS),
        default=None,
        metavar="K",
        help="train each learned stage from K independent seeds (default 3 for the full "
        "budget, 1 for quick and tiny); a learned claim holds when it holds for every seed",
    )
    add_pretrained_args(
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
        type=jobs_type,
        default=None,
        metavar="N",
        help="stages trained at once with --executor local (default: the CPUs)",
    )
    add_ray_args(rep, listen=True)
    rep.add_argument(
        "--runs",
        action="append",
        default=[],
        metavar="STAGE=RUN",
        help="reuse a finished training run for a stage (repeatable), e.g. "
        f"--runs single_leader=runs/sl_seed0; stages: {', '.join(STAGES)}",
    )
    rep.add_argument(
        "--portable",
        action="store_true",
        help="portable numerics: train every stage with numerics.portable = true and evaluate "
        "in that mode, the same bits on any x86-64 CPU (slower; the command restarts itself "
        "in the mode)",
    )
    rep.add_argument(
        "--rule-only",
        action="store_true",
        help="evaluate only the agent-based model (no training; not for fig4/figS1)",
    )


def run(args: argparse.Namespace) -> int:
    """``crestrl reproduce``: check ``args`` (one line, exit 2, before any work), then run."""
    from crestrl.io.rundir import check_writable
    from crestrl.reproduce import parse_runs, reproduce

    targets = list(args.targets)
    if "report" in targets:
        return _report_only(args)
    runs = parse_runs(args.runs)
    check_writable(args.out)
    if args.rule_only and any(t in ("fig4", "figS1", "all") for t in targets):
        raise ConfigError("--rule-only has nothing to show for fig4/figS1 (they are learned)")
    if args.quick and args.budget not in (None, "quick"):
        raise ConfigError(f"--quick and --budget {args.budget} exclude each other")
    pretrained = args.pretrained or args.pretrained_dir is not None
    if pretrained and args.rule_only:
        raise ConfigError("--pretrained and --rule-only exclude each other")
    pset = pretrained_set(args) if pretrained else None
    use_numerics(args.portable, args, f"reproduce into {args.out}")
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
        numerics_portable=args.portable,
    )
    failed = [c for c in report["claims"] if c["holds"] is False]
    print(
        f"{len(report['claims'])} claims measured, {len(failed)} do not hold; report: "
        f"{args.out / 'report.md'}"
    )
    return 0


def _report_only(args: argparse.Namespace) -> int:
    """``crestrl reproduce report --out DIR``: DIR/report.md written again from its JSON."""
    from crestrl.reproduce.report import write_report

    if args.targets != ["report"]:
        raise ConfigError("target report runs alone: it rewrites DIR/report.md and runs nothing")
    others = [
        flag
        for flag, value in (
            ("--runs", args.runs),
            ("--rule-only", args.rule_only),
            ("--quick", args.quick),
            ("--budget", args.budget),
            ("--train-seeds", args.train_seeds),
            ("--executor", args.executor),
            ("--pretrained", args.pretrained or args.pretrained_dir is not None),
            ("--portable", args.portable),
        )
        if value
    ]
    if others:
        raise ConfigError(f"target report reads DIR/report.json and takes no {others[0]}")
    source = args.out / "report.json"
    if not source.is_file():
        raise ConfigError(
            f"{source} does not exist: target report rewrites the page of a finished reproduce run"
        )
    print(f"report: {write_report(args.out)}")
    return 0
