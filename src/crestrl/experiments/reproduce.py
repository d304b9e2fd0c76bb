"""``crestrl reproduce``: train what the paper's figures need, measure every claim, write a report.

Targets: ``fig4`` and ``figS1`` (3.1, one leader), ``fig5`` (3.2, ten leaders with and without
co-attraction), ``fig6`` (3.3, leaders and followers from four kinds of start), ``videos``
(S1-S7) and ``all``. Each target writes ``DIR/<target>/`` with its PNG figures and the numbers
behind them (CSV and JSON); ``DIR/report.md`` and ``DIR/report.json`` put every claim of the
paper beside our numbers, for the learned policies and for the agent-based model (the
gradient rule) on the same cases and the same initial configurations, with the test used and
whether the claim holds. A claim that does not hold is reported as not holding.

Training runs in stages (``STAGES``), each initialised from the one before as in the paper
(3.1 networks -> 3.2; leaders, then followers, for 3.3). ``--runs NAME=RUN`` reuses a finished
run for a stage; stages already finished in ``DIR/runs`` are reused when their resolved config
is the same. Episode ``k`` of a case starts from the same generator in every case compared
(``crestrl.seeding.episode_generators(seed, k)``), so CIL and CoA, and the learned policy and
the rule, start from identical configurations.
"""

from __future__ import annotations

import math
import shutil
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import mannwhitneyu, wilcoxon
from tqdm import tqdm

from crestrl import metrics
from crestrl.config import Config, load_config
from crestrl.errors import ConfigError, CrestrlError
from crestrl.experiments.plan import NEEDS, STAGES, TARGETS, Stage
from crestrl.experiments.simulate import SimulationResult, simulate
from crestrl.io import atomic
from crestrl.io.rundir import check_can_write
from crestrl.kinds import FOLLOWER, LEADER
from crestrl.policies import GradientPolicy
from crestrl.policies.learned import LearnedPolicy

__all__ = ["BUDGETS", "STAGES", "TARGETS", "Budget", "Stage", "reproduce"]

#: Two cells are in contact for the cluster counts when their centres are closer than this
#: many mean diameters: a little above one, as pressed cells sit just apart (docs/model.md 2.13).
CONTACT_FACTOR = 1.1


#: The four kinds of start of 3.3 (Videos S4-S7), as config overrides of leaders_followers.
START_KINDS: dict[str, tuple[str, ...]] = {
    "mixed": (),  # the scenario's own: every cell uniform in [2.5, 7.5] x [0.5, 3.5]
    "leaders_front": (
        "start.leader_region=[2.5, 7.5, 2.5, 3.5]",
        "start.follower_region=[2.5, 7.5, 0.5, 2.5]",
    ),
    "leaders_behind": (
        "start.leader_region=[2.5, 7.5, 0.5, 1.5]",
        "start.follower_region=[2.5, 7.5, 1.5, 3.5]",
    ),
    "spread": ("start.region=[0.5, 9.5, 0.5, 4.5]",),
}


@dataclass(frozen=True)
class Budget:
    """How much work each part gets; ``train`` maps stage -> env steps (None: the config's)."""

    name: str
    train: dict[str, int | None]
    s1_episodes: int
    episodes_32: int
    episodes_33_per_kind: int
    max_steps_32: int
    max_steps_33: int
    video_stride: int
    extra_sets: dict[str, tuple[str, ...]] = field(default_factory=dict)


BUDGETS: dict[str, Budget] = {
    "full": Budget(
        name="full",
        train={
            "single_leader": None,
            "leaders_cil": 200_000,
            "leaders_coa": 360_000,
            "single_leader_row": None,
            "leaders_followers_leaders": 32_000,
            "leaders_followers": 32_000,
            "leaders_followers_leader_c3a": 32_000,
        },
        s1_episodes=10_000,
        episodes_32=50,
        episodes_33_per_kind=13,
        max_steps_32=1500,
        max_steps_33=6000,
        video_stride=2,
    ),
    # Small budgets that exercise every code path in minutes; the numbers mean little.
    "quick": Budget(
        name="quick",
        train={
            "single_leader": 120_000,
            "leaders_cil": 4_000,
            "leaders_coa": 2_000,
            "single_leader_row": 60_000,
            "leaders_followers_leaders": 800,
            "leaders_followers": 800,
            "leaders_followers_leader_c3a": 800,
        },
        s1_episodes=100,
        episodes_32=6,
        episodes_33_per_kind=2,
        max_steps_32=600,
        max_steps_33=200,
        video_stride=8,
        extra_sets={
            "single_leader": ("leader_agent.learning_starts=2000", "train.eval_every=0"),
            "single_leader_row": ("leader_agent.learning_starts=2000", "train.eval_every=0"),
            "leaders_cil": ("train.n_worlds=4", "leader_agent.learning_starts=500"),
            "leaders_coa": ("train.n_worlds=4", "leader_agent.learning_starts=500"),
            "leaders_followers_leaders": ("train.n_worlds=4", "leader_agent.learning_starts=200"),
            "leaders_followers": ("train.n_worlds=4", "follower_agent.learning_starts=200"),
            "leaders_followers_leader_c3a": (
                "train.n_worlds=4",
                "follower_agent.learning_starts=200",
            ),
        },
    ),
}


