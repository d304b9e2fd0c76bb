"""docs/results/baselines.md: rendered from the kept JSON files and the kept report alone, so
its DDPG rows are the report's numbers and no quote goes stale."""

from __future__ import annotations

import copy
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
RESULTS = ROOT / "docs" / "results"


@pytest.fixture(scope="module")
def bl():
    spec = importlib.util.spec_from_file_location(
        "baselines_page_test", ROOT / "benchmarks" / "baselines.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look it up
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


def _render(bl, report: Path) -> str:
    result = json.loads((RESULTS / "baselines.json").read_text())
    result["ddpg"] = bl._ddpg_from_report(report)
    marl = RESULTS / "baselines_marl_runs.json"
    if marl.exists():
        result["marl"] = json.loads(marl.read_text())
    return bl.render_markdown(result)


def test_the_page_is_what_the_kept_files_render(bl):
    assert (RESULTS / "baselines.md").read_text() == _render(bl, RESULTS / "report.json")


def test_the_ddpg_rows_are_the_kept_reports_numbers_per_seed(bl):
    claims = json.loads((RESULTS / "report.json").read_text())["claims"]
    slower = next(c for c in claims if c["id"] == "3.2-slower" and c["policy"] != "rule")
    by_seed = slower["numbers"]["numbers_by_seed"]
    never = [n["never_reached_90pct_coa"] for n in by_seed]
    ddpg = bl._ddpg_from_report(RESULTS / "report.json")
    assert ddpg["leaders_coa"]["never_90"] == never and ddpg["leaders_coa"]["episodes"] == 50
    reached = ", ".join(str(50 - n) for n in never)
    assert (
        f"groups at 90 % arrived by step 1,500: {reached} of 50"
        in (RESULTS / "baselines.md").read_text()
    )
    errors = [
        n["direction_error_deg"]
        for c in claims
        if c["id"] == "3.1-directions" and c["policy"] == "learned"
        for n in c["numbers"]["numbers_by_seed"]
    ]
    assert [d["direction_error_deg"] for d in ddpg["single_leader"]] == errors


def test_a_changed_report_changes_the_page(bl, tmp_path):
    report = json.loads((RESULTS / "report.json").read_text())
    changed = copy.deepcopy(report)
    for c in changed["claims"]:
        if c["id"] == "3.2-slower" and c["policy"] != "rule":
            c["numbers"]["numbers_by_seed"][0]["never_reached_90pct_coa"] = 49
    path = tmp_path / "report.json"
    path.write_text(json.dumps(changed))
    page = _render(bl, path)
    assert page != (RESULTS / "baselines.md").read_text() and ": 1, " in page
    assert bl._ddpg_from_report(tmp_path / "missing.json") == {}


def test_the_interval_over_seeds_is_students_t(bl):
    mean, half = bl._mean_ci([1.0, 2.0, 3.0])
    assert mean == 2.0 and half == pytest.approx(4.302653 / np.sqrt(3), rel=1e-6)
    assert bl._mean_ci([0.5]) == (0.5, None)
    assert bl._fmt_ci([0.5]) == "0.5" and bl._fmt_ci([1.0, 1.0]) == "1 ± 0.00"
    assert bl._fmt_ci([0.25, 0.75], fraction=True) == "0.500 ± 3.177"
