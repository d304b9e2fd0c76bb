"""Maps: the agent-based claims of 3.2 and 3.3 over a space-filling design of config values.

A map of CONFIG over ``--param KEY=LO:HI[:log]`` and ``--param KEY=A,B,...`` (repeatable)
with ``--points N`` and ``--starts K`` writes into DIR:

- ``map.json``: what the map is (the resolved base config, the axes, the design, N, K); a
  later run into DIR continues it only if it is the same map; ``config.toml`` and
  ``run.json``: the base config (every ``--set`` and the seed applied) and the machine;
- ``points/pNNNN/``: one folder per point, with its resolved config, ``run.json``, the
  per-episode rows (``episodes.csv``) and ``point.json`` (measures and verdicts, written last:
  it marks the point finished);
- ``map.csv`` (one row per point: the values by config key, the measures, a verdict per
  claim), ``sensitivity.csv``, ``figures/<claim>.png`` and ``map.md``, when the last point
  is done; :func:`summarize_map` (``crestrl map --summarize``) writes them from the finished
  points of an unfinished map, each saying how many of how many points it rests on.

Design: N points in the unit cube (scipy's scrambled Sobol sequence or Latin hypercube, or
SALib's Saltelli scheme, N (D + 2) points), seeded from the root seed, each mapped to config
values: linear or log axes, integer keys rounded, categorical axes cut into equal parts.
Starts: every point runs episodes 0..K-1 of the root seed, so the points are paired.

Cases: a point whose config has followers runs 3.3: its starts with their leaders and again
with the leaders removed (:func:`crestrl.reproduce.cases.remove_leaders`). One with leaders
only and C3a on runs 3.2: the point (CoA) and its no-CoA pair, ``c3a.enabled = false`` and
``leaders.w_local = 0`` (the config loader refuses a local cue without C3a). The claims are
decided by :func:`crestrl.reproduce.run.verdicts_32` / ``verdicts_33``, as in the report.
A point runs the C3a scheme its config declares (cheap ones for speed); ``--confirm`` reruns
chosen points on the paper's fields into ``confirm/``.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from crestrl.config import Config, check_memory, resolve_config, with_paper_fields
from crestrl.errors import ConfigError, CrestrlError, StartError, escaped
from crestrl.experiments.executors import Executor, Job, JobResult, current_job
from crestrl.experiments.study import (
    config_differences,
    csv_cell,
    prepare_study_out,
    resolve_with,
    run_study,
    split_values,
    value_at,
)
from crestrl.io import atomic
from crestrl.reproduce import claims as cl
from crestrl.reproduce.cases import (
    CASE_BATCH,
    CaseSpec,
    episode_rows,
    leaderless_rows,
    remove_leaders,
    rule_factory,
    run_cases,
)

__all__ = [
    "CLAIMS",
    "DESIGNS",
    "MAX_POINTS",
    "MEASURES",
    "SENSITIVITY_COLUMNS",
    "SUMMARY_FILE",
    "Axis",
    "MapOutcome",
    "MapSpec",
    "Point",
    "cil_pair",
    "evaluate_point",
    "finished_points",
    "influence",
    "make_map_spec",
    "map_sensitivity",
    "parse_param",
    "partial_note",
    "phase_diagram",
    "plan_map",
    "point_row",
    "prepare_map_out",
    "ranked_axes",
    "read_map",
    "require_salib",
    "run_map",
    "run_point",
    "sensitivity",
    "sensitivity_points",
    "summarize_map",
    "unit_design",
    "write_outputs",
]

SPEC_FILE = "map.json"
POINTS_DIR = "points"
CONFIRM_DIR = "confirm"
POINT_FILE = "point.json"
SPEC_FORMAT = 1
SALIB_INSTALL = "pip install 'crestrl[map]'"

#: The designs of ``--design``.
DESIGNS = ("sobol", "lhs", "saltelli")
#: Points a map may have at most (Saltelli: N (D + 2)).
MAX_POINTS = 10_000
#: Bootstrap resamples of the sensitivity indices' confidence intervals.
RESAMPLES = 500
#: Fewer points with a value leave a measure's indices empty (RBD-FAST's ten harmonics need
#: many more points than that: fewer than 64 gave indices near 1 for every input).
MIN_SENSITIVITY_POINTS = {"sobol": 8, "rbd_fast": 64}

#: The claims a map decides, in the report's order.
CLAIMS = (
    "3.2-slower",
    "3.2-cluster",
    "3.2-arrive",
    "3.3-lead",
    "3.3-group",
    "3.3-leaders-arrive",
    "3.3-all-arrive",
)

#: The continuous measures of a point (mean over its K starts), and what they are.
MEASURES: dict[str, str] = {
    "mean_arrival_steps": "mean arrival step of the arrived cells (the point as simulate runs it)",
    "arrived_fraction": "fraction of cells arrived (the point as simulate runs it)",
    "steps_to_90pct": "steps until 90 % arrived (never: max_steps + 1)",
    "steps_to_90pct_cil": "3.2: the same without CoA",
    "coa_cil_steps_ratio": "3.2: median CoA / no-CoA ratio of steps to 90 % (3.2-slower)",
    "nn_distance_coa": "3.2: nearest-neighbour distance over steps 50-150 with CoA",
    "nn_distance_cil": "3.2: the same without CoA",
    "nn_distance_drop": "3.2: relative drop of that distance with CoA (3.2-cluster)",
    "follower_arrived_fraction": "3.3: followers arrived, with leaders",
    "follower_arrived_fraction_no_leaders": "3.3: followers arrived, leaders removed",
    "follower_distance_closed": "3.3: followers' distance closed toward the placodes, with leaders",
    "follower_distance_closed_no_leaders": "3.3: the same, leaders removed",
    "nc_clusters_at_100": "3.3: clusters of all NC cells at step 100",
    "nc_clusters_at_500": "3.3: clusters of all NC cells at step 500",
    "follower_clusters_at_100": "3.3: clusters of followers at step 100",
    "follower_clusters_at_500": "3.3: clusters of followers at step 500",
    "leaders_all_arrived": "3.3: fraction of starts where every leader arrived",
    "all_arrived": "3.3: fraction of starts where every NC cell arrived",
    "arrival_height": "mean height (y) at which the NC cells were counted arrived",
    "lowest_arrival_height": "lowest height (y) at which an NC cell was counted arrived",
}

#: The measures behind each claim: what its phase diagram's two axes are ranked by.
CLAIM_MEASURES: dict[str, tuple[str, ...]] = {
    "3.2-slower": ("coa_cil_steps_ratio", "steps_to_90pct", "steps_to_90pct_cil"),
    "3.2-cluster": ("nn_distance_drop", "nn_distance_coa"),
    "3.2-arrive": ("steps_to_90pct", "steps_to_90pct_cil"),
    "3.3-lead": (
        "follower_distance_closed",
        "follower_arrived_fraction",
        "follower_distance_closed_no_leaders",
        "follower_arrived_fraction_no_leaders",
    ),
    "3.3-group": ("nc_clusters_at_100", "nc_clusters_at_500"),
    "3.3-leaders-arrive": ("leaders_all_arrived",),
    "3.3-all-arrive": ("all_arrived",),
}

_VERDICT_TEXT = {True: "holds", False: "fails", None: "undecided"}


def require_salib(what: str = "crestrl map") -> Any:
    """SALib, or a one-line :class:`CrestrlError` saying how to install it."""
    try:
        import SALib
    except ImportError:
        raise CrestrlError(f"{what} needs SALib, an optional extra: {SALIB_INSTALL}") from None
    return SALib


# ----------------------------------------------------------------------------- the axes


@dataclass(frozen=True)
class Axis:
    """One mapped key: a range (``low``..``high``, ``log``, ``integer``) or ``choices``."""

    key: str
    low: float = 0.0
    high: float = 1.0
    log: bool = False
    integer: bool = False
    choices: tuple[str, ...] = ()

    @property
    def categorical(self) -> bool:
        """Whether the axis is a choice among values (else a range)."""
        return bool(self.choices)

    @property
    def option(self) -> str:
        """The axis as the ``--param`` option that gives it."""
        if self.choices:
            return f"--param {self.key}={','.join(self.choices)}"
        lo, hi = (int(self.low), int(self.high)) if self.integer else (self.low, self.high)
        return f"--param {self.key}={lo:g}:{hi:g}" + (":log" if self.log else "")

    def text(self, u: float) -> str:
        """The value at ``u`` in [0, 1) as ``--set`` text (TOML syntax, bare words allowed)."""
        u = min(max(float(u), 0.0), 1.0)
        if self.choices:
            return self.choices[min(int(u * len(self.choices)), len(self.choices) - 1)]
        if self.log:
            lo, hi = math.log(self.low), math.log(self.high)
            x = math.exp(lo + u * (hi - lo))
            if self.integer:
                return str(int(min(max(round(x), self.low), self.high)))
        elif self.integer:  # every integer of low..high equally likely
            return str(int(min(self.low + math.floor(u * (self.high - self.low + 1)), self.high)))
        else:
            x = self.low + u * (self.high - self.low)
        return repr(float(f"{min(max(x, self.low), self.high):.6g}"))

    def to_json(self) -> dict[str, Any]:
        """The axis as written in ``map.json``."""
        return dataclasses.asdict(self) | {"choices": list(self.choices)}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Axis:
        """The axis read back from ``map.json``."""
        return cls(**{**data, "choices": tuple(data.get("choices", ()))})


def _number(text: str, item: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ConfigError(f"--param {item!r}: {text!r} is not a number") from None
    if not math.isfinite(x):
        raise ConfigError(f"--param {item!r}: {text!r} is not a finite number")
    return x


def parse_param(item: str, base: Config) -> Axis:
    """``KEY=LO:HI[:log]`` or ``KEY=A,B,...`` as an axis of ``base``; refuses (one line) a
    malformed item, an unknown or non-numeric key given a range, LO >= HI and log with LO <= 0.
    Whether each value is allowed is the config loader's to say (:func:`plan_map`)."""
    key, sep, rest = item.partition("=")
    key, rest = key.strip(), rest.strip()
    if not sep or not key or not rest:
        raise ConfigError(f"--param {item!r}: expected KEY=LO:HI[:log] or KEY=A,B,...")
    if key == "seed":
        raise ConfigError("--param seed: every point runs the same starts of the root seed")
    if key.startswith("numerics."):
        raise ConfigError(
            f"--param {key}: the numerics mode is the whole process's; give it with --set"
        )
    try:
        current = value_at(base, key)
    except AttributeError:
        raise ConfigError(
            f"--param {key}: no such config key (give SECTION.KEY, e.g. leaders.w_local)"
        ) from None
    if dataclasses.is_dataclass(current):
        raise ConfigError(f"--param {key}: {key} is a section; give SECTION.KEY")
    values = split_values(rest)
    if len(values) > 1:
        if any(not v for v in values):
            raise ConfigError(f"--param {item!r}: an empty choice; give KEY=A,B,...")
        repeated = sorted({v for v in values if values.count(v) > 1})
        if repeated:
            raise ConfigError(f"--param {item!r} lists {repeated[0]} more than once")
        return Axis(key, choices=tuple(values))
    parts = rest.split(":")
    if len(parts) not in (2, 3) or (len(parts) == 3 and parts[2].strip() != "log"):
        raise ConfigError(
            f"--param {item!r}: expected a range LO:HI or LO:HI:log, or choices A,B,..."
        )
    numeric = isinstance(current, int | float) and not isinstance(current, bool)
    if not numeric:
        raise ConfigError(
            f"--param {key}: {key} = {current!r} is not a number, so it takes no range; give "
            f"its choices as {key}=A,B,..."
        )
    lo, hi = _number(parts[0], item), _number(parts[1], item)
    log = len(parts) == 3
    if lo >= hi:
        raise ConfigError(f"--param {item!r}: LO {lo:g} must be below HI {hi:g}")
    if log and lo <= 0:
        raise ConfigError(f"--param {item!r}: a log axis needs LO > 0 (got {lo:g})")
    integer = isinstance(current, int)
    if integer and (lo != int(lo) or hi != int(hi)):
        raise ConfigError(f"--param {item!r}: {key} is an integer; give integer bounds")
    return Axis(key, lo, hi, log=log, integer=integer)


