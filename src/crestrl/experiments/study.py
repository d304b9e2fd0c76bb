"""What the studies (``crestrl sweep``, ``crestrl map``) share: a study directory that holds
its spec and one folder per unit of work, continued by running the same command again.

A study directory DIR holds ``SPEC_FILE`` (what the study is) and one folder per job, marked
finished by a file the job writes last. :func:`prepare_study_out` decides, before any work,
whether DIR is continued, refused or started over; :func:`run_study` runs the jobs not yet
finished on an executor (the local pool or Ray) and reports how many were skipped.
"""

from __future__ import annotations

import json
import math
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, TypeVar

from crestrl.config import Config, apply_overrides, resolve_config
from crestrl.errors import CrestrlError, OutputExistsError, shown
from crestrl.experiments.executors import Executor, Job, JobResult
from crestrl.io import atomic

__all__ = [
    "StudyRun",
    "StudySpec",
    "config_differences",
    "csv_cell",
    "flat",
    "prepare_study_out",
    "resolve_with",
    "run_study",
    "split_values",
    "value_at",
]


def split_values(text: str) -> list[str]:
    """``V1,V2,...`` split at the commas outside brackets and quotes (values may be lists)."""
    parts, depth, quote, start = [], 0, "", 0
    for i, ch in enumerate(text):
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def flat(table: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested TOML table as ``{"section.key": value}``."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def config_differences(there: str, now: str) -> list[str]:
    """How the base config ``there`` (TOML text, as a study's spec keeps it) differs from
    ``now``, in words: one entry naming up to three keys, or none when they are the same."""
    if there == now:
        return []
    mine, theirs = flat(tomllib.loads(there)), flat(tomllib.loads(now))
    keys = [k for k in sorted(mine.keys() | theirs.keys()) if mine.get(k) != theirs.get(k)]
    return [
        "config " + ", ".join(f"{k} = {mine.get(k)} there, {theirs.get(k)} now" for k in keys[:3])
    ]


def value_at(config: Config, key: str) -> Any:
    """The value of ``section.key`` in ``config`` (lists for tuples); AttributeError if none."""
    obj: Any = config
    for part in key.split("."):
        obj = getattr(obj, part)
    return list(obj) if isinstance(obj, tuple) else obj


def resolve_with(base: dict[str, Any], sets: Sequence[str], label: str) -> Config:
    """``base`` (a raw TOML table) with the ``--set`` strings ``sets``, built and validated."""
    return resolve_config(apply_overrides(base, list(sets)), label=label)


def csv_cell(value: Any) -> Any:
    """A value as a CSV cell: lists as JSON, NaN and infinities empty."""
    if isinstance(value, list | tuple):
        return json.dumps(list(value))
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


class StudySpec(Protocol):
    """What decides a study's work; two runs into DIR must agree on all of it."""

    def to_json(self) -> dict[str, Any]:
        """The spec as written to DIR."""
        ...

    def differences(self, other: Any) -> list[str]:
        """What differs from ``other``, in words (empty: the same study)."""
        ...


S = TypeVar("S", bound=StudySpec)


def prepare_study_out(
    out: Path,
    spec: S | None,
    *,
    force: bool,
    resume: bool,
    spec_file: str,
    read: Callable[[dict[str, Any]], S],
    what: str,
    hint: str,
) -> S:
    """Check DIR before any work and return the study to run into it.

    A DIR holding the same study (``spec_file``) is continued; one holding another is refused,
    naming what differs; any other non-empty DIR is refused unless ``force`` (which also
    starts a study in DIR over). ``spec`` None (``--resume`` without CONFIG): the study in
    DIR. ``what``: the study's name in messages; ``hint``: what to give instead of --resume.
    """
    from crestrl.io.rundir import check_can_write, check_writable

    check_writable(out)
    stored_path = out / spec_file
    stored: S | None = None
    if stored_path.is_file() and not force:
        try:
            stored = read(json.loads(stored_path.read_text("utf-8")))
        except (OSError, ValueError, KeyError, TypeError, RecursionError) as exc:
            raise CrestrlError(
                f"{stored_path} is not a readable {what} file ({shown(str(exc), 120, bare=True)})"
            ) from None
    if spec is None:
        if stored is None:
            raise CrestrlError(f"--resume: {out} holds no {what} ({spec_file}); give {hint}")
        return stored
    if stored is not None:
        diff = stored.differences(spec)
        if diff:
            raise OutputExistsError(
                f"{out} holds another {what} ({'; '.join(diff)}); rerun that one, choose "
                "another --out or pass --force to start over"
            )
        return spec
    if resume:
        raise CrestrlError(f"--resume: {out} holds no {what} ({spec_file}) to continue")
    check_can_write(out, force)
    return spec


@dataclass(frozen=True)
class StudyRun:
    """What :func:`run_study` did: jobs in all, skipped (finished before), run now, seconds."""

    total: int
    skipped: int
    ran: int
    seconds: float


def run_study(
    out: Path,
    spec: StudySpec,
    *,
    spec_file: str,
    jobs: Sequence[Job],
    finished: Callable[[Job], bool],
    more_jobs: Sequence[Job] = (),
    executor: Executor,
    note: str,
    force: bool = False,
    on_done: Callable[[JobResult], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    before: Callable[[], None] | None = None,
    after: Callable[[], Any] | None = None,
) -> tuple[StudyRun, Any]:
    """Run the ``jobs`` not yet ``finished`` into DIR on ``executor``, holding DIR's lock;
    then ``more_jobs`` (Ray runs them as plain tasks, not as Tune trials).

    ``force`` empties DIR first (only a directory crestrl wrote); the records of finished jobs
    are read, then the spec is written, before any job. ``before()`` runs once DIR is ready,
    ``on_start(total, finished_before)`` before the jobs, ``on_done`` as each
    finishes and ``after()`` (its value is returned beside the counts) at the end, still under
    the lock: where the study's tables are written.
    """
    from crestrl.io.lock import locked
    from crestrl.io.rundir import mark_output, remove_output

    with locked(out, note=note):
        if force:  # start over: nothing of DIR is kept, if crestrl wrote it
            remove_output(out)
        # the records of finished jobs are checked (``finished`` refuses a bad one) before
        # anything is written
        todo = [j for j in jobs if not finished(j)]
        later = [j for j in more_jobs if not finished(j)]
        out.mkdir(parents=True, exist_ok=True)
        mark_output(out)
        atomic.write_json(out / spec_file, spec.to_json())
        if before is not None:
            before()
        total = len(jobs) + len(more_jobs)
        skipped = total - len(todo) - len(later)
        if on_start is not None:
            on_start(total, skipped)
        started = time.perf_counter()
        executor.run(todo, on_done, trials=True)
        executor.run(later, on_done)
        seconds = time.perf_counter() - started
        value = after() if after is not None else None
    return StudyRun(total, skipped, len(todo) + len(later), seconds), value
