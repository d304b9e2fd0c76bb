"""Keep the finished stages of the five-seed study in the repository, and bring them back.

    python studies/five/keep.py save [OUT]      # OUT/runs/KEY -> studies/five/runs/KEY
    python studies/five/keep.py restore [OUT]   # studies/five/runs/KEY -> OUT/runs/KEY

OUT defaults to /work/five. A stage is kept once it has finished (``final/training.json``),
without its checkpoints (they hold the replay memory) and TensorBoard logs; its networks,
config, logs and metadata are what the next stage and the evaluation read. Restoring leaves a
run already in OUT alone.
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent / "runs"
SKIP = shutil.ignore_patterns("checkpoint*", "tb", "*.tmp")


def finished(runs: Path) -> list[Path]:
    return sorted(p.parent.parent for p in runs.glob("*/*/final/training.json"))


def main() -> None:
    what = sys.argv[1]
    out = Path(sys.argv[2] if len(sys.argv) > 2 else "/work/five") / "runs"
    src, dest = (out, HERE) if what == "save" else (HERE, out)
    for run in finished(src):
        key = run.relative_to(src)
        target = dest / key
        if target.exists():
            continue
        shutil.copytree(run, target, ignore=SKIP)
        print(f"{what}d {key}")


if __name__ == "__main__":
    main()
