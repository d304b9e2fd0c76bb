"""Output layer: atomic file writes, staged run directories and trajectory files.

Everything crestrl writes to disk goes through this package, so that no output is ever seen
half written:

- :mod:`crestrl.io.atomic`: :func:`atomic_path` and the helpers built on it,
  :func:`write_text`, :func:`write_json`, :func:`write_csv` and :func:`save_npz` (a generic
  dictionary of arrays).
- :mod:`crestrl.io.rundir`: :func:`staged_run_dir`, a run directory that appears only when
  the run succeeds, :func:`check_can_write`, its up-front refusal check, and
  :func:`claim_run_dir`, the lock and the check for writers that work before staging;
  ``--force`` replaces only a directory crestrl wrote (its marker file, ``check_replaceable``).
- :mod:`crestrl.io.paths`: :func:`inside`, a name read from a file (a run key, a manifest's
  file) checked to be plain and to resolve inside its root, and :func:`write_path`, a path to
  write inside a run directory with no symbolic link below it.
- :mod:`crestrl.io.lock`: the one-writer lock of a run directory (``fcntl.flock`` on a file
  beside it), taken by :func:`claim_run_dir` and :func:`staged_run_dir`.
- :mod:`crestrl.io.manifest`: ``manifest.json``, the size and sha256 of every file of a
  directory, written last and verified before reading (training checkpoints).
- :mod:`crestrl.io.trajectory`: the :class:`Trajectory` container with its particle kinds and
  cell states, ``.npz`` storage (re-exported here as :func:`save_trajectory` and
  :func:`load_trajectory`, since ``save_npz`` names the generic helper) and
  :func:`write_extxyz` for OVITO and ASE.

This package depends on nothing else in crestrl except :mod:`crestrl.errors`.
"""

from crestrl.io.atomic import atomic_path, save_npz, write_csv, write_json, write_text
from crestrl.io.paths import UnsafePathError, inside, write_path
from crestrl.io.rundir import check_can_write, claim_run_dir, staged_run_dir
from crestrl.io.trajectory import (
    ARRIVED,
    FOLLOWER,
    KIND_SYMBOLS,
    LEADER,
    MOVING,
    PLACODE,
    REMOVED,
    Trajectory,
    write_extxyz,
)
from crestrl.io.trajectory import load_npz as load_trajectory
from crestrl.io.trajectory import save_npz as save_trajectory

__all__ = [
    "ARRIVED",
    "FOLLOWER",
    "KIND_SYMBOLS",
    "LEADER",
    "MOVING",
    "PLACODE",
    "REMOVED",
    "Trajectory",
    "UnsafePathError",
    "atomic_path",
    "check_can_write",
    "claim_run_dir",
    "inside",
    "load_trajectory",
    "save_npz",
    "save_trajectory",
    "staged_run_dir",
    "write_csv",
    "write_extxyz",
    "write_json",
    "write_path",
    "write_text",
]
