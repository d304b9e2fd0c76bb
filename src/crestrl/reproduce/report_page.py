"""``report.md`` of ``crestrl reproduce``, written from ``report.json`` alone.

The page a reader opens first: a summary matrix (each claim against the agent-based model and
the learned agents, with k of K training seeds), then one section per claim (what the paper
says, our test, our numbers per policy and seed, and where it fails, why, with a link to the
model section or the map page that explains it), the budget study, the training budgets and the
figures with captions. Everything on it comes from ``report.json``, so
``crestrl reproduce report --out DIR`` writes the same page again after an upgrade, and a test
compares the kept page with it.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from typing import Any

from crestrl.reproduce.attribution import CAUSES, attribute
from crestrl.reproduce.planning import GAMMA_CONTROL, GAMMA_STAGES

__all__ = ["CAPTIONS", "CLAIMS_PAGE", "WHY", "report_md", "slug"]

#: The page on where the claims hold over the open choices (``crestrl map --page``), beside
#: the kept report in docs/results; the report's 3.3 claims link to it.
CLAIMS_PAGE = "where_claims_hold.md"


# The paper's sections as the report groups them: heading and what the section studies.
_PARTS = {
    "3.1": (
        "3.1 A single leader follows the Sdf1 gradient",
        "One leader, one placode at the centre of the box, no other cell: the learned "
        "directions against the gradient (Fig. 4) and the steps to arrive against the "
        "agent-based model from the same starts (Fig. S1).",
    ),
    "3.2": (
        "3.2 Ten leaders with and without co-attraction",
        "Ten leaders, a central placode, each cell removed on arrival; every episode is run "
        "twice from the same start, with {term}`CoA` and with {term}`CIL` alone (Fig. 5). The "
        "learned no-CoA case is the 3.1 network unchanged (the paper's) or fine-tuned on ten "
        "leaders. Counts of episodes cover both cases: N paired starts are 2N episodes.",
    ),
    "3.3": (
        "3.3 Leaders and followers",
        "Five leaders and fifteen followers from four kinds of start, a row of placode cells "
        "along the top wall (Fig. 6, Videos S3-S7). Under the paper's follower rule the "
        "followers follow the C3a of every NC cell; the option (outside the paper) lets them "
        "sense leader-made C3a only. Whether the leaders guide is tested causally: each start "
        "runs again with the leaders deleted.",
    ),
}


def _model(section: str) -> str:
    return f"[model {section}](../model/{_MODEL_PAGES[section]}.md#model-{section})"


# The model pages (docs/model/) holding the sections this page links, each section under its
# label ``model-N.M``; links are relative to docs/results (tests/docs check that they resolve).
_MODEL_PAGES = {
    "2.10": "collective",
    "2.11": "collective",
    "2.12": "collective",
    "2.13": "collective",
    "2.14": "measured",
    "2.16": "measured",
    "2.17": "measured",
    "2.19": "open-choices",
}

#: Why a claim fails where it does: claim id -> ((words of the policy, or "" for any), reason).
#: The first entry whose words the policy holds gives the reason; a failing claim without one
#: says that its failure is not explained here. ``{model:2.x}`` becomes a link to that section.
WHY: dict[str, tuple[tuple[str, str], ...]] = {
    "3.1-directions": (
        (
            "",
            "The error is small in the interior and largest next to the walls, where the "
            "finite-difference Sdf1 gradient bends away from the straight line to the placode "
            "({model:2.16}); the upper end of the interval lies close to the 5 degree limit, "
            "so a seed's verdict turns on small differences of training ({model:2.14}).",
        ),
    ),
    "3.2-arrive": (
        (
            "learned",
            "With CoA some learned groups leave two leaders pressed head-on, each pointing at "
            "the other's C3a: a bound pair that contact repulsion balances and that never "
            "arrives. Under the paper's reward and discount staying is the better deal for a "
            "trip longer than a few hundred steps ({model:2.12}); training longer leaves fewer "
            "such pairs (the budget study below).",
        ),
    ),
    "3.3-lead": (
        (
            "paper's follower rule",
            "Under the paper's follower rule every follower follows the C3a of every NC cell: "
            "fifteen followers attract each other more than five leaders attract them, so their "
            "cluster stays and almost no follower arrives, with or without leaders "
            "({model:2.10}, {model:2.16}). Where in the open choices it holds instead: "
            "{map}.",
        ),
    ),
    "3.3-group": (
        (
            "",
            "Counted over all NC cells, the leaders that run ahead of the followers' cluster "
            "make clusters of their own, and the mean exceeds the thresholds read from Fig. 6B "
            "(two groups with one straggler each; {model:2.19}, clusters as {model:2.13} "
            "counts them). Where in the open choices it holds: {map}.",
        ),
    ),
    "3.3-leaders-arrive": (
        (
            "",
            "Leaders that start inside or behind the followers are held by them, in some "
            "episodes past the cap ({model:2.11}); the fraction lies near the 95 % threshold, "
            "so the verdict can differ between training runs ({model:2.14}). Where in the open "
            "choices it holds: {map}.",
        ),
    ),
    "3.3-all-arrive": (
        (
            "paper's follower rule",
            "It needs the followers to arrive, and under the paper's follower rule they do not "
            "(the leaders do not guide them, above; {model:2.10}, {model:2.16}). Where in the "
            "open choices it holds: {map}.",
        ),
        (
            "",
            "Leaders that start behind the followers are held in some episodes, and the "
            "followers with them ({model:2.11}, {model:2.14}). Where in the open choices it "
            "holds: {map}.",
        ),
    ),
}

#: Figure captions by file, relative to the report's folder.
CAPTIONS: dict[str, str] = {
    "budget/budget_measures.png": "The budget study: the number behind each learned 3.2 and "
    "3.3 claim against the training budget, for the first training seed at every multiple "
    "(lines), for every training seed at 1x (crosses) and for the control on the paper's "
    "fields (open squares), one colour per setting.",
    "fig4/fig4_directions.png": "Fig. 4. The learned force direction of a single leader at each "
    "point of a 20 x 20 grid (first training seed, left) beside the Sdf1 gradient (right); the "
    "placode lies at the centre.",
    "figS1/figS1_arrival_steps.png": "Fig. S1. Steps to reach the placode from the shared "
    "starts: DDPG (first training seed) and the agent-based model.",
    "fig5/fig5_metrics.png": "Fig. 5. Ten leaders with CIL alone and with CoA, learned (first "
    "training seed) and agent-based, paired episodes: steps until 90 % arrived, mean "
    "nearest-neighbour distance and contact clusters over steps 50-150.",
    "fig5/fig5_snapshots.png": "Fig. 5. One start of ten leaders (red) around the placode "
    "(green), learned, with CIL alone (top) and with CoA (bottom).",
    "fig6/fig6_metrics.png": "Fig. 6. Five leaders and fifteen followers from each kind of "
    "start, for each policy and follower rule (paper: every NC cell's C3a; leader_c3a: the "
    "option): the leader-front index, follower clusters at step 500, and the fractions of "
    "episodes in which every leader and every NC cell arrived.",
    "fig6/fig6_snapshots.png": "Fig. 6. One start of leaders (red) and followers (blue) below "
    "the placode row (green), learned, under the paper's follower rule (top) and the option "
    "(bottom); arrived cells are drawn pale.",
}


def slug(title: str) -> str:
    """The anchor MyST (``myst_heading_anchors``) and GitHub give a heading."""
    return re.sub(r"[^\w\- ]", "", title.lower()).replace(" ", "-")


def _mark(holds: bool | None) -> str:
    # a no-break space keeps the mark and its word together in a narrow column
    return "n/a" if holds is None else ("✓\u00a0holds" if holds else "✗\u00a0**fails**")


def _kind(policy: str) -> str:
    return "rule" if policy.startswith("rule") else "learned"


def _setting(policy: str) -> str:
    """The policy's setting without its kind: "paper's follower rule", "" ..."""
    rest = re.sub(r"^(learned vs rule|learned|rule)", "", policy)
    return rest.removeprefix(",").strip()


