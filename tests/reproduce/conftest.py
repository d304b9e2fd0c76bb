"""A map directory written from rows made to decide each 3.3 claim as wanted (no
simulation), for the tests of ``crestrl map --summarize`` and ``--page``."""

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.io import atomic
from crestrl.reproduce.mapping import MEASURES, make_map_spec, plan_map
from crestrl.reproduce.report import jsonable, write_rows
from crestrl.reproduce.run import verdicts_33

TINY_33 = ["leaders.count=2", "followers.count=3", "episode.max_steps=60", "c3a.scheme=coarse"]
PARAMS = ["followers.w_local=0:1", "c3a.decay=0.01:1:log", "c3a.boundary=zero_flux,absorbing"]
STARTS = 8


def _rows(point, want):
    """Rows of 8 starts with and without leaders deciding each 3.3 claim as ``want`` says;
    the followers' distance closed grows with the point's first coordinate."""
    u0 = point.unit[0]
    with_leaders, without = [], []
    for k in range(STARTS):
        base = 3.0 * u0 + 0.01 * k
        with_leaders.append(
            {
                "case": "with_leaders",
                "kind": "config",
                "episode": k,
                "steps": 60,
                "leader_front_index": 1.0,
                "leaders_all_arrived": True if want["leaders"] else k < 4,
                "all_arrived": k < want["all"],
                "nc_clusters_at_100": 2 if want["group"] else 6,
                "nc_clusters_at_500": 2 if want["group"] else 5,
                "follower_clusters_at_100": 1,
                "follower_clusters_at_500": 1,
                "follower_distance_closed": base + (0.1 + 0.01 * k if want["lead"] else 0.0),
                "follower_arrived_fraction": 0.5 + 0.01 * k if want["lead"] else 0.0,
                "progress_step": 60,
                "arrival_height": 9.5,
                "lowest_arrival_height": 9.0,
            }
        )
        without.append(
            {
                "case": "no_leaders",
                "kind": "config",
                "episode": k,
                "steps": 60,
                "follower_distance_closed": base,
                "follower_arrived_fraction": 0.0,
                "progress_step": 60,
            }
        )
    return with_leaders, without


def _want(index, every_at=None):
    """Lead holds at every 4th point, group at every 2nd, the leaders arrive but at every 3rd;
    every cell arrives at ``every_at`` only, and in 7 of 8 starts at point 16."""
    return {
        "lead": index % 4 == 0,
        "group": index % 2 == 0,
        "leaders": index % 3 != 0,
        "all": STARTS if index == every_at else (7 if index == 16 else 0),
    }


def make_map(out, total=64, done=None, every_at=None, design="sobol", params=PARAMS):
    """A map directory of ``total`` points of which those in ``done`` (default all) are
    finished, each with rows, verdicts and measures as :func:`_want` says."""
    base = load_config("leaders_followers", TINY_33)
    spec = make_map_spec(
        base,
        params,
        points=total,
        starts=STARTS,
        design=design,
        source="leaders_followers",
    )
    out.mkdir(parents=True)
    atomic.write_json(out / "map.json", spec.to_json())
    atomic.write_text(out / "config.toml", spec.base_toml)
    points = plan_map(spec)
    for p in points:
        if done is not None and p.index not in done:
            continue
        with_leaders, without = _rows(p, _want(p.index, every_at))
        verdicts = verdicts_33(with_leaders, without, 60)
        measures = dict.fromkeys(MEASURES)
        measures["follower_distance_closed"] = float(
            np.mean([r["follower_distance_closed"] for r in with_leaders])
        )
        measures["all_arrived"] = float(np.mean([r["all_arrived"] for r in with_leaders]))
        d = out / "points" / p.name
        d.mkdir(parents=True)
        write_rows(d / "episodes.csv", [*with_leaders, *without])
        info = {
            "name": p.name,
            "index": p.index,
            "sets": list(p.sets),
            "fields": "coarse",
            "measures": measures,
            "verdicts": {
                v.claim: {"holds": v.holds, "summary": v.summary, "test": v.test} for v in verdicts
            },
            "seconds": 1.0,
            "executor": "local",
            "node": "here",
        }
        atomic.write_json(d / "point.json", jsonable(info))
    return spec


@pytest.fixture
def fake_map():
    """:func:`make_map`: ``fake_map(out, total=64, done=None, every_at=None)``."""
    return make_map
