"""The run viewer: one self-contained HTML page that plays a saved trajectory in a browser.

:func:`viewer_html` turns a :class:`~crestrl.io.trajectory.Trajectory` into one HTML page and
:func:`write_viewer` writes it atomically (``crestrl view`` is the command). The page needs no
server and no network: its data (base64 arrays), its styles and its script are all inside it,
so it can be mailed, opened from a file manager or kept beside a run.

What the page shows, frame by frame:

- the box with the cells: leaders red, followers blue, placodes green (the palette of
  :data:`crestrl.kinds.KIND_COLOURS`, as in the figures and videos); an arrived cell that stays
  in the box is drawn pale with a white outline; removed cells (rule 'remove') are not drawn;
- a switchable background: Sdf1 (stored in the trajectory, or computed from the run's config
  when the file has none; square-root scale from 0 to its maximum, as the videos), C3a (the
  frames the trajectory stores, ``simulate --c3a-every K``: the latest stored one at or before
  the shown frame, scaled linearly from its minimum to its maximum) or none. What is not
  available is named on the page with the reason, never drawn from something else;
- play / pause, a time slider, the playback speed, the step (and time) of the frame and the
  measures at that frame (:func:`frame_measures`).

The page exposes ``window.crestrlViewer`` for scripts and tests:

``nFrames``, ``steps``, ``box``, ``nParticles``
    The frames shown (``steps[k]`` is the step of frame ``k``), the box side, the particles.
``frame``, ``step``
    The frame shown now and its step.
``goto(k)``
    Show frame ``k`` (``0 <= k < nFrames``) and draw it at once; returns its step.
``positions()``
    The ``[x, y]`` (box units) each particle was drawn at in the last drawing, ``null`` for
    one that was not drawn (removed); the numbers are the trajectory's, decoded from float64.
``play()``, ``pause()``, ``playing``
    Playback.
``setField(name)``, ``field``, ``fields``
    The background: ``"sdf1"``, ``"c3a"`` or ``"none"``; ``fields`` lists those available.
``measures()``
    The measures of the shown frame, ``{key: value}`` (``null``: not defined there).
``errors``
    Messages of script errors the page caught (empty when all is well).
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from crestrl.errors import CrestrlError
from crestrl.io.atomic import write_text
from crestrl.io.trajectory import Trajectory
from crestrl.kinds import FOLLOWER, KIND_COLOURS, LEADER, MOVING, PLACODE, REMOVED
from crestrl.metrics import (
    cell_progress,
    cluster_count,
    mean_nearest_neighbour_distance,
    order_parameter,
    radius_of_gyration,
    terminal_speed,
)

if TYPE_CHECKING:
    from crestrl.config import Config

__all__ = [
    "CONTACT_FACTOR",
    "GENERATOR",
    "MAX_PAGE_BYTES",
    "Measure",
    "frame_indices",
    "frame_measures",
    "viewer_data",
    "viewer_html",
    "write_viewer",
]

StrPath = str | os.PathLike[str]

#: Largest page :func:`viewer_html` writes (bytes, estimated before any work): a browser
#: decodes it whole, and a page of hundreds of MB stalls it. ``--stride`` thins the frames.
MAX_PAGE_BYTES = 256 * 2**20

_FORMAT, _VERSION = "crestrl.viewer", 1

#: Cells count as touching for the page's clusters when their centres are closer than this many
#: mean diameters, as in the report (``crestrl.reproduce.cases.CONTACT_FACTOR``,
#: docs/model/collective.md 2.13): the contact force ends at exactly one diameter, and cells pressed
#: together sit at 0.48-0.52, so a factor of 1 would split a group of touching cells into many
#: "clusters".
CONTACT_FACTOR = 1.1

#: The tag in the head of every page (``crestrl view --force`` replaces only such a page).
GENERATOR = '<meta name="generator" content="crestrl view">'


@dataclass(frozen=True)
class Measure:
    """One measure of the page: ``key`` (as in ``measures()``), its ``label``, what it means
    (``help``, shown on the page) and its ``values`` per shown frame (NaN: not defined)."""

    key: str
    label: str
    help: str
    values: npt.NDArray[np.float64]
    digits: int = 3


def frame_indices(n_frames: int, stride: int) -> list[int]:
    """Frames ``0, stride, 2 stride, ...`` of ``n_frames`` and always the last one."""
    if stride < 1:
        raise ValueError(f"stride must be at least 1, got {stride}")
    idx = list(range(0, n_frames, stride))
    if idx[-1] != n_frames - 1:
        idx.append(n_frames - 1)
    return idx


def frame_measures(
    traj: Trajectory, frames: Sequence[int], config: Config | None = None
) -> list[Measure]:
    """The measures the page shows at each of ``frames`` (:mod:`crestrl.metrics`).

    Arrived cells (by kind where there are both), clusters of touching cells, the mean
    nearest-neighbour distance and the radius of gyration of the NC cells in the box; with a
    config, the polar order parameter of the moving cells (it needs the terminal speed of the
    run's physics); with leaders, followers and placodes, how far ahead the leaders are: their
    mean progress toward the placodes minus the followers' (the frames in which it is positive
    before the first arrival give the leader-front index).
    """
    idx = np.asarray(frames, dtype=np.int64)
    pos, vel, states = traj.positions[idx], traj.velocities[idx], traj.states[idx]
    kinds = traj.kinds
    nc = kinds != PLACODE
    done = states[:, nc] != MOVING
    nc_kinds = kinds[nc]
    out = [
        Measure(
            "arrived",
            "arrived",
            "NC cells no longer moving (arrived; removed cells included)",
            done.sum(axis=1).astype(np.float64),
            0,
        )
    ]
    both = (nc_kinds == LEADER).any() and (nc_kinds == FOLLOWER).any()
    if both:
        for kind, name in ((LEADER, "leaders"), (FOLLOWER, "followers")):
            out.append(
                Measure(
                    f"arrived_{name}",
                    f"arrived {name}",
                    f"{name} no longer moving",
                    done[:, nc_kinds == kind].sum(axis=1).astype(np.float64),
                    0,
                )
            )
    out += [
        Measure(
            "clusters",
            "clusters",
            f"groups of touching NC cells (centres closer than {CONTACT_FACTOR} mean "
            "diameters; a lone cell is a cluster of one)",
            cluster_count(pos, states, kinds, traj.diameters, contact_factor=CONTACT_FACTOR).astype(
                np.float64
            ),
            0,
        ),
        Measure(
            "nn_distance",
            "nearest-neighbour distance",
            "mean centre distance of each NC cell in the box to its nearest one",
            mean_nearest_neighbour_distance(pos, states, kinds),
        ),
        Measure(
            "radius_of_gyration",
            "radius of gyration",
            "spread of the NC cells in the box about their centre",
            radius_of_gyration(pos, states, kinds),
        ),
    ]
    if config is not None:
        p = config.physics
        v0 = terminal_speed(p.force_gain, p.mass, p.tau)
        out.append(
            Measure(
                "order",
                "order parameter",
                f"alignment of the moving cells' velocities, |sum v| / (n v0), v0 = {v0:g}",
                order_parameter(vel, states, kinds, v0=v0),
            )
        )
    if both and (kinds == PLACODE).any():
        prog = cell_progress(traj.positions, kinds)[idx]  # progress since frame 0 of the file
        ahead = prog[:, nc_kinds == LEADER].mean(axis=1) - prog[:, nc_kinds == FOLLOWER].mean(
            axis=1
        )
        out.append(
            Measure(
                "leaders_ahead",
                "leaders ahead by",
                "mean progress toward the placodes since the first frame, leaders minus "
                "followers (positive: the leaders lead)",
                np.asarray(ahead, dtype=np.float64),
            )
        )
    return out


# ----------------------------------------------------------------------------- fields


def _b64(arr: npt.NDArray[Any], dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(arr, dtype=dtype).tobytes()).decode("ascii")


def _viridis() -> npt.NDArray[np.uint8]:
    from matplotlib import colormaps

    lut = colormaps["viridis"](np.linspace(0.0, 1.0, 256))[:, :3]
    return np.asarray(np.round(lut * 255), dtype=np.uint8)


def _levels(field: npt.NDArray[Any], lo: float, hi: float, sqrt: bool) -> npt.NDArray[np.uint8]:
    """A field as 0..255 colour levels, ``(ny, nx)`` with row 0 the top of the box."""
    f = np.asarray(field, dtype=np.float64)
    span = hi - lo
    level = np.clip((f - lo) / span, 0.0, 1.0) if span > 0 else np.zeros_like(f)
    if sqrt:
        level = np.sqrt(level)
    return np.asarray((level * 255.0 + 0.5).astype(np.uint8)[::-1])


def _sdf1(traj: Trajectory, config: Config | None) -> tuple[dict[str, Any] | None, str]:
    if traj.sdf1 is not None and traj.field_spacing is not None:
        field, spacing = np.asarray(traj.sdf1), traj.field_spacing
        where = "stored in the trajectory"
    elif config is not None:
        from crestrl.world import sdf1_field

        field, spacing = np.asarray(sdf1_field(config)), config.grid.spacing
        where = "computed from the run's config (the trajectory stores none)"
    else:
        return None, "not available: the trajectory stores no Sdf1 and no run config was found"
    top = float(field.max())
    data = {
        "shape": list(field.shape),
        "spacing": spacing,
        "levels": _b64(_levels(field, 0.0, top, sqrt=True), "u1"),
        "max": top,
        "scale": f"square root, 0 to {top:.3g}",
    }
    return data, f"Sdf1 {where}"


def _c3a(traj: Trajectory, frames: Sequence[int]) -> tuple[dict[str, Any] | None, str]:
    if traj.c3a is None or traj.c3a_frames is None:
        return None, (
            "not available: the trajectory stores no C3a frames (save them with `crestrl "
            "simulate --c3a-every K`); the C3a field is not recomputed from positions"
        )
    stored = np.searchsorted(traj.c3a_frames, np.asarray(frames), side="right") - 1
    used = sorted({int(k) for k in stored if k >= 0})
    where = {k: i for i, k in enumerate(used)}
    levels, lows, highs = [], [], []
    for k in used:
        f = np.asarray(traj.c3a[k], dtype=np.float64)
        lo, hi = float(f.min()), float(f.max())
        levels.append(_levels(f, lo, hi, sqrt=False))
        lows.append(lo)
        highs.append(hi)
    shape = list(traj.c3a.shape[1:])
    data = {
        "shape": shape,
        "spacing": traj.field_spacing,
        "levels": _b64(np.stack(levels) if levels else np.zeros((0, *shape)), "u1"),
        "min": lows,
        "max": highs,
        "frame": [where[int(k)] if k >= 0 else -1 for k in stored],
        "stored_steps": [int(traj.steps[traj.c3a_frames[k]]) for k in used],
        "scale": "linear, from the stored frame's minimum to its maximum",
    }
    n = len(traj.c3a_frames)
    return data, f"C3a stored in the trajectory at {n} of its {traj.n_frames} frames"


# ----------------------------------------------------------------------------- the page


def _page_bytes(traj: Trajectory, frames: Sequence[int]) -> int:
    """The page's size, estimated before any work (base64 makes 4 bytes of 3)."""
    t, n = len(frames), traj.n_particles
    fields = 0
    shape = traj.field_shape
    if shape is not None:
        fields = shape[0] * shape[1] * (1 + (0 if traj.c3a is None else len(traj.c3a)))
    return (t * n * 17 + fields) * 4 // 3 + t * 80 + 200_000


