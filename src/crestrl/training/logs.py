"""A training run's logs: ``progress.csv``, ``episodes.csv`` and TensorBoard's ``tb/``.

``progress.csv`` holds one row of scalars every ``train.log_every`` env steps (columns
:data:`PROGRESS_KEYS`; TensorBoard gets the same keys, those with a ``/``), ``episodes.csv`` one
row per finished training episode (:data:`EPISODE_KEYS`). Rows are appended as they come; a
resume cuts both files back to the rows its checkpoint counted (:meth:`RunLog.truncate`), and
TensorBoard drops the events written after it (``purge_step``).

The losses, values and noise come per learning cell type (:data:`GROUP_KEYS` under
:func:`group_key`: ``losses/follower/critic``, ``charts/leader/noise_sigma``, ...; a type that
does not learn leaves its columns empty). The unprefixed ``losses/critic``, ...,
``charts/noise_sigma`` are the first cell type's (the leaders when there are any), learning or
not, as before the per-type columns came; they are kept so that older readers and runs read the
same numbers.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.agents.backends.protocol import LOG_KEYS
from crestrl.errors import CrestrlError, shown
from crestrl.io import atomic
from crestrl.io.paths import write_path

__all__ = [
    "CELL_TYPES",
    "EPISODE_KEYS",
    "GROUP_KEYS",
    "PROGRESS_KEYS",
    "UPDATE_KEYS",
    "RunLog",
    "added_columns",
    "group_key",
    "truncate_csv",
    "widen_csv",
]

#: The cell types that may learn, in the order of their columns.
CELL_TYPES = ("leader", "follower")
#: The logs of one update (the backends' :data:`~crestrl.agents.backends.protocol.LOG_KEYS`);
#: a row holds their means over the updates since the row before.
UPDATE_KEYS = LOG_KEYS
#: What each learning cell type logs: its exploration noise sigma and its :data:`UPDATE_KEYS`.
GROUP_KEYS = ("charts/noise_sigma", *UPDATE_KEYS)


def group_key(group: str, key: str) -> str:
    """Cell type ``group``'s column of ``key``: ``losses/critic`` -> ``losses/leader/critic``."""
    section, name = key.split("/", 1)
    return f"{section}/{group}/{name}"


#: The columns of ``progress.csv`` before the per-type ones (runs written before them have
#: only these).
_FIRST_KEYS = (
    "env_steps",
    "episodes",
    "updates",
    "wall_seconds",
    "charts/steps_per_second",
    "charts/episodic_return",
    "charts/episodic_length",
    "charts/arrival_steps",
    "charts/arrived_fraction",
    "charts/noise_sigma",
    "charts/learning_rate_scale",
    "losses/critic",
    "losses/actor",
    "values/q_mean",
    "values/target_mean",
    "eval/direction_error_deg",
    "eval/mean_arrival_steps",
    "eval/baseline_mean_arrival_steps",
    "eval/mannwhitney_p",
    "eval/arrived_fraction",
)
#: The columns of ``progress.csv``: the shared ones, then each cell type's :data:`GROUP_KEYS`
#: (appended, so older columns keep their place); TensorBoard gets those with a ``/``.
PROGRESS_KEYS = (*_FIRST_KEYS, *(group_key(g, k) for g in CELL_TYPES for k in GROUP_KEYS))
#: The columns of ``episodes.csv``.
EPISODE_KEYS = ("episode", "env_steps", "steps", "terminated", "return", "mean_arrival_step")


