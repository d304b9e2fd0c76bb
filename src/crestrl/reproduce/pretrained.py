"""Pretrained sets: the actors of every training run of a ``crestrl reproduce`` output, shipped
or shared as small checked files, evaluated with no training.

A set is a directory with one actor directory per run (:mod:`crestrl.training.actors`), laid
out as the runs were (``seed0/single_leader``, ``seed1/leaders_coa``, ``budget2x/leaders_coa``,
...), and ``pretrained.json``: the training budget, the root and training seeds, every run key
with the directory that holds it (a run reused by several keys is stored once), the sha256
of each directory's manifest and ``source``: the evaluation budget, seed and every verdict of
the report the set was exported from, which ``reproduce --pretrained`` compares its own with.
:func:`load_set` checks the index, every manifest and every file before anything is
evaluated. ``crestrl export-pretrained DIR`` writes a set from a reproduce output; the one
shipped with the package lives in ``crestrl/pretrained/agents`` (see
``crestrl/pretrained/README.md``).
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from crestrl.errors import ConfigError, CrestrlError
from crestrl.io import atomic
from crestrl.io.manifest import MANIFEST, ManifestError, file_sha256, verify_manifest
from crestrl.io.paths import UnsafePathError, inside
from crestrl.io.rundir import staged_run_dir
from crestrl.reproduce.planning import STAGES
from crestrl.reproduce.report import verdicts

__all__ = [
    "INDEX",
    "PACKAGE_SET",
    "PretrainedSet",
    "export_set",
    "load_set",
    "training_info",
]

#: The index of a pretrained set: its runs, seeds and budget, each run's manifest checked.
INDEX = "pretrained.json"
SET_KIND = "crestrl-pretrained"
SET_FORMAT = 1
#: The set shipped with the package (absent until one is exported there).
PACKAGE_SET = Path(__file__).resolve().parents[1] / "pretrained" / "agents"


def training_info(run: Path) -> dict[str, Any]:
    """``training.json`` of a run (world steps, episodes, ...), or of an actor directory."""
    for path in (run / "final" / "training.json", run / "training.json"):
        if path.is_file():
            try:
                data = json.loads(path.read_text())
            except (OSError, ValueError):
                return {}
            return data if isinstance(data, dict) else {}
    return {}


@dataclass(frozen=True)
class PretrainedSet:
    """A checked set: ``runs`` maps every run key to its actor directory."""

    root: Path
    label: str
    budget: str
    seed: int
    train_seeds: tuple[int, ...]
    runs: dict[str, Path]
    #: The report the set was exported from: ``budget``, ``seed`` and ``verdicts``
    #: (:func:`crestrl.reproduce.report.verdicts`); None for a set exported without them.
    source: dict[str, Any] | None = None

    def run(self, key: str) -> Path:
        """The actor directory of ``key`` (PREFIX/STAGE, or STAGE for ``seed0/STAGE``)."""
        full = key if "/" in key else f"seed0/{key}"
        if full not in self.runs:
            raise ConfigError(
                f"the pretrained set {self.label} has no run {full!r}; it holds "
                f"{', '.join(self.runs)}"
            )
        return self.runs[full]

    @property
    def budget_scales(self) -> tuple[int, ...]:
        """The budget multiples the set holds runs of (1: its first seed's), ascending."""
        found = {
            int(m.group(1))
            for k in self.runs
            if (m := re.fullmatch(r"budget(\d+)x/.+", k)) is not None
        }
        return (1, *sorted(found - {1}))

    def runs_for(self, prefix: str, names: Sequence[str]) -> dict[str, Path]:
        """Stage -> actor directory of the stages ``names`` of run set ``prefix``."""
        return {n: self.run(f"{prefix}/{n}") for n in names}

    def name_of(self, path: Path) -> str:
        """How the report names one of the set's directories."""
        return f"pretrained:{path.relative_to(self.root).as_posix()}"


#: A run key: PREFIX/STAGE (``seed0/single_leader``, ``budget2x/leaders_coa``).
_KEY = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*/[A-Za-z0-9_][A-Za-z0-9_.-]*")


def _key(key: object, what: str) -> str:
    """``key`` once it is a run key PREFIX/STAGE of plain names, else a one-line error."""
    if not isinstance(key, str) or not _KEY.fullmatch(key):
        raise UnsafePathError(
            f"{what} key {key!r} is not PREFIX/STAGE of plain names (letters, digits, '_', '.' "
            "and '-'; no absolute path, no '..')"
        )
    return key


def _refuse(path: Path, why: str) -> CrestrlError:
    if path.resolve() == PACKAGE_SET:
        return CrestrlError(
            "no trained agents are shipped with this crestrl (crestrl/pretrained/README.md says "
            "how the set is made); pass --pretrained-dir DIR for a set made by "
            "`crestrl export-pretrained`"
        )
    return CrestrlError(f"{path} is not a pretrained set ({why})")


def load_set(path: Path, label: str | None = None) -> PretrainedSet:
    """The set in ``path`` once its index, every manifest and every file check out."""
    index = path / INDEX
    if not index.is_file():
        raise _refuse(path, f"no {INDEX}")
    try:
        meta = json.loads(index.read_bytes())
        if meta.get("kind") != SET_KIND or meta.get("format") != SET_FORMAT:
            raise ValueError(f"kind {meta.get('kind')!r}, format {meta.get('format')!r}")
        # Keys and directories as the fixed pattern allows, inside the set (crestrl.io.paths).
        runs = {
            _key(k, f"{index}: run"): inside(path, v, what=f"{index}: run {k!r} directory")
            for k, v in meta["runs"].items()
        }
        sums = {
            inside(path, k, what=f"{index}: manifest of").relative_to(path).as_posix(): str(v)
            for k, v in meta["manifests"].items()
        }
        train_seeds = tuple(int(s) for s in meta["train_seeds"])
        budget, seed = str(meta["budget"]), int(meta["seed"])
        source = meta.get("source")
        if source is not None:
            source = {
                "budget": str(source["budget"]),
                "seed": int(source["seed"]),
                "verdicts": {str(k): dict(v) for k, v in source["verdicts"].items()},
            }
    except UnsafePathError:
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise CrestrlError(f"{index} is not a readable pretrained index ({exc})") from None
    for name, digest in sums.items():
        manifest = path / name / MANIFEST
        if not manifest.is_file():
            raise ManifestError(f"{manifest} is missing")
        if file_sha256(manifest) != digest:
            raise ManifestError(f"{manifest} is damaged (its sha256 differs from {INDEX}'s)")
        from crestrl.training.actors import ACTORS_FORMAT, ACTORS_KIND

        verify_manifest(path / name, kind=ACTORS_KIND, version=ACTORS_FORMAT)
    for key, run in runs.items():
        if run.relative_to(path).as_posix() not in sums:
            raise ManifestError(f"{index}: run {key} lies in {run}, which it does not check")
    if label is None:
        label = "crestrl/pretrained/agents" if path.resolve() == PACKAGE_SET else path.name
    return PretrainedSet(path, label, budget, seed, train_seeds, runs, source)


def export_set(source: Path, dest: Path, *, force: bool = False) -> PretrainedSet:
    """Export the actors of every run of the reproduce output ``source`` into the set ``dest``.

    The runs are those ``source/report.json`` names (``runs``: key -> path relative to
    ``source``); each exported config names the stage it started from by its key.
    """
    from crestrl.config import load_config
    from crestrl.training.actors import export_actors

    report_path = source / "report.json"
    try:
        report = json.loads(report_path.read_text())
        named = dict(report["runs"])
        train_seeds = [int(s) for s in report["train_seeds"]]
        budget, seed = str(report["budget"]), int(report["seed"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CrestrlError(
            f"{report_path} is not the report of a `crestrl reproduce` run with training "
            f"seeds ({' '.join(str(exc).split())})"
        ) from None
    if report.get("pretrained"):
        raise CrestrlError(f"{source} evaluated a pretrained set; export the set it names")
    if not named:
        raise CrestrlError(f"{source} trained no runs (it was a --rule-only run)")
    where: dict[Path, str] = {}
    runs: dict[str, str] = {}
    for key in named:
        _key(key, f"{report_path}: run")  # every key before anything is read or written
    for key, rel in named.items():
        run = (source / rel).resolve()
        if not (run / "config.toml").is_file():
            raise CrestrlError(f"{source / rel} (run {key}) is not a training run")
        runs[key] = where.setdefault(run, key)
    with staged_run_dir(dest, force=force) as stage:
        for key, run_dir in sorted(runs.items()):
            if run_dir != key:
                continue
            prefix, name = key.split("/", 1)
            init = STAGES[name].init if name in STAGES else None
            init_key = runs.get(f"{prefix}/{init}", "") if init else ""
            run = next(r for r, k in where.items() if k == key)
            # a budget multiple continues the one before: named by its key, not its path
            cont = load_config(run / "config.toml").train.continue_from
            export_actors(
                run,
                inside(stage, key, what=f"{report_path}: run key"),
                init_from=init_key,
                continue_from=where.get(Path(cont).resolve(), cont) if cont else "",
            )
        sums = {k: file_sha256(stage / k / MANIFEST) for k in sorted(set(runs.values()))}
        atomic.write_json(
            stage / INDEX,
            {
                "kind": SET_KIND,
                "format": SET_FORMAT,
                "budget": budget,
                "seed": seed,
                "train_seeds": train_seeds,
                "runs": runs,
                "manifests": sums,
                "source": {"budget": budget, "seed": seed, "verdicts": verdicts(report)},
            },
        )
    return load_set(dest)