def _clean(values: npt.NDArray[np.float64], digits: int) -> list[float | None]:
    return [None if not math.isfinite(v) else round(float(v), digits + 3) for v in values]


def viewer_data(
    traj: Trajectory,
    *,
    config: Config | None = None,
    stride: int = 1,
    title: str = "crestrl run",
    source: str = "",
) -> dict[str, Any]:
    """The data a viewer page holds, as JSON-ready values (see :func:`viewer_html`)."""
    if config is not None and not math.isclose(config.box.size, traj.box):
        raise CrestrlError(
            f"the config's box ({config.box.size}) differs from the trajectory's ({traj.box})"
        )
    frames = frame_indices(traj.n_frames, stride)
    idx = np.asarray(frames, dtype=np.int64)
    sdf1, sdf1_note = _sdf1(traj, config)
    c3a, c3a_note = _c3a(traj, frames)
    measures = frame_measures(traj, frames, config)
    return {
        "format": _FORMAT,
        "version": _VERSION,
        "title": title,
        "source": source,
        "scenario": None
        if config is None
        else {"name": config.scenario.name, "description": config.scenario.description},
        "box": traj.box,
        "dt": traj.dt,
        "stride": stride,
        "file_frames": traj.n_frames,
        "frames": frames,
        "steps": [int(s) for s in traj.steps[idx]],
        "kinds": [int(k) for k in traj.kinds],
        "diameters": _b64(traj.diameters, "<f8"),
        "positions": _b64(traj.positions[idx], "<f8"),
        "states": _b64(traj.states[idx], "i1"),
        "colours": {str(k): c for k, c in KIND_COLOURS.items()},
        "removed": REMOVED,
        "moving": MOVING,
        "placode": PLACODE,
        "lut": _b64(_viridis(), "u1"),
        "fields": {
            "sdf1": sdf1,
            "c3a": c3a,
            "notes": {"sdf1": sdf1_note, "c3a": c3a_note},
        },
        "measures": [
            {
                "key": m.key,
                "label": m.label,
                "help": m.help,
                "digits": m.digits,
                "values": _clean(m.values, m.digits),
            }
            for m in measures
        ],
    }