# ---------------------------------------------------------------------------- training


def stages_for(targets: Sequence[str], given: Collection[str] = ()) -> list[str]:
    """The training stages the targets need, each after the stages it starts from.

    A stage in ``given`` (a finished run passed with ``--runs``) needs nothing before it.
    """
    order: list[str] = []

    def add(name: str) -> None:
        if name in order:
            return
        init = STAGES[name].init
        if init is not None and name not in given:
            add(init)
        order.append(name)

    for t in targets:
        for name in NEEDS[t]:
            add(name)
    return order


def stage_config(name: str, budget: Budget, seed: int, init_run: Path | None) -> Config:
    st = STAGES[name]
    sets = [*st.sets, *budget.extra_sets.get(name, ())]
    steps = budget.train.get(name)
    if steps is not None:
        sets.append(f"train.total_env_steps={steps}")
    if init_run is not None:
        sets.append(f"train.init_from={str(init_run)!r}")
    cfg = load_config(st.scenario, sets)
    return cfg.replace(seed=seed)


def _finished(run: Path) -> bool:
    return (run / "final" / "training.json").exists()


def train_stages(
    names: Sequence[str],
    out: Path,
    budget: Budget,
    seed: int,
    given: dict[str, Path],
    log: Callable[[str], None],
) -> dict[str, Path]:
    """Train (or reuse) every stage in ``names``; returns stage -> run directory."""
    from crestrl.experiments.metadata import write_run_metadata
    from crestrl.training.trainer import train_run

    runs: dict[str, Path] = {}
    for name in names:
        if name in given:
            runs[name] = given[name]
            log(f"stage {name}: reusing {given[name]}")
            continue
        init = STAGES[name].init
        cfg = stage_config(name, budget, seed, runs[init].resolve() if init else None)
        run = out / "runs" / name
        if _finished(run) and (run / "config.toml").read_text() == cfg.to_toml():
            runs[name] = run
            log(f"stage {name}: already trained in {run}")
            continue
        if run.exists():
            shutil.rmtree(run)
        run.mkdir(parents=True)
        write_run_metadata(run, cfg, command=["crestrl reproduce", name])
        t0 = time.perf_counter()
        with tqdm(
            total=cfg.train.total_env_steps, desc=f"train {name}", unit="step", unit_scale=True
        ) as bar:
            train_run(cfg, run, progress=_ticker(bar), evaluate=_no_eval)
        log(
            f"stage {name}: trained {cfg.train.total_env_steps} env steps in "
            f"{time.perf_counter() - t0:.0f} s -> {run}"
        )
        runs[name] = run
    return runs


def _ticker(bar: Any) -> Callable[[Any], None]:
    def tick(trainer: Any) -> None:
        bar.n = trainer.c.env_steps
        bar.refresh()

    return tick


def _no_eval(trainer: Any) -> dict[str, float]:
    del trainer
    return {}


# ---------------------------------------------------------------------------- evaluation


def _learned(config: Config, run: Path) -> Callable[[Any], LearnedPolicy]:
    from crestrl.training.trainer import load_agents

    agents = load_agents(run)
    target = load_config(run / "config.toml").train.use_target_actor
    return lambda world: LearnedPolicy(config, agents, target=target)


def _rule(world: Any) -> GradientPolicy:
    return GradientPolicy(world.w_local)


def _episodes(
    config: Config,
    factory: Callable[[Any], Any],
    episodes: int,
    seed: int,
    desc: str,
    *,
    c3a_every: int = 0,
    keep: int | None = None,
) -> SimulationResult:
    bar = tqdm(total=episodes, desc=desc, unit="ep")
    with bar:
        return simulate(
            config,
            factory,
            episodes,
            seed,
            save_trajectories=episodes if keep is None else keep,
            c3a_every=c3a_every,
            batch=min(episodes, 32),
            progress=lambda k, ep: bar.update(1),
        )


def _v0(config: Config) -> float:
    p = config.physics
    return metrics.terminal_speed(p.force_gain, p.mass, p.tau)


def _episode_rows(res: SimulationResult, config: Config, **labels: Any) -> list[dict[str, Any]]:
    rows = []
    reference: metrics.ProgressReference = (
        "row" if config.placodes.layout == "top_row" else "nearest_placode"
    )
    for k, ep in enumerate(res.episodes):
        traj = ep.trajectory
        assert traj is not None
        summary = metrics.summarize(
            traj, v0=_v0(config), reference=reference, contact_factor=CONTACT_FACTOR
        )
        row: dict[str, Any] = {**labels, "episode": k, "steps": ep.steps, **summary}
        kinds = traj.kinds[: config.n_cells]
        arr = np.array([-1 if s is None else s for s in ep.arrival_steps])
        row["leaders_all_arrived"] = bool(np.all(arr[kinds == LEADER] >= 0))
        row["all_arrived"] = bool(np.all(arr >= 0))
        if config.followers.count:
            clusters = metrics.cluster_count(traj, contact_factor=CONTACT_FACTOR, select=FOLLOWER)
            for t in (100, 500):
                row[f"follower_clusters_at_{t}"] = int(clusters[min(t, len(clusters) - 1)])
        rows.append(row)
    return rows