def _heading(c: Mapping[str, Any]) -> str:
    return f"{c['id']}: {c['claim'].split(' (paper:')[0].rstrip('.')}"


def _seeds_cell(c: Mapping[str, Any]) -> str:
    n = c["numbers"]
    if not isinstance(n, Mapping) or "seeds" not in n:
        return _mark(c["holds"])
    return f"{_mark(c['holds'])}: {n['held']} of {n['seeds']} seeds hold"


def _count(v: Any) -> str:
    return "-" if v is None else f"{v:,}"


def _why(cid: str, policy: str, links: Mapping[str, str]) -> str | None:
    for words, text in WHY.get(cid, ()):
        if words in policy:
            return re.sub(r"\{model:([\d.]+)\}", lambda m: _model(m.group(1)), text).format(**links)
    return None


def _summary(claims: Sequence[Mapping[str, Any]], seeds: int) -> list[str]:
    rows: dict[tuple[str, str], dict[str, Mapping[str, Any]]] = {}
    for c in claims:
        rows.setdefault((c["id"], _setting(c["policy"])), {})[_kind(c["policy"])] = c
    # a rule verdict without a setting (3.2) stands beside every learned setting of its claim
    for (cid, setting), cell in rows.items():
        if setting and "rule" not in cell and (cid, "") in rows:
            cell["rule"] = rows[(cid, "")]["rule"]
    shown = [
        (k, v) for k, v in rows.items() if k[1] or "learned" in v or not _has_settings(rows, k[0])
    ]
    by_kind = {
        kind: [c for c in claims if _kind(c["policy"]) == kind] for kind in ("rule", "learned")
    }
    held = {k: sum(c["holds"] is True for c in v) for k, v in by_kind.items()}
    lines = [
        f"Of the {len(claims)} verdicts, **{held['rule'] + held['learned']} hold**: "
        f"{held['rule']} of {len(by_kind['rule'])} for the agent-based model, "
        f"{held['learned']} of {len(by_kind['learned'])} for the learned agents (each over "
        f"{seeds} training seed{'s' if seeds != 1 else ''}).",
        "",
        "| claim | setting | agent-based model | learned agents |",
        "|---|---|---|---|",
    ]
    for (cid, setting), cell in shown:
        c = next(iter(cell.values()))
        rule = cell.get("rule")
        learned = cell.get("learned")
        lines.append(
            f"| [{cid}](#{slug(_heading(c))}) | {setting or '-'} | "
            f"{'-' if rule is None else _mark(rule['holds'])} | "
            f"{'-' if learned is None else _seeds_cell(learned)} |"
        )
    return lines