def parse_params(items: Sequence[str], base: Config) -> tuple[Axis, ...]:
    """Every ``--param`` of a map; refuses none and a key given twice."""
    axes: list[Axis] = []
    for item in items:
        axis = parse_param(item, base)
        if any(a.key == axis.key for a in axes):
            raise ConfigError(f"--param {axis.key} is given twice; give it once")
        axes.append(axis)
    if not axes:
        raise ConfigError("map needs at least one --param KEY=LO:HI[:log] or KEY=A,B,...")
    return tuple(axes)


# ----------------------------------------------------------------------------- the design


def _problem(d: int, names: Sequence[str] | None = None) -> dict[str, Any]:
    return {
        "num_vars": d,
        "names": list(names) if names is not None else [f"x{i}" for i in range(d)],
        "bounds": [[0.0, 1.0]] * d,
    }


def design_size(design: str, n: int, d: int) -> int:
    """Points of a design of base size ``n`` over ``d`` axes (Saltelli: N (D + 2))."""
    return n * (d + 2) if design == "saltelli" else n


def check_design(design: str, n: int, d: int) -> None:
    """Refuses (one line) an unknown design, a size it cannot take and too many points."""
    if design not in DESIGNS:
        raise ConfigError(f"--design {design!r}: expected one of {', '.join(DESIGNS)}")
    if n < 2:
        raise ConfigError(f"--points {n}: a design needs at least 2 points")
    if design in ("sobol", "saltelli") and n & (n - 1):
        raise ConfigError(
            f"--points {n}: the {design} design needs a power of two (e.g. "
            f"{1 << (n.bit_length() - 1)} or {1 << n.bit_length()}); --design lhs takes any N"
        )
    total = design_size(design, n, d)
    if total > MAX_POINTS:
        raise ConfigError(
            f"--points {n} with --design {design} and {d} axes makes {total} points, more than "
            f"{MAX_POINTS}; use fewer"
        )