def _fmt(x: Any, spec: str = ".3g") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, bool):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    return format(float(x), spec)


@dataclass
class Claim:
    """One paper claim measured for one policy."""

    id: str
    section: str
    claim: str
    policy: str
    test: str
    numbers: dict[str, Any]
    holds: bool | None
    summary: str

    def as_json(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "section": self.section,
            "claim": self.claim,
            "policy": self.policy,
            "test": self.test,
            "numbers": _jsonable(self.numbers),
            "holds": self.holds,
            "summary": self.summary,
        }


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating | float):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def _paired_one_sided(a: Sequence[float], b: Sequence[float], alternative: str) -> float | None:
    """Wilcoxon signed-rank p of a vs b (paired), or None when it cannot be computed."""
    x, y = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 2 or np.all(x[ok] == y[ok]):
        return None
    return float(wilcoxon(x[ok], y[ok], alternative=alternative).pvalue)


def _nan(fn: Callable[..., Any], values: Sequence[float]) -> float:
    """``fn`` over the finite values, NaN (without a warning) when there are none."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    return float(fn(v)) if v.size else math.nan


def _nanmedian(v: Any) -> float:
    return _nan(np.median, list(np.ravel(v)))


def _nanmean(v: Any) -> float:
    return _nan(np.mean, list(np.ravel(v)))


def _nanmax(v: Any) -> float:
    return _nan(np.max, list(np.ravel(v)))


def _col(rows: list[dict[str, Any]], key: str) -> list[float]:
    return [math.nan if r.get(key) is None else float(r[key]) for r in rows]


# ---- 3.1


def fig4_and_s1(
    run: Path, out: Path, budget: Budget, seed: int, targets: Sequence[str]
) -> list[Claim]:
    from crestrl.experiments.evaluate import (
        DIRECTION_ARRAYS,
        arrival_comparison,
        direction_errors,
        write_evaluation_figures,
        write_evaluation_tables,
    )
    from crestrl.training.trainer import load_agents

    cfg = load_config(run / "config.toml")
    agents = load_agents(run)
    target = cfg.train.use_target_actor
    result: dict[str, Any] = dict(direction_errors(cfg, agents["leader"], target=target))
    bar = tqdm(total=budget.s1_episodes, desc="3.1 arrivals", unit="ep")
    with bar:
        result.update(
            arrival_comparison(
                cfg,
                agents,
                budget.s1_episodes,
                seed,
                target=target,
                progress=lambda k, ep: bar.update(1),
            )
        )
    summary = {k: v for k, v in result.items() if k not in DIRECTION_ARRAYS}
    claims: list[Claim] = []
    for t in ("fig4", "figS1"):
        if t in targets:
            (out / t).mkdir(parents=True, exist_ok=True)
    if "fig4" in targets:
        d = out / "fig4"
        write_evaluation_tables({k: result[k] for k in DIRECTION_ARRAYS}, d)
        atomic.write_json(
            d / "directions.json", {k: v for k, v in summary.items() if "direction" in k}
        )
        write_evaluation_figures(result, d, which=("fig4",))
        err = summary["direction_error_deg"]
        claims.append(
            Claim(
                "3.1-directions",
                "3.1 (Fig. 4)",
                "The learned force directions point to the placode, close to the Sdf1 gradient.",
                "learned",
                "mean absolute angle to the gradient on a 20 x 20 grid < 5 deg",
                {
                    "direction_error_deg": err,
                    "interior_deg": summary["direction_error_interior_deg"],
                    "near_wall_deg": summary["direction_error_near_wall_deg"],
                    "vs_straight_line_deg": summary["direction_error_straight_deg"],
                },
                bool(err < 5.0),
                f"{err:.2f} deg (interior {summary['direction_error_interior_deg']:.2f}, "
                f"near walls {summary['direction_error_near_wall_deg']:.2f})",
            )
        )
    if "figS1" in targets:
        d = out / "figS1"
        write_evaluation_tables(summary, d)
        atomic.write_json(
            d / "arrivals.json",
            {k: v for k, v in summary.items() if "arrival_steps" not in k or "mean" in k},
        )
        write_evaluation_figures(summary, d, which=("figS1",))
        m, mb, p = (
            summary["mean_arrival_steps"],
            summary["baseline_mean_arrival_steps"],
            summary["mannwhitney_p"],
        )
        frac = summary["arrived_fraction"]
        rel = (m / mb - 1.0) if m and mb else None
        holds = bool(
            rel is not None and abs(rel) < 0.03 and p is not None and p > 0.05 and frac >= 0.99
        )
        claims.append(
            Claim(
                "3.1-arrival",
                "3.1 (Fig. S1)",
                "Steps to reach the placode do not differ between DDPG and the agent-based "
                "model (paper: 158.87 vs 160.03, Mann-Whitney p = 0.148).",
                "learned vs rule",
                f"{budget.s1_episodes} shared starts: two-sided Mann-Whitney p > 0.05, means "
                "within 3 %, arrived >= 0.99",
                {
                    "mean_arrival_steps": m,
                    "baseline_mean_arrival_steps": mb,
                    "relative_difference": rel,
                    "mannwhitney_p": p,
                    "arrived_fraction": frac,
                },
                holds,
                f"{_fmt(m, '.2f')} vs {_fmt(mb, '.2f')} steps ({_fmt(rel, '+.2%')}), "
                f"p = {_fmt(p)}, arrived {frac:.4f}",
            )
        )
    return claims


# ---- 3.2


def fig5(
    runs: dict[str, Path] | None, out: Path, budget: Budget, seed: int
) -> tuple[list[Claim], dict[str, SimulationResult]]:
    d = out / "fig5"
    d.mkdir(parents=True, exist_ok=True)
    cases = {"cil": "leaders_cil", "coa": "leaders_coa"}
    rows: list[dict[str, Any]] = []
    results: dict[str, SimulationResult] = {}
    configs: dict[str, Config] = {}
    for case, scen in cases.items():
        cfg = load_config(scen, [f"episode.max_steps={budget.max_steps_32}"]).replace(seed=seed)
        configs[case] = cfg
        policies: list[tuple[str, Callable[[Any], Any]]] = [("rule", _rule)]
        if runs is not None:
            policies.insert(0, ("learned", _learned(cfg, runs[scen])))
        for pol, factory in policies:
            res = _episodes(cfg, factory, budget.episodes_32, seed, f"3.2 {case} {pol}")
            results[f"{case}/{pol}"] = res
            rows.extend(_episode_rows(res, cfg, case=case, policy=pol))
    _write_rows(d / "episodes.csv", rows)
    claims: list[Claim] = []
    for pol in ("learned", "rule"):
        sel = {c: [r for r in rows if r["case"] == c and r["policy"] == pol] for c in cases}
        if not sel["cil"]:
            continue
        claims.extend(_claims_32(sel["cil"], sel["coa"], pol, budget))
    atomic.write_json(d / "claims.json", [c.as_json() for c in claims])
    _figure_5(results, rows, configs, d)
    return claims, results


def _claims_32(
    cil: list[dict[str, Any]], coa: list[dict[str, Any]], pol: str, budget: Budget
) -> list[Claim]:
    t_cil, t_coa = _col(cil, "steps_to_90pct"), _col(coa, "steps_to_90pct")
    # An episode that never reached 90 % took longer than the cap: for the "slower" test it
    # counts as cap + 1 (censored), so a case that mostly never arrives still gets a p-value.
    cap = float(budget.max_steps_32 + 1)
    c_cil = [cap if math.isnan(t) else t for t in t_cil]
    c_coa = [cap if math.isnan(t) else t for t in t_coa]
    ratio = np.asarray(c_coa) / np.asarray(c_cil)
    med_ratio = _nan(np.median, ratio)
    p_slow = _paired_one_sided(c_coa, c_cil, "greater")
    nn_cil, nn_coa = (
        _col(cil, "nearest_neighbour_distance"),
        _col(coa, "nearest_neighbour_distance"),
    )
    drop = 1.0 - float(_nanmean(nn_coa)) / float(_nanmean(nn_cil))
    p_nn = _paired_one_sided(nn_coa, nn_cil, "less")
    all_t = np.array(t_cil + t_coa)
    within = bool(np.all(np.isfinite(all_t)) and _nanmax(all_t) <= 1500)
    n = len(cil)
    clusters = (float(_nanmean(_col(cil, "clusters"))), float(_nanmean(_col(coa, "clusters"))))
    rg = (
        float(_nanmean(_col(cil, "radius_of_gyration"))),
        float(_nanmean(_col(coa, "radius_of_gyration"))),
    )
    return [
        Claim(
            "3.2-slower",
            "3.2 (Fig. 5)",
            "With co-attraction the leaders migrate more slowly.",
            pol,
            f"{n} paired episodes: steps until 90 % arrived (never: cap + 1), one-sided "
            "paired Wilcoxon p < 0.01 and median CoA/CIL ratio >= 1.02",
            {
                "median_steps_to_90pct_cil": float(np.median(c_cil)),
                "median_steps_to_90pct_coa": float(np.median(c_coa)),
                "never_reached_90pct_cil": int(sum(math.isnan(t) for t in t_cil)),
                "never_reached_90pct_coa": int(sum(math.isnan(t) for t in t_coa)),
                "median_ratio": med_ratio,
                "wilcoxon_p": p_slow,
                "mannwhitney_p_unpaired": _mw(t_coa, t_cil, "greater"),
            },
            bool(p_slow is not None and p_slow < 0.01 and med_ratio >= 1.02),
            f"median {np.median(c_coa):.0f} vs {np.median(c_cil):.0f} steps, ratio "
            f"{med_ratio:.3f}, p = {_fmt(p_slow)}; never 90 %: "
            f"{sum(math.isnan(t) for t in t_coa)} vs {sum(math.isnan(t) for t in t_cil)}",
        ),
        Claim(
            "3.2-cluster",
            "3.2 (Fig. 5)",
            "With co-attraction the leaders cluster.",
            pol,
            "mean nearest-neighbour distance over steps 50-150 at least 8 % smaller with CoA, "
            "one-sided paired Wilcoxon p < 0.01",
            {
                "nn_distance_cil": float(_nanmean(nn_cil)),
                "nn_distance_coa": float(_nanmean(nn_coa)),
                "relative_drop": drop,
                "wilcoxon_p": p_nn,
                "clusters_cil_coa": clusters,
                "radius_of_gyration_cil_coa": rg,
            },
            bool(p_nn is not None and p_nn < 0.01 and drop >= 0.08),
            f"{_nanmean(nn_coa):.3f} vs {_nanmean(nn_cil):.3f} ({drop:+.1%} smaller), "
            f"p = {_fmt(p_nn)}; clusters {clusters[1]:.2f} vs {clusters[0]:.2f}",
        ),
        Claim(
            "3.2-arrive",
            "3.2 (Fig. 5)",
            "The leaders reach the placode in both cases.",
            pol,
            f"every episode reaches 90 % arrived within 1,500 steps (cap {budget.max_steps_32})",
            {
                "max_steps_to_90pct": float(_nanmax(all_t)) if np.isfinite(all_t).any() else None,
                "episodes_not_reaching_90pct": int((~np.isfinite(all_t)).sum()),
            },
            within,
            f"slowest {_fmt(float(_nanmax(all_t)) if np.isfinite(all_t).any() else None)} "
            f"steps; {int((~np.isfinite(all_t)).sum())} of {all_t.size} never reached 90 %",
        ),
    ]


def _mw(a: Sequence[float], b: Sequence[float], alternative: str) -> float | None:
    x, y = np.asarray(a, float), np.asarray(b, float)
    x, y = x[np.isfinite(x)], y[np.isfinite(y)]
    if not (x.size and y.size):
        return None
    return float(mannwhitneyu(x, y, alternative=alternative).pvalue)


# ---- 3.3


def fig6(
    runs: dict[str, Path] | None, out: Path, budget: Budget, seed: int
) -> tuple[list[Claim], dict[str, SimulationResult]]:
    d = out / "fig6"
    d.mkdir(parents=True, exist_ok=True)
    rules = {"paper": "leaders_followers", "leader_c3a": "leaders_followers_leader_c3a"}
    rows: list[dict[str, Any]] = []
    results: dict[str, SimulationResult] = {}
    configs: dict[str, Config] = {}
    for rule, scen in rules.items():
        for kind, sets in START_KINDS.items():
            cfg = load_config(scen, [*sets, f"episode.max_steps={budget.max_steps_33}"])
            cfg = cfg.replace(seed=seed)
            configs[f"{rule}/{kind}"] = cfg
            policies: list[tuple[str, Callable[[Any], Any]]] = [("rule", _rule)]
            if runs is not None:
                policies.insert(0, ("learned", _learned(cfg, runs[scen])))
            for pol, factory in policies:
                res = _episodes(
                    cfg, factory, budget.episodes_33_per_kind, seed, f"3.3 {rule} {kind} {pol}"
                )
                results[f"{rule}/{kind}/{pol}"] = res
                rows.extend(_episode_rows(res, cfg, rule=rule, kind=kind, policy=pol))
    _write_rows(d / "episodes.csv", rows)
    claims: list[Claim] = []
    for pol in ("learned", "rule"):
        for rule in rules:
            sel = [r for r in rows if r["policy"] == pol and r["rule"] == rule]
            if sel:
                claims.extend(_claims_33(sel, pol, rule, budget))
    atomic.write_json(d / "claims.json", [c.as_json() for c in claims])
    _figure_6(results, rows, configs, d)
    return claims, results


def _by_kind(rows: list[dict[str, Any]], key: str) -> dict[str, float]:
    out = {}
    for kind in START_KINDS:
        vals = [float(r[key]) for r in rows if r["kind"] == kind and r.get(key) is not None]
        out[kind] = float(np.mean(vals)) if vals else math.nan
    return out


def _claims_33(rows: list[dict[str, Any]], pol: str, rule: str, budget: Budget) -> list[Claim]:
    label = "paper's follower rule" if rule == "paper" else "followers sense leader C3a (option)"
    who = f"{pol}, {label}"
    lfi = _by_kind(rows, "leader_front_index")
    lfi_mean = float(_nanmean(list(lfi.values())))
    c100 = _by_kind(rows, "follower_clusters_at_100")
    c500 = _by_kind(rows, "follower_clusters_at_500")
    m100 = float(np.mean([r["follower_clusters_at_100"] for r in rows]))
    m500 = float(np.mean([r["follower_clusters_at_500"] for r in rows]))
    lead = _by_kind(rows, "leaders_all_arrived")
    lead_all = float(np.mean([r["leaders_all_arrived"] for r in rows]))
    every = _by_kind(rows, "all_arrived")
    every_all = float(np.mean([r["all_arrived"] for r in rows]))
    spread = max(every.values()) - min(every.values())
    n = len(rows)
    kinds_txt = ", ".join(f"{k} {v:.2f}" for k, v in lfi.items())
    claims = [
        Claim(
            "3.3-lead",
            "3.3 (Fig. 6)",
            "The leaders act as trailblazers: they lead the followers.",
            who,
            f"{n} episodes over {len(START_KINDS)} kinds of start: leader-front index >= 0.85 "
            "on average and >= 0.7 for every kind",
            {"leader_front_index_by_kind": lfi, "mean": lfi_mean},
            bool(lfi_mean >= 0.85 and min(lfi.values()) >= 0.7),
            f"mean {lfi_mean:.2f} ({kinds_txt})",
        ),
        Claim(
            "3.3-group",
            "3.3 (Fig. 6)",
            "Leaders and followers group early.",
            who,
            f"follower clusters (contact within {CONTACT_FACTOR} diameters) at most 4 at step "
            "100 and at most 3 at step 500, mean over episodes",
            {
                "follower_clusters_at_100": m100,
                "follower_clusters_at_500": m500,
                "by_kind_at_100": c100,
                "by_kind_at_500": c500,
            },
            bool(m100 <= 4 and m500 <= 3),
            f"{m100:.2f} at step 100, {m500:.2f} at step 500",
        ),
        Claim(
            "3.3-leaders-arrive",
            "3.3 (Fig. 6)",
            "The leaders reach the placodes.",
            who,
            f"all leaders arrive within {budget.max_steps_33} steps in >= 95 % of episodes",
            {"fraction": lead_all, "by_kind": lead},
            bool(lead_all >= 0.95),
            f"{lead_all:.2f} of episodes ("
            + ", ".join(f"{k} {v:.2f}" for k, v in lead.items())
            + ")",
        ),
        Claim(
            "3.3-all-arrive",
            "3.3 (Fig. 6, Videos S3-S7)",
            "All NC cells reach the placodes, whatever the initial distribution.",
            who,
            f"all NC cells arrive within {budget.max_steps_33} steps in >= 90 % of episodes, "
            "the fraction of each kind of start within 0.1 of the others",
            {"fraction": every_all, "by_kind": every, "spread": spread},
            bool(every_all >= 0.9 and spread <= 0.1),
            f"{every_all:.2f} of episodes ("
            + ", ".join(f"{k} {v:.2f}" for k, v in every.items())
            + ")",
        ),
    ]
    return claims


# ---------------------------------------------------------------------------- figures


def _write_rows(path: Path, rows: list[dict[str, Any]]) -> None:
    keys: list[str] = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    atomic.write_csv(path, keys, [[_csv(r.get(k)) for k in keys] for r in rows])


def _csv(v: Any) -> Any:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return ""
    return v


def _snapshot(ax: Any, traj: Any, frame: int, title: str) -> None:
    from matplotlib.patches import Circle

    from crestrl.kinds import ARRIVED, KIND_COLOURS, PLACODE, REMOVED

    f = min(frame, traj.n_frames - 1)
    pos, st, kinds = traj.positions[f], traj.states[f], traj.kinds
    for i in range(len(kinds)):
        if st[i] == REMOVED:
            continue
        face = KIND_COLOURS[int(kinds[i])]
        circle = Circle(
            pos[i],
            traj.diameters[i] / 2,
            facecolor=face,
            edgecolor="black" if st[i] == ARRIVED and kinds[i] != PLACODE else face,
            alpha=0.55 if st[i] == ARRIVED and kinds[i] != PLACODE else 0.95,
            lw=0.8,
        )
        ax.add_patch(circle)
    ax.set_xlim(0, traj.box)
    ax.set_ylim(0, traj.box)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"{title}, step {int(traj.steps[f])}", fontsize=9)


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> None:
    from crestrl.drawing.figures import save_png

    fig.tight_layout()
    save_png(fig, path)


def _figure_5(
    results: dict[str, SimulationResult], rows: list[dict[str, Any]], configs: Any, d: Path
) -> None:
    plt = _pyplot()
    pol = "learned" if "cil/learned" in results else "rule"
    fig, axes = plt.subplots(2, 3, figsize=(10, 6.8))
    for r, case in enumerate(("cil", "coa")):
        traj = results[f"{case}/{pol}"].episodes[0].trajectory
        name = "CIL only" if case == "cil" else "CIL + CoA"
        for c, frame in enumerate((0, 60, 150)):
            _snapshot(axes[r][c], traj, frame, f"{name} ({pol})")
    _save(fig, d / "fig5_snapshots.png")
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.8))
    for i, (key, label) in enumerate(
        (
            ("steps_to_90pct", "steps until 90 % arrived"),
            ("nearest_neighbour_distance", "nearest-neighbour distance, steps 50-150"),
            ("clusters", "contact clusters, steps 50-150"),
        )
    ):
        data, labels = [], []
        for p in ("learned", "rule"):
            for case in ("cil", "coa"):
                vals = [
                    v
                    for v in _col([r for r in rows if r["case"] == case and r["policy"] == p], key)
                    if math.isfinite(v)
                ]
                if vals:
                    data.append(vals)
                    labels.append(f"{case.upper()}\n{p}")
        axes[i].boxplot(data)
        axes[i].set_xticks(range(1, len(labels) + 1), labels, fontsize=8)
        axes[i].set_title(label, fontsize=9)
    _save(fig, d / "fig5_metrics.png")


def _figure_6(
    results: dict[str, SimulationResult], rows: list[dict[str, Any]], configs: Any, d: Path
) -> None:
    plt = _pyplot()
    pol = "learned" if "paper/mixed/learned" in results else "rule"
    fig, axes = plt.subplots(2, 4, figsize=(12, 6.6))
    for r, rule in enumerate(("paper", "leader_c3a")):
        traj = results[f"{rule}/mixed/{pol}"].episodes[0].trajectory
        assert traj is not None
        name = "paper rule" if rule == "paper" else "leader C3a"
        last = traj.n_frames - 1
        for c, frame in enumerate((0, 100, 500, last)):
            _snapshot(axes[r][c], traj, frame, f"{name} ({pol})")
    _save(fig, d / "fig6_snapshots.png")
    fig, axes = plt.subplots(1, 4, figsize=(14, 3.8))
    kinds = list(START_KINDS)
    x = np.arange(len(kinds))
    series = [(p, r) for p in ("learned", "rule") for r in ("paper", "leader_c3a")]
    width = 0.8 / len(series)
    for i, (key, label) in enumerate(
        (
            ("leader_front_index", "leader-front index"),
            ("follower_clusters_at_500", "follower clusters at step 500"),
            ("leaders_all_arrived", "all leaders arrived (fraction)"),
            ("all_arrived", "all NC cells arrived (fraction)"),
        )
    ):
        for j, (p, rule) in enumerate(series):
            sel = [r for r in rows if r["policy"] == p and r["rule"] == rule]
            if not sel:
                continue
            vals = _by_kind(sel, key)
            axes[i].bar(x + j * width, [vals[k] for k in kinds], width, label=f"{p}, {rule}")
        axes[i].set_xticks(x + 0.4 - width / 2, kinds, fontsize=7, rotation=20)
        axes[i].set_title(label, fontsize=9)
    axes[0].legend(fontsize=7)
    _save(fig, d / "fig6_metrics.png")


# ---------------------------------------------------------------------------- videos


def videos(runs: dict[str, Path] | None, out: Path, budget: Budget, seed: int) -> list[Path]:
    """S1-S2 (3.2 without / with CoA, same start), S3 (3.3), S4-S7 (four kinds of start)."""
    from crestrl.drawing.video import render_many

    d = out / "videos"
    d.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def one(scen: str, sets: Sequence[str], max_steps: int) -> tuple[Any, Config]:
        cfg = load_config(scen, [*sets, f"episode.max_steps={max_steps}"]).replace(seed=seed)
        factory = _learned(cfg, runs[scen]) if runs is not None else _rule
        every = 1 if cfg.c3a.enabled else 0
        res = _episodes(cfg, factory, 1, seed, f"video {scen}", c3a_every=every)
        return res.episodes[0].trajectory, cfg

    who = "learned" if runs is not None else "agent-based"
    t1, c1 = one("leaders_cil", (), budget.max_steps_32)
    t2, c2 = one("leaders_coa", (), budget.max_steps_32)
    for name, traj, cfg, title in (
        ("S1_leaders_cil", t1, c1, f"S1: CIL, no CoA ({who})"),
        ("S2_leaders_coa", t2, c2, f"S2: CIL + CoA ({who})"),
    ):
        for ext in (".mp4", ".gif"):
            path = d / f"{name}{ext}"
            render_many([traj], path, titles=[title], configs=[cfg], stride=budget.video_stride)
            written.append(path)
    path = d / "S1_S2_side_by_side.mp4"
    render_many(
        [t1, t2],
        path,
        titles=["CIL only", "CIL + CoA"],
        configs=[c1, c2],
        stride=budget.video_stride,
    )
    written.append(path)
    for i, (kind, sets) in enumerate(START_KINDS.items()):
        traj, cfg = one("leaders_followers", sets, budget.max_steps_33)
        names = [f"S{4 + i}_leaders_followers_{kind}"]
        if kind == "mixed":
            names.insert(0, "S3_leaders_followers")
        for name in names:
            for ext in (".mp4", ".gif"):
                path = d / f"{name}{ext}"
                render_many(
                    [traj],
                    path,
                    titles=[f"{name.split('_')[0]}: leaders and followers, {kind} ({who})"],
                    configs=[cfg],
                    stride=budget.video_stride,
                )
                written.append(path)
    return written


# ---------------------------------------------------------------------------- report


def _report_md(
    claims: list[Claim],
    figures: list[Path],
    out: Path,
    meta: dict[str, Any],
) -> str:
    lines = [
        "# crestrl reproduce: the paper's claims beside our numbers",
        "",
        f"Budget `{meta['budget']}`, seed {meta['seed']}, targets {', '.join(meta['targets'])}; "
        f"{meta['wall_minutes']:.1f} min on this machine. Training runs: "
        + ", ".join(f"`{k}` = `{v}`" for k, v in meta["runs"].items())
        + ".",
        "",
        "Every case compared starts from the same initial configurations (episode k of the "
        "seed). 'learned' is the DDPG policy; 'rule' is the agent-based model (gradient "
        "following) on the same cases. A claim that does not hold is reported as not holding.",
        "",
        "| claim | section | policy | test | ours | holds |",
        "|---|---|---|---|---|---|",
    ]
    for c in claims:
        mark = "n/a" if c.holds is None else ("yes" if c.holds else "**no**")
        lines.append(f"| {c.claim} | {c.section} | {c.policy} | {c.test} | {c.summary} | {mark} |")
    lines += ["", "## Figures", ""]
    for f in figures:
        rel = f.relative_to(out)
        if f.suffix == ".png":
            lines += [f"![{rel}]({rel})", ""]
        else:
            lines += [f"- [{rel}]({rel})"]
    lines += [
        "",
        "The numbers behind each figure are in the CSV and JSON files beside it; "
        "`report.json` holds every claim with its numbers and `holds`.",
        "",
    ]
    return "\n".join(lines)


def parse_runs(items: Sequence[str]) -> dict[str, Path]:
    """``NAME=RUN`` pairs of ``--runs``; NAME is a stage of :data:`STAGES`."""
    out: dict[str, Path] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if not sep or name not in STAGES:
            raise ConfigError(
                f"--runs {item!r}: expected NAME=RUN with NAME one of {', '.join(STAGES)}"
            )
        run = Path(path)
        if not (run / "config.toml").exists() or not (
            (run / "final").is_dir() or (run / "checkpoint").is_dir()
        ):
            raise ConfigError(f"--runs {item!r}: {run} is not a finished training run")
        out[name] = run
    return out


def reproduce(
    targets: Sequence[str],
    out: Path,
    *,
    quick: bool = False,
    runs: dict[str, Path] | None = None,
    seed: int = 2024,
    force: bool = False,
    learned: bool = True,
) -> dict[str, Any]:
    """Run ``targets`` into ``out`` and write ``report.md`` / ``report.json``; see the module."""
    targets = list(TARGETS) if "all" in targets else [t for t in TARGETS if t in targets]
    if not targets:
        raise ConfigError(f"choose targets from {', '.join((*TARGETS, 'all'))}")
    check_can_write(out, force=force, hold=True)  # out stays locked until the process exits
    out.mkdir(parents=True, exist_ok=True)
    budget = BUDGETS["quick" if quick else "full"]
    t0 = time.perf_counter()
    notes: list[str] = []

    def log(msg: str) -> None:
        notes.append(msg)
        tqdm.write(msg)

    given = dict(runs or {})
    needed = stages_for(targets, given) if learned else []
    trained = train_stages(needed, out, budget, seed, given, log) if needed else {}
    claims: list[Claim] = []
    figures: list[Path] = []
    if "fig4" in targets or "figS1" in targets:
        if "single_leader" not in trained:
            raise CrestrlError("fig4 and figS1 evaluate a trained single_leader run")
        claims += fig4_and_s1(trained["single_leader"], out, budget, seed, targets)
    # Evaluation looks runs up by scenario; the stage names of the evaluated runs are theirs.
    scen_runs = dict(trained) if learned else None
    if "fig5" in targets:
        c, _ = fig5(scen_runs, out, budget, seed)
        claims += c
    if "fig6" in targets:
        c, _ = fig6(scen_runs, out, budget, seed)
        claims += c
    if "videos" in targets:
        figures += videos(scen_runs, out, budget, seed)
    pngs = sorted(p for t in targets for p in (out / t).glob("*.png"))
    figures = pngs + figures
    meta = {
        "budget": budget.name,
        "seed": seed,
        "targets": targets,
        "runs": {k: str(v) for k, v in trained.items()},
        "wall_minutes": (time.perf_counter() - t0) / 60,
        "log": notes,
    }
    report = {
        **meta,
        "claims": [c.as_json() for c in claims],
        "figures": [str(p.relative_to(out)) for p in figures],
    }
    atomic.write_json(out / "report.json", _jsonable(report))
    atomic.write_text(out / "report.md", _report_md(claims, figures, out, meta))
    return report