def _has_settings(rows: Mapping[tuple[str, str], Any], cid: str) -> bool:
    return any(k[0] == cid and k[1] for k in rows)


def _claim_section(
    cid: str,
    claims: Sequence[Mapping[str, Any]],
    by_seed: Sequence[Mapping[str, Any]],
    seeds: Sequence[int],
    budget_rows: Sequence[Mapping[str, Any]],
) -> list[str]:
    """One claim: the paper's words, our test, a table of our numbers (the agent-based model,
    then each learned policy over its seeds, per seed and in the budget study) and why it
    fails where it does."""
    mine = sorted((c for c in claims if c["id"] == cid), key=lambda c: _kind(c["policy"]) != "rule")
    first = mine[0]
    links = {"map": f"[where the claims hold]({CLAIMS_PAGE})"}
    tests = list(
        dict.fromkeys(
            c["test"]
            for c in [*mine, *by_seed]
            if c["id"] == cid and (_kind(c["policy"]) == "rule" or c.get("train"))
        )
    )
    paper = first["section"]
    if " (paper: " in first["claim"]:
        paper += "; " + first["claim"].split(" (paper: ", 1)[1].rstrip(").")
    lines = ["", f"### {_heading(first)}", "", f"**The paper:** {paper}."]
    if tests:
        lines += ["", "**Our test:** " + "; or, ".join(tests) + "."]
    lines += ["", "| policy | runs | ours | verdict |", "|---|---|---|---|"]
    for c in mine:
        if _kind(c["policy"]) == "rule":
            lines.append(f"| {c['policy']} | - | {c['summary']} | {_mark(c['holds'])} |")
            continue
        n = c["numbers"]
        lines.append(
            f"| {c['policy']} | all {len(seeds)} training seeds | "
            f"{n.get('held', '-')} of {n.get('seeds', len(seeds))} hold | {_mark(c['holds'])} |"
        )
        for s in by_seed:
            if (s["id"], s["policy"]) == (cid, c["policy"]) and s["train"].startswith("seed"):
                lines.append(f"| | {s['train']} | {s['summary']} | {_mark(s['holds'])} |")
        lines += _budget_rows(cid, c["policy"], budget_rows)
    failing = [c for c in mine if c["holds"] is False]
    reasons: dict[str, list[str]] = {}
    for c in failing:
        reasons.setdefault(_why(cid, c["policy"], links) or "", []).append(c["policy"])
    for reason, policies in reasons.items():
        text = reason or f"not analysed on these pages; how it is decided: {_model('2.17')}."
        lines += ["", f"**Why it fails** ({'; '.join(policies)}): {text}"]
    return lines