def _design_seed(root: int) -> int:
    return int(np.random.SeedSequence([root, 0x6D6170]).generate_state(1, np.uint32)[0])


def unit_design(design: str, n: int, d: int, seed: int) -> np.ndarray:
    """The design's points in the unit cube, one row each; the same for the same arguments."""
    check_design(design, n, d)
    from scipy.stats import qmc

    s = _design_seed(seed)
    if design == "sobol":
        return np.asarray(qmc.Sobol(d, scramble=True, seed=s).random_base2(int(math.log2(n))))
    if design == "lhs":
        return np.asarray(qmc.LatinHypercube(d, seed=s).random(n))
    require_salib("--design saltelli")
    from SALib.sample import sobol as saltelli

    x = saltelli.sample(_problem(d), n, calc_second_order=False, scramble=True, seed=s)
    return np.clip(np.asarray(x, dtype=float), 0.0, 1.0)


# ----------------------------------------------------------------------------- the plan


@dataclass(frozen=True)
class MapSpec:
    """Everything that decides a map's points; two runs into DIR must agree on all of it."""

    base_toml: str
    axes: tuple[Axis, ...]
    points: int
    starts: int
    design: str
    control_steps: int | None = None
    source: str = ""

    @property
    def root_seed(self) -> int:
        """The base config's ``seed``: the starts' and the design's seed."""
        return int(tomllib.loads(self.base_toml).get("seed", 0))

    @property
    def total(self) -> int:
        """Points the design has (Saltelli: N (D + 2))."""
        return design_size(self.design, self.points, len(self.axes))

    def to_json(self) -> dict[str, Any]:
        """The spec as written to ``DIR/map.json``."""
        return {
            "format": SPEC_FORMAT,
            "source": self.source,
            "axes": [a.to_json() for a in self.axes],
            "points": self.points,
            "total_points": self.total,
            "starts": self.starts,
            "design": self.design,
            "control_steps": self.control_steps,
            "root_seed": self.root_seed,
            "base_config": self.base_toml,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> MapSpec:
        """The spec read back from ``DIR/map.json``."""
        return cls(
            base_toml=data["base_config"],
            axes=tuple(Axis.from_json(a) for a in data["axes"]),
            points=int(data["points"]),
            starts=int(data["starts"]),
            design=str(data["design"]),
            control_steps=data.get("control_steps"),
            source=data.get("source", ""),
        )

    def differences(self, other: MapSpec) -> list[str]:
        """What differs between two specs, in words (empty: the same map)."""
        out = []
        if self.axes != other.axes:
            out.append(
                f"{' '.join(a.option for a in self.axes)} there, "
                f"{' '.join(a.option for a in other.axes)} now"
            )
        for name in ("points", "starts", "design", "control_steps"):
            if getattr(self, name) != getattr(other, name):
                out.append(f"{name} {getattr(self, name)} there, {getattr(other, name)} now")
        return out + config_differences(self.base_toml, other.base_toml)


@dataclass(frozen=True)
class Point:
    """One point of a map: its unit coordinates, its ``--set`` strings and resolved config."""

    name: str
    index: int
    unit: tuple[float, ...]
    values: tuple[tuple[str, Any], ...]  # (key, resolved value) per axis
    sets: tuple[str, ...]
    config_toml: str
    starts: int
    control_steps: int | None
    cpus: int
    fields: str  # c3a.scheme the point runs on


def studies(config: Config) -> tuple[bool, bool]:
    """Whether a point of ``config`` decides the 3.2 claims (leaders only, C3a on: a CoA case
    with its no-CoA pair) and the 3.3 claims (leaders and followers)."""
    leaders = config.leaders.count > 0
    return (
        leaders and config.followers.count == 0 and config.c3a.enabled,
        leaders and config.followers.count > 0,
    )


def cil_pair(config: Config) -> Config:
    """The no-CoA case of a CoA config: C3a off, and with it the leaders' local cue."""
    raw = tomllib.loads(config.to_toml())
    return resolve_with(raw, ["c3a.enabled=false", "leaders.w_local=0"], label="no-CoA pair")


def _check_point(config: Config, starts: int, what: str) -> None:
    run32, run33 = studies(config)
    if run32:
        cil_pair(config)
    cases = 2 if run32 or run33 else 1
    check_memory(
        config,
        what,
        worlds=cases * min(CASE_BATCH, starts),
        episodes=cases * starts,
        saved_trajectories=cases * starts,
    )


def plan_map(spec: MapSpec, *, paper_fields: bool = False) -> list[Point]:
    """Every point of the map, each config (and its no-CoA pair) built and validated by the
    config loader; refuses (one line naming the point) one it refuses, before anything runs.
    ``paper_fields``: the points on the paper's C3a fields (``--confirm``)."""
    base = tomllib.loads(spec.base_toml)
    label = spec.source or "config"
    unit = unit_design(spec.design, spec.points, len(spec.axes), spec.root_seed)
    points: list[Point] = []
    for i, u in enumerate(unit):
        sets = tuple(f"{a.key}={a.text(x)}" for a, x in zip(spec.axes, u, strict=True))
        try:
            cfg = resolve_with(base, sets, label)
            if paper_fields:
                cfg = with_paper_fields(cfg)
            _check_point(cfg, spec.starts, "a map point")
        except ConfigError as exc:
            raise ConfigError(f"map point {i} ({', '.join(sets)}): {exc}") from None
        points.append(
            Point(
                name=f"p{i:04d}",
                index=i,
                unit=tuple(float(x) for x in u),
                values=tuple((a.key, value_at(cfg, a.key)) for a in spec.axes),
                sets=sets,
                config_toml=cfg.to_toml(),
                starts=spec.starts,
                control_steps=spec.control_steps,
                cpus=max(1, cfg.train.sim_threads),
                fields=cfg.c3a.scheme if cfg.c3a.enabled else "none",
            )
        )
    return points


# ----------------------------------------------------------------------------- one point


def _mean(rows: Sequence[dict[str, Any]], key: str, never: float | None = None) -> float | None:
    xs = []
    for r in rows:
        v = r.get(key)
        if v is None or (isinstance(v, float) and math.isnan(v)):
            if never is None:
                continue
            v = never
        xs.append(float(v))
    return float(np.mean(xs)) if xs else None


def evaluate_point(config: Config, starts: int, control_steps: int | None = None) -> dict[str, Any]:
    """Run one point: its cases on episodes 0..``starts``-1 of ``config.seed``, with the
    agent-based model. Returns ``measures`` (:data:`MEASURES`, None where they do not apply),
    ``verdicts`` (claim -> :class:`~crestrl.reproduce.claims.Verdict`) and ``rows`` (case ->
    per-episode rows). ``control_steps``: the 3.3 control stops there (None: max_steps)."""
    from crestrl.reproduce.run import verdicts_32, verdicts_33

    run32, run33 = studies(config)
    seed, cap = config.seed, config.episode.max_steps
    spec = CaseSpec(rule_factory, starts, seed)
    rows: dict[str, list[dict[str, Any]]] = {}
    verdicts: list[cl.Verdict] = []
    m: dict[str, Any] = dict.fromkeys(MEASURES)
    desc = config.scenario.name
    if run33:
        horizon = cap if control_steps is None else min(control_steps, cap)
        control = CaseSpec(rule_factory, starts, seed, edit_start=remove_leaders)
        if horizon == cap:
            res, res_wo = run_cases(
                config, [spec, control], desc, progress=False, c3a_fields="declared"
            )
        else:
            (res,) = run_cases(config, [spec], desc, progress=False, c3a_fields="declared")
            short = config.replace(episode=dataclasses.replace(config.episode, max_steps=horizon))
            (res_wo,) = run_cases(short, [control], desc, progress=False, c3a_fields="declared")
        rows["with_leaders"] = episode_rows(
            res, config, horizon, case="with_leaders", kind="config"
        )
        rows["no_leaders"] = leaderless_rows(res_wo, config, case="no_leaders", kind="config")
        verdicts += verdicts_33(rows["with_leaders"], rows["no_leaders"], cap)
        own, wo = rows["with_leaders"], rows["no_leaders"]
        for key in ("follower_arrived_fraction", "follower_distance_closed"):
            m[key], m[f"{key}_no_leaders"] = _mean(own, key), _mean(wo, key)
        for key in ("nc_clusters_at_100", "nc_clusters_at_500", "follower_clusters_at_100"):
            m[key] = _mean(own, key)
        m["follower_clusters_at_500"] = _mean(own, "follower_clusters_at_500")
        m["leaders_all_arrived"], m["all_arrived"] = (
            _mean(own, "leaders_all_arrived"),
            _mean(own, "all_arrived"),
        )
    else:
        (res,) = run_cases(config, [spec], desc, progress=False, c3a_fields="declared")
        rows["coa" if run32 else "config"] = own = episode_rows(
            res, config, case="coa" if run32 else "config", kind="config"
        )
        if run32:
            cil_cfg = cil_pair(config)
            (res_cil,) = run_cases(
                cil_cfg, [spec], desc + " no CoA", progress=False, c3a_fields="declared"
            )
            rows["cil"] = cil = episode_rows(res_cil, cil_cfg, case="cil", kind="config")
            verdicts += verdicts_32(cil, own, cap)
            m["steps_to_90pct_cil"] = _mean(cil, "steps_to_90pct", cap + 1.0)
            m["nn_distance_coa"] = _mean(own, "nearest_neighbour_distance")
            m["nn_distance_cil"] = _mean(cil, "nearest_neighbour_distance")
            by_claim = {v.claim: v for v in verdicts}
            m["coa_cil_steps_ratio"] = by_claim["3.2-slower"].numbers.get("median_ratio")
            m["nn_distance_drop"] = by_claim["3.2-cluster"].numbers.get("relative_drop")
    summary = res.summary()
    m["mean_arrival_steps"] = summary["mean_arrival_steps"]
    m["arrived_fraction"] = summary["arrived_fraction"]
    m["steps_to_90pct"] = _mean(own, "steps_to_90pct", cap + 1.0)
    m["arrival_height"] = _mean(own, "arrival_height")
    m["lowest_arrival_height"] = _mean(own, "lowest_arrival_height")
    return {"measures": m, "verdicts": {v.claim: v for v in verdicts}, "rows": rows}


def point_finished(directory: Path) -> bool:
    """Whether the point in ``directory`` is done (its ``point.json`` written); refuses, in one
    line, a points folder, point folder or record that is a symbolic link (a map directory may
    come from someone else, as a sweep's may)."""
    from crestrl.io import UnsafePathError

    for path in (directory.parent, directory, directory / POINT_FILE):
        if path.is_symlink():
            raise UnsafePathError(
                f"{path} is a symbolic link; a map's points and records must be plain folders "
                "and files inside its directory"
            )
    return (directory / POINT_FILE).is_file()


def run_point(point: Point, directory: str) -> dict[str, Any]:
    """Run one point into ``directory`` and return its ``point.json``; the job function of
    both executors. A finished point is only read."""
    from crestrl.experiments.metadata import write_run_metadata
    from crestrl.io.lock import locked
    from crestrl.reproduce.report import jsonable, write_rows

    out = Path(directory)
    if point_finished(out):
        return dict(json.loads((out / POINT_FILE).read_text("utf-8")))
    config = resolve_config(tomllib.loads(point.config_toml), label=point.name)
    ctx = current_job()
    out.mkdir(parents=True, exist_ok=True)
    with locked(out, note=f"map point {point.name}"):
        write_run_metadata(out, config, kind="map point", point=point.name, sets=list(point.sets))
        started = time.perf_counter()
        infeasible = ""
        try:
            result = evaluate_point(config, point.starts, point.control_steps)
        except StartError as exc:
            # A point the world cannot set up (too many cells for its start region) is part
            # of the map: recorded with its reason, no claim decided, and the map goes on.
            infeasible = escaped(str(exc))
            result = {"measures": dict.fromkeys(MEASURES), "verdicts": {}, "rows": {}}
        seconds = time.perf_counter() - started
        write_rows(out / "episodes.csv", [r for rs in result["rows"].values() for r in rs])
        info = {
            "name": point.name,
            "index": point.index,
            "sets": list(point.sets),
            "fields": point.fields,
            "measures": result["measures"],
            "verdicts": {
                c: {"holds": v.holds, "summary": v.summary, "test": v.test}
                for c, v in result["verdicts"].items()
            },
            **({"infeasible": infeasible} if infeasible else {}),
            "seconds": seconds,
            "executor": ctx.executor if ctx else "inline",
            "node": ctx.node if ctx else "",
        }
        atomic.write_json(out / POINT_FILE, jsonable(info))
    return dict(json.loads((out / POINT_FILE).read_text("utf-8")))


def point_row(point: Point, info: dict[str, Any]) -> dict[str, Any]:
    """The map.csv row of a finished point."""
    row: dict[str, Any] = {"point": point.index}
    for key, value in point.values:
        row[key] = value
    for name in MEASURES:
        row[name] = info["measures"].get(name)
    for c in CLAIMS:
        v = info["verdicts"].get(c)
        row[c] = None if v is None else _VERDICT_TEXT[v["holds"]]
    row["fields"] = info.get("fields")
    row["infeasible"] = info.get("infeasible", "")
    row["seconds"] = info.get("seconds")
    row["node"] = info.get("node")
    return row


# ----------------------------------------------------------------------------- sensitivity


def sensitivity(
    names: Sequence[str],
    unit: np.ndarray,
    y: Sequence[float | None],
    design: str,
    *,
    seed: int = 0,
    resamples: int = RESAMPLES,
) -> list[dict[str, Any]]:
    """Global sensitivity of ``y`` to each axis, one row per axis.

    Saltelli design: SALib's Sobol first- (``S1``) and total-order (``ST``) indices. Other
    designs: SALib's RBD-FAST on the given data, first order only (``S1``; no total order
    from given data). Every index with the half-width of its bootstrap 95 % interval
    (``*_conf``). A row's ``note`` says why its indices are empty.
    """
    require_salib()
    from SALib.analyze import rbd_fast, sobol

    d = len(names)
    x = np.asarray(unit, dtype=float).reshape(-1, d)
    values = np.array([np.nan if v is None else float(v) for v in y], dtype=float)
    keys = ("S1", "S1_conf", "ST", "ST_conf")
    method = "sobol" if design == "saltelli" else "rbd_fast"
    found: dict[str, Any] = {}
    note = ""
    ok = np.isfinite(values)
    if design == "saltelli" and not ok.all():
        note = f"undefined at {int((~ok).sum())} points (Sobol needs every point)"
    elif ok.sum() < MIN_SENSITIVITY_POINTS[method]:
        least = MIN_SENSITIVITY_POINTS[method]
        note = f"{int(ok.sum())} points with a value: too few for {method} (at least {least})"
    elif float(np.ptp(values[ok])) == 0.0:
        note = "constant over the map"
    else:
        import contextlib
        import io
        import warnings

        try:  # SALib prints its doubts about small samples; the note and the CIs say enough
            with (
                warnings.catch_warnings(),
                np.errstate(all="ignore"),
                contextlib.redirect_stdout(io.StringIO()),
            ):
                warnings.simplefilter("ignore")
                if design == "saltelli":
                    found = sobol.analyze(
                        _problem(d, names),
                        values,
                        calc_second_order=False,
                        num_resamples=resamples,
                        conf_level=0.95,
                        seed=seed,
                    )
                else:
                    found = rbd_fast.analyze(
                        _problem(d, names),
                        x[ok],
                        values[ok],
                        num_resamples=resamples,
                        conf_level=0.95,
                        seed=seed,
                    )
        except (ValueError, ZeroDivisionError, np.linalg.LinAlgError, IndexError) as exc:
            note = f"{method}: {' '.join(str(exc).split())[:120]}"
            found = {}
        if found and not np.isfinite(np.asarray(found["S1"], dtype=float)).any():
            note, found = f"{method}: no finite index (too few points or too little spread)", {}
    rows = []
    for i, name in enumerate(names):
        row: dict[str, Any] = {"param": name, "method": method}
        for k in keys:
            v = found.get(k)
            val = float(np.asarray(v)[i]) if v is not None else math.nan
            row[k] = val if math.isfinite(val) else None
        row["note"] = note
        rows.append(row)
    return rows


def influence(row: dict[str, Any]) -> float:
    """A sensitivity row's index: ``ST`` where there is one, else ``S1`` (-inf: none)."""
    for k in ("ST", "S1"):
        v = row.get(k)
        if v is not None and math.isfinite(v):
            return float(v)
    return -math.inf


def sensitivity_points(spec: MapSpec, points: Sequence[Point]) -> list[int]:
    """The positions in ``points`` (finished points of ``spec``) the indices rest on: every
    one for a given-data method; for Saltelli only the complete groups of D + 2 points (a
    base sample with its D + 1 partners), in design order, as Sobol's estimator needs."""
    if spec.design != "saltelli":
        return list(range(len(points)))
    per = len(spec.axes) + 2
    groups: dict[int, list[int]] = {}
    for i, p in enumerate(points):
        groups.setdefault(p.index // per, []).append(i)
    return [
        i
        for _, members in sorted(groups.items())
        if len(members) == per
        for i in sorted(members, key=lambda j: points[j].index)
    ]


def partial_note(spec: MapSpec, done: int, with_value: int) -> str:
    """Why a measure of an unfinished map (``done`` of its points finished, ``with_value`` of
    them with a value) has no indices yet, or "" when it has enough points for them."""
    if spec.design == "saltelli":
        per = len(spec.axes) + 2
        groups = with_value // per
        if groups >= MIN_SENSITIVITY_POINTS["sobol"]:
            return ""
        return (
            f"{done} of {spec.total} points done, {groups} complete base samples: Sobol's "
            f"estimator needs each base sample with its {per - 1} partners, and at least "
            f"{MIN_SENSITIVITY_POINTS['sobol']} of them"
        )
    least = MIN_SENSITIVITY_POINTS["rbd_fast"]
    if with_value >= least:
        return ""
    return (
        f"{done} of {spec.total} points done ({with_value} with a value): too few for RBD-FAST "
        f"on a partial {spec.design} design. RBD-FAST takes given data, so the finished points "
        "serve (the design's first points but for those still running, nearly as even as a "
        f"sequence of that length), but below {least} points its ten harmonics give indices "
        "near 1 for every axis"
    )


def map_sensitivity(
    spec: MapSpec, points: Sequence[Point], rows: Sequence[dict[str, Any]]
) -> list[dict[str, Any]]:
    """The ``sensitivity.csv`` rows of the finished ``points`` (their ``map.csv`` ``rows``):
    one per measure with a value somewhere and axis, with ``points`` (the points with a value
    the indices rest on) and ``total_points`` (the design's); an unfinished map's measure
    with too few points has no indices and says why (:func:`partial_note`)."""
    keys = [a.key for a in spec.axes]
    use = sensitivity_points(spec, points)
    unit = np.array([points[i].unit for i in use], dtype=float).reshape(-1, len(keys))
    method = "sobol" if spec.design == "saltelli" else "rbd_fast"
    partial = len(points) < spec.total
    out: list[dict[str, Any]] = []
    for name in MEASURES:
        if all(r.get(name) is None for r in rows):
            continue
        ys = [rows[i].get(name) for i in use]
        n = sum(y is not None and math.isfinite(float(y)) for y in ys)
        note = partial_note(spec, len(points), n) if partial else ""
        if note:
            found = [
                {"param": k, "method": method, "S1": None, "S1_conf": None, "ST": None}
                | {"ST_conf": None, "note": note}
                for k in keys
            ]
        else:
            found = sensitivity(keys, unit, ys, spec.design, seed=spec.root_seed)
        for r in found:
            out.append({"measure": name, **r, "points": n, "total_points": spec.total})
    return out


def ranked_axes(
    claim: str,
    spec: MapSpec,
    points: Sequence[Point],
    rows: Sequence[dict[str, Any]],
    sens: Sequence[dict[str, Any]],
) -> tuple[list[int], str, dict[int, float]]:
    """The axes by their influence on the claim's measures (:data:`CLAIM_MEASURES`), most
    influential first, by what, and each axis's score (-inf: none): the largest sensitivity
    index over those measures; where none has an index (too few points), the largest
    absolute Spearman correlation of a measure with the axis over the finished points (a
    hint, not an index); where none varies, the map's order."""
    names = [a.key for a in spec.axes]
    score = dict.fromkeys(range(len(names)), -math.inf)
    for r in sens:
        if r["measure"] in CLAIM_MEASURES[claim]:
            i = names.index(r["param"])
            score[i] = max(score[i], influence(r))
    how = "the largest sensitivity index of its measures"
    if all(v == -math.inf for v in score.values()):
        from scipy.stats import spearmanr

        how = "the largest |Spearman rho| of its measures (too few points for indices)"
        for name in CLAIM_MEASURES[claim]:
            ok = [
                i
                for i, r in enumerate(rows)
                if r.get(name) is not None and math.isfinite(float(r[name]))
            ]
            y = np.array([float(rows[i][name]) for i in ok])
            if len(ok) < 3 or float(np.ptp(y)) == 0.0:
                continue
            for j in range(len(names)):
                x = np.array([points[i].unit[j] for i in ok])
                if float(np.ptp(x)) == 0.0:
                    continue
                rho = float(spearmanr(x, y).statistic)
                if math.isfinite(rho):
                    score[j] = max(score[j], abs(rho))
        if all(v == -math.inf for v in score.values()):
            how = "the map's order (no measure of the claim varies)"
    return sorted(score, key=lambda i: (-score[i], i)), how, score


def phase_diagram(
    path: Path,
    claim: str,
    spec: MapSpec,
    rows: Sequence[dict[str, Any]],
    pair: Sequence[int],
    *,
    done: int,
    how: str = "",
) -> Path:
    """The claim's verdict at every finished point (``rows``, ``done`` of the map's points)
    over the axes ``pair`` (positions in ``spec.axes``): a PNG at ``path``."""
    import textwrap

    import matplotlib.pyplot as plt

    from crestrl.drawing.figures import save_png

    axes = spec.axes
    colours = {"holds": "#2a9d55", "fails": "#d1495b", "undecided": "#9a9a9a"}
    rng = np.random.default_rng(0)
    fig, ax = plt.subplots(figsize=(5.2, 4.4))

    def coords(axis: Axis, values: list[Any]) -> np.ndarray:
        if axis.categorical:
            index = {c: i for i, c in enumerate(axis.choices)}
            pos = [index.get(str(v), index.get(json.dumps(v), 0)) for v in values]
            return np.array(pos, dtype=float) + rng.uniform(-0.15, 0.15, len(values))
        return np.array([float(v) for v in values])

    shown = [r for r in rows if r.get(claim)]
    xs = coords(axes[pair[0]], [r[axes[pair[0]].key] for r in shown])
    if len(pair) > 1:
        ys = coords(axes[pair[1]], [r[axes[pair[1]].key] for r in shown])
    else:
        ys = rng.uniform(-0.3, 0.3, len(shown))
    for verdict, colour in colours.items():
        sel = [i for i, r in enumerate(shown) if r[claim] == verdict]
        if sel:
            n = len(sel)
            ax.scatter(xs[sel], ys[sel], c=colour, s=28, label=f"{verdict} ({n})", edgecolors="k")
    for j, which in enumerate(pair):
        a = axes[which]
        setter = ax.set_xlabel if j == 0 else ax.set_ylabel
        setter(a.key)
        if a.log:
            (ax.set_xscale if j == 0 else ax.set_yscale)("log")
        if a.categorical:
            ticks = ax.set_xticks if j == 0 else ax.set_yticks
            ticks(range(len(a.choices)), list(a.choices))
    if len(pair) == 1:
        ax.set_yticks([])
    title = f"{claim}: {cl.STATEMENTS[claim][1]} ({done} of {spec.total} points)"
    if how:
        title += f" Axes ranked by {how}."
    ax.set_title(textwrap.fill(title, 72), fontsize=7.5)
    if shown:
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    return save_png(fig, path)


def _markdown(
    spec: MapSpec,
    rows: list[dict[str, Any]],
    sens: list[dict[str, Any]],
    figures: dict[str, Path],
    confirmed: list[dict[str, Any]],
) -> str:
    method = (
        "Sobol first- and total-order indices (SALib, Saltelli design)"
        if spec.design == "saltelli"
        else "SALib's RBD-FAST on the given design (first order S1; no total order from given data)"
    )
    done = len(rows)
    fields = sorted({str(r.get("fields")) for r in rows})
    sets = " ".join(f"--set {k}=VALUE" for k in (a.key for a in spec.axes))
    lines = [f"# Map: {done} of {spec.total} points", ""]
    if done < spec.total:
        lines += [
            f"**Unfinished: {done} of the map's {spec.total} points are done.** Every table, "
            "index and figure here is of those points only (`crestrl map --summarize`); "
            "running the map's command again continues it.",
            "",
        ]
    lines += [
        f"Config {spec.source or 'config'}; {' '.join(a.option for a in spec.axes)}; design "
        f"{spec.design}, {spec.total} points; {spec.starts} starts per point (episodes "
        f"0..{spec.starts - 1} of seed {spec.root_seed}, the same at every point); agent-based "
        f"model; C3a fields: {', '.join(fields)}.",
        "",
        f"Rerun a row on the paper's fields from this directory: `crestrl simulate config.toml "
        f"--episodes {spec.starts} {sets} --out rerun` with the row's values (config.toml is "
        "the base config, every --set and the seed applied): its mean_arrival_steps and "
        "arrived_fraction are simulate's, which always runs the paper's fields (rows on cheap "
        "fields: their twins in confirm.csv).",
        "",
        f"## Verdicts ({done} of {spec.total} points)",
        "",
        "| claim | holds | fails | undecided | not run | figure |",
        "|---|---|---|---|---|---|",
    ]
    for c in CLAIMS:
        counts = [sum(r.get(c) == t for r in rows) for t in ("holds", "fails", "undecided")]
        missing = sum(not r.get(c) for r in rows)
        fig = f"[{c}](figures/{figures[c].name})" if c in figures else ""
        lines.append(f"| {c} | {' | '.join(map(str, counts))} | {missing} | {fig} |")
    infeasible = [r for r in rows if r.get("infeasible")]
    if infeasible:
        lines += [
            "",
            f"{len(infeasible)} of {len(rows)} points could not be set up (no claim decided "
            f"there, counted as not run), e.g. point {infeasible[0]['point']}: "
            f"{infeasible[0]['infeasible']}",
        ]
    lines += [
        "",
        f"## Sensitivity: {method} ({done} of {spec.total} points)",
        "",
        "| measure | most influential |",
        "|---|---|",
    ]
    for name in MEASURES:
        mine = [r for r in sens if r["measure"] == name]
        if not mine:
            continue
        if mine[0]["note"]:
            lines.append(f"| {name} | {mine[0]['note']} |")
            continue
        best = sorted(mine, key=lambda r: -influence(r))[:3]
        text = ", ".join(f"{r['param']} {influence(r):.2f}" for r in best)
        lines.append(f"| {name} | {text} |")
    if confirmed:
        lines += [
            "",
            "## Confirmed on the paper's fields",
            "",
            "| point | " + " | ".join(CLAIMS) + " |",
            "|---|" + "---|" * len(CLAIMS),
        ]
        by_point = {r["point"]: r for r in rows}
        for r in confirmed:
            cheap = by_point.get(r["point"], {})
            cells = [f"{cheap.get(c) or '-'} -> {r.get(c) or '-'}" for c in CLAIMS]
            lines.append(f"| {r['point']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


#: The columns of ``sensitivity.csv``.
SENSITIVITY_COLUMNS = (
    "measure",
    "param",
    "method",
    "S1",
    "S1_conf",
    "ST",
    "ST_conf",
    "points",
    "total_points",
    "note",
)


def write_outputs(
    out: Path,
    spec: MapSpec,
    points: list[Point],
    infos: dict[str, dict[str, Any]],
    confirmed: list[dict[str, Any]] | None = None,
) -> list[Path]:
    """``map.csv``, ``sensitivity.csv``, ``figures/<claim>.png``, ``confirm.csv`` (when points
    were confirmed) and ``map.md`` of the finished ``points`` (all of the map's, or those of
    an unfinished map: every output then says how many of how many)."""
    keys = [a.key for a in spec.axes]
    rows = [point_row(p, infos[p.name]) for p in points]
    header = ["point", *keys, *MEASURES, *CLAIMS, "fields", "infeasible", "seconds", "node"]
    atomic.write_csv(out / "map.csv", header, [[csv_cell(r.get(h)) for h in header] for r in rows])
    written = [out / "map.csv"]
    sens = map_sensitivity(spec, points, rows)
    atomic.write_csv(
        out / "sensitivity.csv",
        list(SENSITIVITY_COLUMNS),
        [[csv_cell(r.get(h)) for h in SENSITIVITY_COLUMNS] for r in sens],
    )
    written.append(out / "sensitivity.csv")
    figures: dict[str, Path] = {}
    for c in CLAIMS:
        if any(r.get(c) for r in rows):
            (out / "figures").mkdir(exist_ok=True)
            order, how, _ = ranked_axes(c, spec, points, rows, sens)
            figures[c] = phase_diagram(
                out / "figures" / f"{c}.png", c, spec, rows, order[:2], done=len(rows), how=how
            )
    written += figures.values()
    if confirmed:
        atomic.write_csv(
            out / "confirm.csv", header, [[csv_cell(r.get(h)) for h in header] for r in confirmed]
        )
        written.append(out / "confirm.csv")
    atomic.write_text(out / "map.md", _markdown(spec, rows, sens, figures, confirmed or []))
    written.append(out / "map.md")
    return written


def read_map(directory: Path) -> MapSpec:
    """The map of ``directory`` (its ``map.json``); refuses (one line) a directory without one
    or with one that cannot be read."""
    path = Path(directory) / SPEC_FILE
    if not path.is_file():
        raise CrestrlError(f"{directory} holds no map ({SPEC_FILE})")
    try:
        return MapSpec.from_json(json.loads(path.read_text("utf-8")))
    except (OSError, ValueError, KeyError, TypeError, RecursionError) as exc:
        raise CrestrlError(
            f"{path} is not a readable map file ({' '.join(str(exc).split())[:120]})"
        ) from None


def finished_points(
    directory: Path, spec: MapSpec, *, confirm: bool = False
) -> tuple[list[Point], dict[str, dict[str, Any]]]:
    """The finished points of the map in ``directory`` (or, with ``confirm``, those confirmed
    on the paper's fields) in design order, and their ``point.json`` records by name. Takes
    no lock: a running map writes each record atomically and last, so a record read is
    whole, and a point still running is simply not yet finished."""
    where = Path(directory) / (CONFIRM_DIR if confirm else POINTS_DIR)
    points = [p for p in plan_map(spec, paper_fields=confirm) if point_finished(where / p.name)]
    infos = {
        p.name: dict(json.loads((where / p.name / POINT_FILE).read_text("utf-8"))) for p in points
    }
    return points, infos


#: What ``crestrl map --summarize --from DIR --out OUT`` writes into OUT beside the tables:
#: the map it summarizes (relative to OUT) and how many of its points were done.
SUMMARY_FILE = "summary.json"


def _check_summary_out(target: Path, force: bool) -> None:
    """OUT of a summary: new, empty, an earlier summary (its :data:`SUMMARY_FILE`), or
    replaced with ``force``; never a map's own directory."""
    from crestrl.io.rundir import check_can_write, remove_output

    if (target / SPEC_FILE).exists():
        raise CrestrlError(
            f"--out {target} holds a map; summarize it there with `crestrl map --summarize "
            f"--out {target}`"
        )
    if (target / SUMMARY_FILE).is_file() and not (target / SUMMARY_FILE).is_symlink():
        return
    check_can_write(target, force=force)
    if force and target.exists():
        remove_output(target)


def summarize_map(
    directory: Path, out: Path | None = None, *, force: bool = False
) -> tuple[int, int, list[Path]]:
    """Write the tables, figures and summary of the finished points of the map in
    ``directory`` (finished or not; :func:`write_outputs`) into ``out``. None: into
    ``directory`` itself, under its lock, so never while a map runs there (refused in one
    line). Another ``out`` gets the map's ``config.toml`` and :data:`SUMMARY_FILE` too; it
    must be new, empty or an earlier summary (or ``force``). Returns (points done, points in
    all, the files written)."""
    from crestrl.io.lock import locked
    from crestrl.io.rundir import mark_output

    directory = Path(directory)
    spec = read_map(directory)
    target = directory if out is None else Path(out)
    separate = os.path.realpath(target) != os.path.realpath(directory)
    with locked(target, note="crestrl map --summarize"):
        if separate:
            _check_summary_out(target, force)
        points, infos = finished_points(directory, spec)
        if not points:
            raise CrestrlError(f"{directory}: none of the map's {spec.total} points is done yet")
        confirmed_points, confirmed_infos = finished_points(directory, spec, confirm=True)
        confirmed = [point_row(p, confirmed_infos[p.name]) for p in confirmed_points]
        target.mkdir(parents=True, exist_ok=True)
        written = write_outputs(target, spec, points, infos, confirmed)
        if separate:
            mark_output(target)
            atomic.write_text(target / "config.toml", (directory / "config.toml").read_text())
            atomic.write_json(
                target / SUMMARY_FILE,
                {
                    "map": os.path.relpath(directory, target),
                    "points_done": len(points),
                    "total_points": spec.total,
                    "done": [p.index for p in points],
                },
            )
            written += [target / "config.toml", target / SUMMARY_FILE]
    return len(points), spec.total, written


# ----------------------------------------------------------------------------- the driver


@dataclass(frozen=True)
class MapOutcome:
    """What a map did: points in all, skipped (finished before) and run now, points confirmed
    on the paper's fields, its wall seconds and the files it wrote."""

    points: int
    skipped: int
    ran: int
    confirmed: int
    seconds: float
    written: tuple[Path, ...]


def prepare_map_out(out: Path, spec: MapSpec | None, *, force: bool, resume: bool) -> MapSpec:
    """Check DIR before any work and return the map to run into it (as for sweeps:
    :func:`crestrl.experiments.study.prepare_study_out`)."""
    return prepare_study_out(
        out,
        spec,
        force=force,
        resume=resume,
        spec_file=SPEC_FILE,
        read=MapSpec.from_json,
        what="map",
        hint="CONFIG and --param",
    )


def check_confirm(spec: MapSpec, confirm: Sequence[int]) -> list[int]:
    """The points of ``--confirm``, refused (one line) out of range or on a map that runs on
    the paper's fields already."""
    if not confirm:
        return []
    if tomllib.loads(spec.base_toml).get("c3a", {}).get("scheme", "paper") == "paper":
        raise ConfigError("--confirm: the map runs on the paper's C3a fields already")
    bad = [i for i in confirm if not 0 <= i < spec.total]
    if bad:
        raise ConfigError(f"--confirm {bad[0]}: the map's points are 0..{spec.total - 1}")
    return sorted(set(confirm))


def _confirmed(out: Path, point: Point) -> bool:
    return point_finished(out / CONFIRM_DIR / point.name)


def run_map(
    spec: MapSpec,
    out: Path,
    executor: Executor,
    *,
    force: bool = False,
    confirm: Sequence[int] = (),
    on_done: Callable[[JobResult], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
) -> MapOutcome:
    """Run the map's missing points (then those of ``confirm`` on the paper's fields) on
    ``executor`` and write its tables, figures and summary (with every point confirmed so
    far). ``on_start(total, finished)``
    is called before the work, ``on_done`` as each point finishes. Holds DIR's lock."""
    from crestrl.experiments.metadata import write_run_metadata

    points = plan_map(spec)
    chosen = check_confirm(spec, confirm)
    # points confirmed by an earlier run stay in the tables
    before_now = set() if force else {p.index for p in points if _confirmed(out, p)}
    shown = set(chosen) | before_now
    paper = [p for p in plan_map(spec, paper_fields=True) if p.index in shown] if shown else []
    dirs = {p.name: out / POINTS_DIR / p.name for p in points}
    dirs.update({f"confirm/{p.name}": out / CONFIRM_DIR / p.name for p in paper})
    jobs = [Job(p.name, run_point, (p, os.path.abspath(dirs[p.name])), cpus=p.cpus) for p in points]
    more = [
        Job(k, run_point, (p, os.path.abspath(dirs[k])), cpus=p.cpus)
        for p in paper
        if p.index in chosen
        for k in [f"confirm/{p.name}"]
    ]

    def read(key: str) -> dict[str, Any]:
        return dict(json.loads((dirs[key] / POINT_FILE).read_text("utf-8")))

    def before() -> None:
        base = resolve_config(tomllib.loads(spec.base_toml), label=spec.source or "config")
        write_run_metadata(out, base, kind="map", map=spec.to_json() | {"base_config": None})

    def tables() -> list[Path]:
        infos = {p.name: read(p.name) for p in points}
        confirmed = [point_row(p, read(f"confirm/{p.name}")) for p in paper]
        return write_outputs(out, spec, points, infos, confirmed)

    # The map's points as Ray Tune trials (as sweeps), then the confirmed ones as tasks.
    done, written = run_study(
        out,
        spec,
        spec_file=SPEC_FILE,
        jobs=jobs,
        finished=lambda job: point_finished(dirs[job.key]),
        more_jobs=more,
        executor=executor,
        note="crestrl map",
        force=force,
        on_done=on_done,
        on_start=on_start,
        before=before,
        after=tables,
    )
    return MapOutcome(
        points=len(points),
        skipped=done.skipped,
        ran=done.ran,
        confirmed=len(paper),
        seconds=done.seconds,
        written=tuple(written),
    )


def make_map_spec(
    config: Config,
    params: Sequence[str],
    *,
    points: int,
    starts: int,
    design: str,
    control_steps: int | None = None,
    source: str = "",
) -> MapSpec:
    """The spec of a map of ``config`` (resolved, --set and --seed applied); refuses (one
    line) bad params and designs."""
    axes = parse_params(params, config)
    check_design(design, points, len(axes))
    if starts < 1:
        raise ConfigError(f"--starts {starts}: must be at least 1")
    if control_steps is not None and control_steps < 1:
        raise ConfigError(f"--control-steps {control_steps}: must be at least 1")
    return MapSpec(
        base_toml=config.to_toml(),
        axes=axes,
        points=points,
        starts=starts,
        design=design,
        control_steps=control_steps,
        source=source,
    )