class RunLog:
    """The log files of one run directory (see the module docstring)."""

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = run_dir
        self._writer: Any = None

    def episode(self, row: list[Any]) -> None:
        """Append one row of :data:`EPISODE_KEYS` to ``episodes.csv``."""
        self._append("episodes.csv", EPISODE_KEYS, row)

    def progress(self, row: dict[str, float], env_steps: int) -> None:
        """Append ``row`` to ``progress.csv`` (NaN for missing keys) and its ``/`` keys with a
        finite value to TensorBoard at ``env_steps``."""
        self._append(
            "progress.csv", PROGRESS_KEYS, [row.get(k, float("nan")) for k in PROGRESS_KEYS]
        )
        writer = self._tensorboard(env_steps)
        if writer is not None:
            for k, v in row.items():
                if "/" in k and np.isfinite(v):
                    writer.add_scalar(k, v, env_steps)

    def flush(self) -> None:
        """Write out what TensorBoard holds back."""
        if self._writer is not None:
            self._writer.flush()

    def truncate(self, progress_rows: int, episode_rows: int) -> tuple[str, ...]:
        """Cut both CSV files back to their first rows (a resume: drop what a killed run wrote
        after its checkpoint).

        A ``progress.csv`` written before some of :data:`PROGRESS_KEYS` existed (its header a
        beginning of them) gets the header of today, its rows empty in the added columns, so
        the rows appended next line up; returns the added columns. Any other header is refused
        (:class:`~crestrl.errors.CrestrlError`) before a file is touched.
        """
        progress = write_path(self.run_dir, "progress.csv")
        added = added_columns(progress, PROGRESS_KEYS)
        truncate_csv(progress, progress_rows)
        truncate_csv(write_path(self.run_dir, "episodes.csv"), episode_rows)
        if added:
            widen_csv(progress, PROGRESS_KEYS)
        return added

    def _tensorboard(self, env_steps: int) -> Any:
        if self._writer is None:
            try:
                from torch.utils.tensorboard import SummaryWriter
            except ImportError:  # tensorboard is an optional part of the train extra
                return None
            # purge_step drops events a killed run wrote after its last checkpoint
            self._writer = SummaryWriter(
                str(write_path(self.run_dir, "tb")), purge_step=env_steps or None
            )
        return self._writer

    def _append(self, name: str, header: tuple[str, ...], row: list[Any]) -> None:
        path = write_path(self.run_dir, name)
        new = not path.exists()
        with path.open("a", newline="") as fh:
            w = csv.writer(fh)
            if new:
                w.writerow(header)
            w.writerow(["" if isinstance(v, float) and np.isnan(v) else v for v in row])


def _header_line(header: tuple[str, ...]) -> bytes:
    """``header`` as :meth:`RunLog._append` writes it (the csv module's quoting and CRLF)."""
    out = io.StringIO(newline="")
    csv.writer(out).writerow(header)
    return out.getvalue().encode()


def _read_header(path: Path) -> tuple[str, ...] | None:
    """The header of a CSV file; None when there is none yet (no file, or a header cut short,
    which :func:`truncate_csv` removes)."""
    if not path.exists():
        return None
    with path.open("rb") as fh:
        first = fh.readline()
    if not first.endswith(b"\n"):
        return None
    return tuple(next(csv.reader([first.decode("utf-8", errors="replace")])))


def added_columns(path: Path, header: tuple[str, ...]) -> tuple[str, ...]:
    """The columns of ``header`` that the CSV file ``path`` lacks at its end (an older run's
    file); refuses a file whose header is not a beginning of ``header``."""
    old = _read_header(path)
    if old is None or old == header:
        return ()
    if old and header[: len(old)] == old:
        return header[len(old) :]
    unknown = [shown(c, 40, bare=True) for c in old if c not in header]
    what = (
        f"has columns this crestrl does not write ({', '.join(unknown[:3])})"
        if unknown
        else "does not begin with this crestrl's columns"
    )
    raise CrestrlError(
        f"cannot append to {path}: its header {what}; resume it with the crestrl that wrote it"
    )


def widen_csv(path: Path, header: tuple[str, ...]) -> None:
    """Give the CSV file ``path`` (its header a beginning of ``header``) the header ``header``,
    each row empty in the added columns; line endings stay as written."""
    old = _read_header(path)
    if old is None or old == header:
        return
    pad = b"," * (len(header) - len(old))
    lines = path.read_bytes().splitlines(keepends=True)
    rows = []
    for ln in lines[1:]:
        body = ln.rstrip(b"\r\n")
        rows.append(body + pad + ln[len(body) :])
    atomic.write_stream(path, lambda fh: fh.write(_header_line(header) + b"".join(rows)))


def truncate_csv(path: Path, rows: int) -> None:
    """Keep the header and the first ``rows`` data rows (drop what a killed run wrote later).

    Works on bytes, so the line endings stay as written (the csv module ends rows with CRLF)
    and a row a kill cut short is dropped; a file left without its header is removed.
    """
    if not path.exists():
        return
    data = path.read_bytes()
    lines = data.splitlines(keepends=True)
    keep = [ln for ln in lines[: rows + 1] if ln.endswith(b"\n")]
    if not keep:
        path.unlink()
    elif len(keep) < len(lines) or b"".join(keep) != data:
        atomic.write_stream(path, lambda fh: fh.write(b"".join(keep)))