#: The figure of the budget study (``crestrl.reproduce.figures.budget_figure``).
BUDGET_FIGURE = "budget/budget_measures.png"


def _part_of(path: str) -> str:
    stem = path.split("/")[0]
    return {"fig4": "3.1", "figS1": "3.1", "fig5": "3.2", "fig6": "3.3"}.get(stem, "")


def _figure(path: str) -> list[str]:
    caption = CAPTIONS.get(path, path)
    return ["", f":::{{figure}} {path}", f":alt: {caption}", "", caption, ":::"]


#: How the report names a control run set of the budget study.
CONTROL_NAMES = {"paperfields": "1x on the paper's fields"}


def _budget(rows: Sequence[Mapping[str, Any]], continued: bool = False) -> list[str]:
    """The budget study's table; ``continued``: each multiple trained on from the one before
    (``train.continue_from``), not again from the start."""
    scales = [k.removeprefix("holds_") for k in rows[0] if k.startswith("holds_")]
    controls = [k.removeprefix("control_") for k in rows[0] if k.startswith("control_")]
    controls = [c for c in controls if not c.startswith("summary_")]
    named = [CONTROL_NAMES.get(c, c) for c in controls]
    lines = [
        "",
        "## Does training longer move the collective claims?",
        "",
        (
            "Each collective stage trained on from the first training seed's run to "
            + ", ".join(scales)
            + " its training budget, each multiple continuing the one before (1x: the first "
            "seed's runs above), evaluated on the same starts."
            if continued
            else "Each collective stage trained again from the first training seed at "
            + ", ".join(scales)
            + " its training budget (1x: the first seed's runs above), evaluated on the same "
            "starts."
        )
        + " The numbers at each budget are in each claim's section above and in "
        "`budget/claims.csv`."
        + (
            " The control: the stages that train on the cheap C3a fields (`c3a.scheme = "
            '"window"`) trained again at 1x on the paper\'s fields, the first seed, the same '
            "starts ([docs/model/cheap-fields.md 2.18](../model/cheap-fields.md#model-2.18))."
            if controls
            else ""
        ),
        "",
        "| claim | policy | "
        + " | ".join(scales)
        + " | training more |"
        + "".join(f" {n} |" for n in named),
        "|---|---|" + "---|" * len(scales) + "---|" + "---|" * len(controls),
    ]
    for r in rows:
        cells = [_mark(r[f"holds_{m}"]) for m in scales]
        extra = "".join(f" {_mark(r[f'control_{c}'])} |" for c in controls)
        lines.append(
            f"| {r['claim']} | {r['policy']} | " + " | ".join(cells) + f" | {r['moves']} |" + extra
        )
    return lines


def _budget_rows(cid: str, policy: str, rows: Sequence[Mapping[str, Any]]) -> list[str]:
    out = []
    for r in rows:
        if (r["claim"], r["policy"]) != (cid, policy):
            continue
        for k in r:
            m = k.removeprefix("holds_")
            if k.startswith("holds_") and m != "1x":
                out.append(f"| | seed0 at {m} budget | {r[f'summary_{m}']} | {_mark(r[k])} |")
            c = k.removeprefix("control_")
            if k.startswith("control_") and not c.startswith("summary_"):
                name = CONTROL_NAMES.get(c, c)
                out.append(f"| | seed0, {name} | {r[f'control_summary_{c}']} | {_mark(r[k])} |")
    return out


