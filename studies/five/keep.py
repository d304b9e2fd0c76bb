"""Keep the finished stages of the five-seed study in the repository, and bring them back.

    python studies/five/keep.py save [OUT]      # OUT/{runs,parts}/KEY -> studies/five/...
    python studies/five/keep.py restore [OUT]   # studies/five/{runs,parts}/KEY -> OUT/...
    python studies/five/keep.py status          # the kept stages: env steps, wall minutes

OUT defaults to /work/five. A stage is kept once it has finished (``final/training.json``),
without its checkpoints (they hold the replay memory) and TensorBoard logs; its networks,
config, logs and metadata are what the next stage and the evaluation read. An evaluated part
(``parts/NAME``) is kept whole. Restoring leaves what is already in OUT alone.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent  # runs/ and parts/ beside this file
SKIP = shutil.ignore_patterns("checkpoint*", "tb", "*.tmp")


def finished(top: Path) -> list[Path]:
    """The finished stage runs (``runs/PREFIX/STAGE``) and evaluated parts (``parts/NAME``,
    whole once ``part.json`` is written) under ``top``."""
    runs = [p.parent.parent for p in top.glob("runs/*/*/final/training.json")]
    return sorted(runs + [p.parent for p in top.glob("parts/*/part.json")])


def status() -> None:
    """A table of the kept stages: env steps and the wall minutes each trained for."""
    total = 0.0
    print("| stage | env steps | wall min |\n|---|---|---|")
    for run in finished(HERE):
        if run.parent.parent.name != "runs":
            continue
        info = json.loads((run / "final" / "training.json").read_text())
        total += info["wall_seconds"] / 60
        key = run.relative_to(HERE / "runs")
        print(f"| {key} | {info['env_steps']:,} | {info['wall_seconds'] / 60:.1f} |")
    print(f"| all kept | | {total:.0f} |")


def main() -> None:
    what = sys.argv[1]
    if what == "status":
        status()
        return
    out = Path(sys.argv[2] if len(sys.argv) > 2 else "/work/five")
    src, dest = (out, HERE) if what == "save" else (HERE, out)
    for done in finished(src):
        key = done.relative_to(src)
        target = dest / key
        if target.exists():
            continue
        shutil.copytree(done, target, ignore=SKIP)
        print(f"{what}d {key}")


if __name__ == "__main__":
    main()