def _asset(name: str) -> str:
    return (resources.files("crestrl.drawing") / "viewer" / name).read_text("utf-8")


def viewer_html(
    traj: Trajectory,
    *,
    config: Config | None = None,
    stride: int = 1,
    title: str = "crestrl run",
    source: str = "",
) -> str:
    """One self-contained HTML page that plays ``traj`` (see the module docstring).

    Args:
        traj: the trajectory.
        config: the run's config: gives Sdf1 when the trajectory stores none, the order
            parameter's speed and the scenario's name; optional.
        stride: show every ``stride``-th frame (and the last); positions are never thinned
            within a shown frame.
        title: the page's heading.
        source: where the trajectory came from, shown under the heading.

    Raises:
        CrestrlError: the page would exceed :data:`MAX_PAGE_BYTES`, or the config's box
            differs from the trajectory's.
    """
    frames = frame_indices(traj.n_frames, stride)
    size = _page_bytes(traj, frames)
    if size > MAX_PAGE_BYTES:
        raise CrestrlError(
            f"the viewer page would be about {size / 2**20:.0f} MB ({len(frames)} frames of "
            f"{traj.n_particles} particles), more than {MAX_PAGE_BYTES // 2**20} MB; show "
            f"every K-th frame with --stride K (K = {math.ceil(size / MAX_PAGE_BYTES)} fits)"
        )
    data = viewer_data(traj, config=config, stride=stride, title=title, source=source)
    # "</" would end the script element early; JSON reads "<\/" as "</".
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    parts = {
        "TITLE": html.escape(title),
        "STYLE": _asset("viewer.css"),
        "SCRIPT": _asset("viewer.js"),
        "DATA": payload,
    }
    # one pass, so that nothing substituted (a title, the data) is read as a marker
    return re.sub(r"\{\{([A-Z]+)\}\}", lambda m: parts[m.group(1)], _asset("viewer.html"))


def write_viewer(
    path: StrPath,
    traj: Trajectory,
    *,
    config: Config | None = None,
    stride: int = 1,
    title: str = "crestrl run",
    source: str = "",
) -> int:
    """Write :func:`viewer_html` of ``traj`` to ``path`` atomically; returns its size in bytes."""
    text = viewer_html(traj, config=config, stride=stride, title=title, source=source)
    write_text(Path(path), text)
    return len(text.encode("utf-8"))