def _gamma(study: Mapping[str, Any]) -> list[str]:
    favours = {
        "default": "the default gamma (fewer groups stuck)",
        "gamma1": "gamma 1 (fewer groups stuck)",
        "neither": "neither (as many groups stuck)",
        None: "nothing (no seed measured in both settings)",
    }[study["favours"]]
    p, n = study["p"], study["seeds_compared"]
    lines = [
        "",
        "## The paper's gamma = 1 beside ours",
        "",
        "The 3.2 stages (`leaders_cil`, `leaders_coa`) trained again from each seed's 3.1 "
        "network at the paper's gamma = 1, with the time left of the training episode as the "
        "critic's input so that the value stays finite (`leader_agent.time_input`; Pardo et al. "
        "2018), on the same starts "
        f"([docs/model/collective.md 2.12](../model/collective.md#model-2.12)). Over the "
        f"{study['seeds_compared']} seeds the numbers favour **{favours}**: "
        f"{_count(study['never_90_default'])} CoA groups never at 90 % arrived within the "
        f"episode at the default, {_count(study['never_90_gamma1'])} at gamma 1 (two-sided "
        f"signed-rank p over the seeds {'n/a' if p is None else f'{p:.3g}'}; with {n} seeds it "
        f"cannot fall below {2 / 2**n:.3g}, so it describes and decides nothing). "
        "`budget/gamma_seeds.csv` and `budget/gamma_claims.csv` hold the numbers.",
        "",
        "| seed | never 90 %, default | never 90 %, gamma 1 | median steps to 90 %, default "
        "| median, gamma 1 |",
        "|---|---|---|---|---|",
    ]
    for r in study["seeds"]:
        med = [r["median_steps_to_90_default"], r["median_steps_to_90_gamma1"]]
        lines.append(
            f"| {r['train']} | {_count(r['never_90_default'])} | {_count(r['never_90_gamma1'])} "
            f"| {_count(med[0])} | {_count(med[1])} |"
        )
    lines += [
        "",
        "| claim | policy | seeds holding, default | seeds holding, gamma 1 |",
        "|---|---|---|---|",
    ]
    for r in study["claims"]:
        lines.append(
            f"| {r['claim']} | {r['policy']} | {r['holds_default']} of {r['decided_default']} "
            f"| {r['holds_gamma1']} of {r['decided_gamma1']} |"
        )
    return lines


def _attribution(report: Mapping[str, Any]) -> list[str]:
    rows = attribute(report)
    if not rows:
        return []
    lines = [
        "",
        "## What the failing learned claims come down to",
        "",
        "Read off the numbers above for each learned claim that fails: the agent-based model "
        "on the same starts and, where this report has them, the budget study at its largest "
        "multiple, the control on the paper's fields and the gamma comparison; where none of "
        f"them makes it hold, the seeds' spread or what the agents learn ({_model('2.14')} "
        "discusses each).",
        "",
        "| claim | policy | seeds holding | comes down to |",
        "|---|---|---|---|",
    ]
    for r in rows:
        tried = " and ".join(r.get("tried", [])) or "what was studied"
        causes = "; ".join(CAUSES[c].format(tried=tried) for c in r["causes"])
        lines.append(
            f"| {r['claim']} | {r['policy']} | {r['seeds_holding']} of {r['seeds']} | {causes} |"
        )
    return lines


