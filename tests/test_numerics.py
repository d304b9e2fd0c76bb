"""Portable numerics (crestrl.numerics): the mode's environment, its restart and its bits.

The last test is the one that matters: the same short training under two instruction-set
settings gives identical networks, critics, optimiser state and logs in portable mode, and
different ones without it, on both learner backends.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from tiny_training import TINY_LEARNER

from crestrl import cli, numerics

# A training of a few seconds that learns (updates from env step 500 on).
TINY = [
    *TINY_LEARNER,
    "train.total_env_steps=6000",
    "train.eval_every=0",
    "train.finetune_fraction=0",
    "seed=4",
]
WALL = ("wall_seconds", "charts/steps_per_second")


def test_switching_sets_the_mode_and_restores_the_users_values():
    user = {"PATH": "/bin", "ATEN_CPU_CAPABILITY": "avx2", "OPENBLAS_CORETYPE": "Haswell"}
    portable = numerics.switched(True, user)
    assert numerics.active(portable) and not numerics.active(user)
    assert portable["ATEN_CPU_CAPABILITY"] == "default" and portable["PATH"] == "/bin"
    assert numerics.switched(False, portable) == user
    # A process that changed one of the mode's variables is no longer in the mode.
    assert not numerics.active({**portable, "MKL_CBWR": "AVX2"})


def test_field_kernels_contract_only_outside_the_mode(monkeypatch):
    assert numerics.contract_flags() == {"contract"}
    for k, v in numerics.environment().items():
        monkeypatch.setenv(k, v)
    assert numerics.contract_flags() == set()
    assert numerics.describe()["portable"] is True
    assert "NUMBA_CACHE_DIR" not in numerics.describe()["environment"]


def test_an_in_process_command_of_the_other_mode_is_refused_in_one_line(tmp_path, capsys):
    flags = [x for s in [*TINY, "numerics.portable=true"] for x in ("--set", s)]
    rc = cli.main(["train", "single_leader", "--out", str(tmp_path / "run"), "--quiet", *flags])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, lines
    assert "numerics.portable = true" in lines[0] and "portable mode" in lines[0]
    assert not (tmp_path / "run").exists()


def _hashes(run: Path) -> dict[str, str]:
    """sha256 of every .pt, and of the logs without their wall-time columns."""
    out = {
        str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(run.rglob("*.pt"))
    }
    for name in ("progress.csv", "episodes.csv"):
        rows = list(csv.DictReader((run / name).open(newline="")))
        keep = [k for k in (rows[0] if rows else {}) if k not in WALL]
        text = io.StringIO()
        csv.writer(text).writerows([keep, *[[r[k] for k in keep] for r in rows]])
        out[name] = hashlib.sha256(text.getvalue().encode()).hexdigest()
    return out


def _train(run: Path, backend: str, portable: bool, isa: dict[str, str]) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in numerics.environment()}
    env.update(isa, OMP_NUM_THREADS="1")
    sets = [*TINY, f"leader_agent.backend={backend}", f"numerics.portable={str(portable).lower()}"]
    cmd = [sys.executable, "-m", "crestrl", "train", "single_leader", "--out", str(run), "--quiet"]
    done = subprocess.run(
        [*cmd, *[x for s in sets for x in ("--set", s)]], env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-2000:]
    recorded = json.loads((run / "run.json").read_text())["environment"]["numerics"]
    assert recorded["portable"] is portable
    return _hashes(run)


# Two instruction-set settings of one machine: the host's own paths, and the paths of an older
# CPU (torch's scalar kernels, MKL's and OpenBLAS's SSE ones, numba for a CPU without AVX,
# NumPy without its AVX2 loops).
HOST: dict[str, str] = {}
OLDER = {
    "ATEN_CPU_CAPABILITY": "default",
    "MKL_CBWR": "SSE4_2",
    "OPENBLAS_CORETYPE": "Nehalem",
    "NUMBA_CPU_NAME": "nehalem",
    "NUMBA_CPU_FEATURES": "",
    "NPY_DISABLE_CPU_FEATURES": "X86_V3",
}


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["torch", "numba"])
def test_portable_mode_trains_the_same_bits_under_other_instruction_sets(tmp_path, backend):
    settings = (HOST, OLDER)
    portable = [_train(tmp_path / f"on-{i}", backend, True, s) for i, s in enumerate(settings)]
    assert portable[0] == portable[1]
    native = [_train(tmp_path / f"off-{i}", backend, False, s) for i, s in enumerate(settings)]
    import torch

    if torch.backends.cpu.get_cpu_capability() == "DEFAULT":
        pytest.skip("this CPU has no vector path above the portable one to differ from")
    changed = [k for k in native[0] if native[0][k] != native[1].get(k)]
    assert changed, "the two instruction-set settings trained the same bits without the mode"
    assert any(k.endswith(".pt") for k in changed)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["sweep", "single_leader", "--grid", "numerics.portable=true,false"], "--grid numerics"),
        (["map", "leaders_coa", "--param", "numerics.portable=true,false"], "--param numerics"),
        (
            [
                "sweep",
                "single_leader",
                "--grid",
                "train.n_worlds=1,2",
                "--set",
                "numerics.portable=true",
            ],
            "",
        ),
        (["map", "leaders_coa", "--param", "c3a.decay=0.1:1", "--set", "numerics.portable=1"], ""),
    ],
)
def test_studies_take_the_mode_for_the_whole_process(tmp_path, capsys, argv, message):
    """A mode per point is refused; a study of the other mode, in-process, too (one line)."""
    rc = cli.main([*argv, "--out", str(tmp_path / "out"), "--quiet"])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, lines
    assert message in lines[0] and "numerics" in lines[0]
    assert not (tmp_path / "out").exists()


def test_reproduce_in_process_is_refused_in_the_other_mode(tmp_path, capsys):
    """`reproduce --portable` called in-process (not restartable) says so in one line."""
    out = tmp_path / "out"
    rc = cli.main(["reproduce", "fig4", "--budget", "tiny", "--portable", "--out", str(out)])
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, lines
    assert "reproduce into" in lines[0] and "portable" in lines[0]
    assert not out.exists()


def test_a_portable_budget_trains_every_stage_in_the_mode():
    from crestrl.reproduce.planning import BUDGETS, STAGES, portable, scaled, stage_config

    for name, budget in BUDGETS.items():
        for stage in STAGES:
            native = stage_config(stage, budget, 1, None)
            mode = stage_config(stage, portable(budget), 1, None)
            assert mode.numerics.portable and not native.numerics.portable, (name, stage)
            # nothing else changes
            changed = set(mode.to_toml().splitlines()) ^ set(native.to_toml().splitlines())
            assert changed == {"portable = true", "portable = false"}, changed
            assert stage_config(stage, scaled(portable(budget), 2), 1, None).numerics.portable


def test_the_report_says_when_it_ran_in_portable_numerics():
    from crestrl.reproduce.report_page import report_md

    base = {
        "claims": [],
        "train_seeds": [1],
        "targets": ["fig4"],
        "budget": "tiny",
        "seed": 1,
        "wall_minutes": 1.0,
    }
    assert "portable numerics" not in report_md(base)
    assert "portable numerics" not in report_md({**base, "numerics": {"portable": False}})
    assert "portable numerics" in report_md({**base, "numerics": {"portable": True}})


@pytest.mark.slow
def test_reproduce_portable_trains_and_evaluates_in_the_mode(tmp_path):
    """The command restarts itself in the mode; every stage's run and the report record it."""
    out = tmp_path / "out"
    env = {k: v for k, v in os.environ.items() if k not in numerics.environment()}
    cmd = [sys.executable, "-m", "crestrl", "reproduce", "fig4", "--budget", "tiny"]
    done = subprocess.run(
        [*cmd, "--portable", "--out", str(out)], env=env, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-2000:]
    report = json.loads((out / "report.json").read_text())
    assert report["numerics"]["portable"] is True
    runs = sorted((out / "runs").glob("*/*/run.json"))
    assert runs
    for run in runs:
        assert json.loads(run.read_text())["environment"]["numerics"]["portable"] is True
    assert "portable numerics" in (out / "report.md").read_text()