def _training(training: Sequence[Mapping[str, Any]], pretrained: bool) -> list[str]:
    stages: dict[str, dict[str, Mapping[str, Any]]] = {}
    prefixes: list[str] = []
    for t in training:
        prefix, stage = t["run"].split("/", 1)
        if prefix.startswith(f"{GAMMA_CONTROL}-seed"):  # the gamma comparison: rows of its own
            if stage not in GAMMA_STAGES:
                continue  # the seed's own run, reused
            prefix, stage = prefix.split("-", 1)[1], f"{stage} at gamma 1"
        stages.setdefault(stage, {})[prefix] = t
        if prefix not in prefixes:
            prefixes.append(prefix)
    seeds = [p for p in prefixes if p.startswith("seed")]
    scales = [p for p in prefixes if not p.startswith("seed")]
    lines = [
        "",
        "## Training budgets: ours beside the paper's",
        "",
        "World steps each stage trained for (summed over its parallel worlds) and its training "
        f"episodes for each seed ({', '.join(seeds)})"
        + (
            f" and budget-study run ({', '.join(scales)}; "
            + (
                "each multiple continues the one before it, so a cell gives the whole and, "
                "after +, the steps that run added; "
                if any(t.get("continues") for t in training)
                else ""
            )
            + "'=' reuses seed0's run)"
            if scales
            else ""
        )
        + ", beside the paper's budget of the same stage."
        + (
            " Each run's actors ship as `pretrained:RUN` (e.g. `pretrained:seed0/leaders_coa`)."
            if pretrained
            else ""
        ),
        "",
        "| stage | world steps | episodes per seed | "
        + "".join(f"{p} world steps | " for p in scales)
        + "paper |",
        "|---|---|---|" + "---|" * len(scales) + "---|",
    ]
    for stage, runs in stages.items():
        steps = list(dict.fromkeys(_count(runs[p]["world_steps"]) for p in seeds if p in runs))
        episodes = ", ".join(_count(runs[p]["episodes"]) for p in seeds if p in runs)
        cells = []
        for p in scales:
            if p not in runs:
                cells.append("-")
                continue
            t = runs[p]
            reused = pretrained and t["path"] != f"pretrained:{t['run']}"
            if reused:
                cells.append("=")
            elif t.get("continues") and t.get("world_steps_total") is not None:
                cells.append(f"{_count(t['world_steps_total'])} (+{_count(t['world_steps'])})")
            else:
                cells.append(_count(t["world_steps"]))
        paper = next(iter(runs.values()))["paper"]
        lines.append(
            f"| {stage} | {' / '.join(steps)} | {episodes} | "
            + "".join(f"{c} | " for c in cells)
            + f"{paper} |"
        )
    return lines


def source_check_md(report: Mapping[str, Any]) -> list[str]:
    """The section comparing the report with the one its pretrained set was exported from:
    ``report["source_check"]``, which :func:`crestrl.reproduce.report.append_source_check`
    writes."""
    check = report["source_check"]
    source = check["source"]
    lines = [
        "",
        "## Against the report this pretrained set was exported from",
        "",
        f"That report (evaluation budget `{source['budget']}`, seed {source['seed']}) decided "
        f"{source['verdicts']} verdicts (claims over all seeds, per seed and in the budget "
        f"study). Of the {check['compared']} that both reports decide, "
        f"**{check['same_verdict']} have the same verdict** and {check['same_numbers']} the "
        "same numbers to the reported digits; "
        f"{check['not_evaluated_here']} of that report's verdicts were not evaluated here.",
    ]
    if (source["budget"], source["seed"]) != (report["budget"], report["seed"]):
        lines += [
            "",
            f"This run used evaluation budget `{report['budget']}` and seed {report['seed']}, so "
            "its starts differ and the numbers are not expected to match.",
        ]
    if check["differ"]:
        lines += ["", "| verdict | here | there |", "|---|---|---|"]
        for d in check["differ"]:
            lines.append(
                f"| {d['verdict']} | {_mark(d['holds'])}: {d['summary']} | "
                f"{_mark(d['reference_holds'])}: {d['reference_summary']} |"
            )
    return lines


def _times(report: Mapping[str, Any]) -> str:
    """Training and evaluation apart, and the parts' own minutes (reports before they were
    recorded: nothing)."""
    if "training_minutes" not in report:
        return ""
    text = (
        f" (training {report['training_minutes']:.1f}, evaluation "
        f"{report['evaluation_minutes']:.1f}"
    )
    # every stage once (a run reused by several keys is counted once), whenever it trained
    runs = {t["path"]: t.get("wall_seconds") for t in report.get("training", [])}
    stages = [v for v in runs.values() if v is not None]
    if stages and not report.get("pretrained"):
        text += (
            f"; the {len(stages)} training stages took {sum(stages) / 60:.1f} min in all, each "
            "on one core, whenever it trained"
        )
    parts = [v for v in (report.get("parts_minutes") or {}).values() if v is not None]
    if parts:
        text += (
            f"; the {len(parts)} evaluated parts of 3.2 and 3.3 took {sum(parts):.1f} min in "
            "all, each counted when it was evaluated, in this invocation or an earlier one"
        )
    return text + ")"


def _numerics(report: Mapping[str, Any]) -> str:
    """A sentence for a report run in portable numerics (none for the native mode)."""
    if not (report.get("numerics") or {}).get("portable"):
        return ""
    return (
        " Trained and evaluated in portable numerics (`crestrl reproduce --portable`): the "
        "same bits on any x86-64 CPU."
    )


def report_md(report: Mapping[str, Any]) -> str:
    """The Markdown report of a ``report.json`` (see the module)."""
    claims = report["claims"]
    by_seed = report.get("claims_by_seed", [])
    seeds = report["train_seeds"]
    budget_rows = report.get("budget_study", [])
    source = (
        f"the pretrained set `{report['pretrained']['set']}` (trained at budget "
        f"`{report['pretrained']['budget']}`), evaluated without training"
        if report.get("pretrained")
        else "runs trained here"
    )
    lines = [
        "# The paper's claims beside our numbers",
        "",
        f"`crestrl reproduce {' '.join(report['targets'])}` at evaluation budget "
        f"`{report['budget']}`, seed {report['seed']} (the starts): "
        f"{report['wall_minutes']:.1f} min on the machine that ran it{_times(report)}. "
        "Learned agents: "
        f"{source}; {len(seeds)} training seed{'s' if len(seeds) != 1 else ''} "
        f"({', '.join(map(str, seeds))}).{_numerics(report)}",
        "",
        "## Summary",
        "",
        *_summary(claims, len(seeds)),
        "",
        "How to read it: the *agent-based model* ('rule' below) is the paper's "
        "gradient-following model ({term}`agent-based model`); the *learned agents* are the "
        "{term}`DDPG` policies, on the same starts (every case compared starts from the same "
        "initial configurations). A learned claim holds only when it holds for every "
        "{term}`training seed`: it fails when one seed fails, and is n/a when none fails but "
        f"some have too little data to decide ({_model('2.17')}). The setting names the no-CoA "
        "case of 3.2 and the follower rule of 3.3. Each claim's section below gives the "
        "paper's words, our test, our numbers per policy and seed, and where it fails, why.",
    ]
    figures = report.get("figures", [])
    for part, (title, intro) in _PARTS.items():
        ids = list(dict.fromkeys(c["id"] for c in claims if c["section"].startswith(part)))
        if not ids:
            continue
        lines += ["", f"## {title}", "", intro]
        for cid in ids:
            lines += _claim_section(cid, claims, by_seed, seeds, budget_rows)
        for f in figures:
            if _part_of(f) == part and f.endswith(".png"):
                lines += _figure(f)
    if budget_rows:
        continued = any(t.get("continues") for t in report.get("training") or ())
        lines += _budget(budget_rows, continued)
        lines += [line for f in figures if f == BUDGET_FIGURE for line in _figure(f)]
    if report.get("gamma_study"):
        lines += _gamma(report["gamma_study"])
    lines += _attribution(report)
    if report.get("training"):
        lines += _training(report["training"], bool(report.get("pretrained")))
    videos = [f for f in figures if not f.endswith(".png")]
    if videos:
        lines += ["", "## Videos", ""] + [f"- [{v}]({v})" for v in videos]
    lines += [
        "",
        "## Files",
        "",
        "The numbers behind each figure are in the CSV and JSON files beside it; "
        "`report.json` holds every claim with its numbers and verdict (`claims_by_seed`: per "
        "training seed; `budget_study`; `training`).",
    ]
    if report.get("source_check"):
        lines += source_check_md(report)
    return "\n".join(lines) + "\n"
