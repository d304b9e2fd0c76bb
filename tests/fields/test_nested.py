"""The cheap C3a schemes (coarse far field, fine window): compiled = NumPy reference, the window
over the whole grid is the paper's FTCS, convergence as the grids grow finer, and the heat
kernel."""

from __future__ import annotations

import numpy as np
import pytest

from crestrl.fields import Grid, diffuse_reference
from crestrl.fields import nested as ne
from crestrl.fields import nested_kernels as nk

GRID = Grid()
N = GRID.n
RADIUS = 0.25
DT = 0.1  # one particle step


def _kw(hc: float, sc: int, sw: int, decay: float = 0.0) -> dict[str, float | int]:
    return {
        "r_coarse": (DT / sc) / hc**2,
        "decay_coarse": decay * DT / sc,
        "r_window": (DT / sw) / GRID.spacing**2,
        "decay_window": decay * DT / sw,
        "coarse_substeps": sc,
        "window_substeps": sw,
    }


def _advance(pos, sec, mask, coarse, window, origin, hc, kw, absorbing):
    nk.advance_nested(
        pos,
        sec,
        np.ones(coarse.shape[:2], dtype=bool),
        mask,
        coarse,
        window,
        origin,
        n=N,
        spacing=GRID.spacing,
        coarse_spacing=hc,
        radius=RADIUS,
        value=1.0,
        absorbing=absorbing,
        **kw,
    )


@pytest.mark.parametrize(("boundary", "decay"), [("zero_flux", 0.0), ("absorbing", 0.5)])
@pytest.mark.parametrize("half", [0, 3, 8])
def test_compiled_nested_step_equals_reference(boundary: str, decay: float, half: int) -> None:
    rng = np.random.default_rng(half)
    b_, n_ = 2, 6
    pos = rng.uniform(0.3, 9.7, (b_, n_, 2))
    pos[0, 0] = (0.2, 4.0)  # a window on the west wall
    pos[0, 1] = (0.6, 4.2)  # a neighbour inside that window
    pos[1, 2] = (9.8, 9.8)  # a corner
    sec = np.ones((b_, n_), dtype=bool)
    sec[1, 3] = False  # a removed cell holds nothing
    mask = ~np.eye(n_, dtype=bool)
    mask[0, 5] = False  # a field that ignores one more source
    cg = Grid(10.0, 0.25)
    size = 2 * half + 1 if half else 0
    coarse = rng.random((b_, n_, cg.n, cg.n))
    window = rng.random((b_, n_, size, size))
    origin = np.full((b_, n_, 2), -1, dtype=np.int64)
    if half:  # a window from the last step, one node away: it shifts and gains nodes
        origin[0, 0] = ne.window_origin(N, half, pos[0, 0] + (0.1, 0.1), GRID.spacing)
        origin[1, 1] = ne.window_origin(N, half, pos[1, 1] - (0.2, 0.0), GRID.spacing)
    kw = _kw(0.25, 8, 50, decay)
    want = {}
    for b in range(b_):
        for f in range(n_):
            src = pos[b][sec[b] & mask[f]]
            if half:
                want[b, f] = ne.nested_step_reference(
                    coarse[b, f],
                    window[b, f],
                    tuple(origin[b, f]),
                    pos[b, f],
                    src,
                    grid=GRID,
                    coarse_grid=cg,
                    radius=RADIUS,
                    value=1.0,
                    boundary=boundary,
                    **kw,
                )
            else:
                c = ne.coarse_step_reference(
                    coarse[b, f],
                    src,
                    coarse_grid=cg,
                    radius=RADIUS,
                    value=1.0,
                    r=kw["r_coarse"],
                    decay_dt=kw["decay_coarse"],
                    boundary=boundary,
                    substeps=8,
                )
                want[b, f] = (c, window[b, f], (-1, -1))
    _advance(pos, sec, mask, coarse, window, origin, 0.25, kw, boundary == "absorbing")
    for (b, f), (c, w, o) in want.items():
        np.testing.assert_allclose(coarse[b, f], c, rtol=0, atol=1e-12)
        np.testing.assert_allclose(window[b, f], w, rtol=0, atol=1e-12)
        assert tuple(origin[b, f]) == tuple(o)
    got = nk.nested_gradient(
        coarse, window, origin, pos, GRID.spacing, 0.25, boundary == "absorbing"
    )
    for (b, f), _ in want.items():
        ref = ne.nested_gradient_reference(
            coarse[b, f],
            window[b, f],
            tuple(origin[b, f]),
            pos[b, f],
            grid=GRID,
            coarse_grid=cg,
            boundary=boundary,
        )
        np.testing.assert_allclose(got[b, f], ref, rtol=0, atol=1e-12)


def test_coverage_weights_cover_the_disk_area() -> None:
    for h in (0.1, 0.2, 0.25, 0.5):
        nodes, w = ne.coverage_weights(Grid(10.0, h), [(4.03, 5.71)], RADIUS)
        assert np.all((w > 0) & (w <= 1))
        # The weights are a quadrature of the disk area over the nodes' control squares.
        assert w.sum() * h * h == pytest.approx(np.pi * RADIUS**2, rel=0.1)
    # A node deep inside a disk is held fully.
    nodes, w = ne.coverage_weights(Grid(10.0, 0.1), [(5.0, 5.0)], RADIUS)
    assert w[list(nodes).index(50 * 101 + 50)] == 1.0


@pytest.mark.parametrize("boundary", ["zero_flux", "absorbing"])
def test_window_over_the_whole_grid_is_the_paper_ftcs(boundary: str) -> None:
    """With every window side on a box wall nothing comes from the coarse field: the window is
    eq. 9 on the paper's grid with the other cells' disks held, to rounding."""
    rng = np.random.default_rng(1)
    pos = rng.uniform(1.0, 9.0, (1, 5, 2))
    mask = ~np.eye(5, dtype=bool)
    cg = Grid(10.0, 0.2)
    half = (N - 1) // 2
    coarse = np.zeros((1, 5, cg.n, cg.n))
    window = np.zeros((1, 5, N, N))
    origin = np.full((1, 5, 2), -1, dtype=np.int64)
    kw = _kw(0.2, 13, 100)
    fields = np.zeros((5, N, N))
    for _ in range(3):
        _advance(
            pos,
            np.ones((1, 5), bool),
            mask,
            coarse,
            window,
            origin,
            0.2,
            kw,
            boundary == "absorbing",
        )
        for f in range(5):
            held = GRID.source_table(pos[0][mask[f]], RADIUS).ravel()
            fields[f] = diffuse_reference(fields[f], held, 1.0, 0.1, 0.0, boundary, 100)
        pos = pos + rng.normal(0.0, 0.05, pos.shape)
    assert half == 50 and np.all(origin == 0)
    np.testing.assert_allclose(window[0], fields, rtol=0, atol=1e-12)


def _paper_fields(pos: np.ndarray, mask: np.ndarray, steps: int) -> np.ndarray:
    fields = np.zeros((pos.shape[1], N, N))
    for f in range(pos.shape[1]):
        held = GRID.source_table(pos[0][mask[f]], RADIUS).ravel()
        fields[f] = diffuse_reference(fields[f], held, 1.0, 0.1, 0.0, "zero_flux", 100 * steps)
    return fields


def _cluster() -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(2)
    pos = np.array([[[5.0, 5.0]]]) + rng.uniform(-1.5, 1.5, (1, 8, 2))
    return pos, ~np.eye(8, dtype=bool)


def _sensed_error(pos, mask, ref, hc, sc, half, sw, steps) -> float:
    """Mean angle (degrees) between the sensed gradients and those of the paper's fields."""
    cg = Grid(10.0, hc)
    size = 2 * half + 1 if half else 0
    coarse = np.zeros((1, 8, cg.n, cg.n))
    window = np.zeros((1, 8, size, size))
    origin = np.full((1, 8, 2), -1, dtype=np.int64)
    for _ in range(steps):
        _advance(
            pos, np.ones((1, 8), bool), mask, coarse, window, origin, hc, _kw(hc, sc, sw), False
        )
    got = nk.nested_gradient(coarse, window, origin, pos, GRID.spacing, hc, False)[0]
    from crestrl.fields import gradient_at_each_reference

    want = gradient_at_each_reference(ref, pos[0], GRID.spacing)
    cos = (got * want).sum(1) / np.hypot(*got.T) / np.hypot(*want.T)
    return float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean())


def test_coarse_scheme_converges_to_the_paper_fields_as_dx_and_dt_shrink() -> None:
    pos, mask = _cluster()
    steps = 10
    ref = _paper_fields(pos, mask, steps)
    errors = [
        _sensed_error(pos, mask, ref, hc, sc, 0, 50, steps)
        for hc, sc in ((0.5, 2), (0.25, 8), (0.125, 32), (0.1, 100))
    ]
    assert errors[0] > errors[1] > errors[2] > errors[3], errors
    assert errors[-1] < 0.25 * errors[0], errors


def test_window_scheme_converges_to_the_paper_fields_as_the_window_grows() -> None:
    pos, mask = _cluster()
    steps = 10
    ref = _paper_fields(pos, mask, steps)
    errors = [_sensed_error(pos, mask, ref, 0.25, 8, half, 100, steps) for half in (3, 6, 12, 50)]
    assert errors[0] > errors[1] > errors[2] > errors[3], errors
    # Equal fields up to rounding (arccos near 1 turns 1e-16 into 1e-6 degrees).
    assert errors[-1] < 1e-5, errors
    # At a fixed window the window's own dt converges too (50 -> 100 -> 200 substeps).
    by_dt = [_sensed_error(pos, mask, ref, 0.25, 8, 50, sw, steps) for sw in (50, 100, 200)]
    assert by_dt[1] < 1e-5 < by_dt[0] and by_dt[2] < by_dt[0], by_dt


def _gaussian(x: np.ndarray, y: np.ndarray, t: float) -> np.ndarray:
    """Heat kernel of D = 1 spread from t0 = 0.25 for t: t0 / (t0 + t) exp(-r^2 / 4 (t0 + t))."""
    t0 = 0.25
    return (t0 / (t0 + t)) * np.exp(-((x - 5.0) ** 2 + (y - 5.0) ** 2) / (4.0 * (t0 + t)))


@pytest.mark.parametrize("half", [0, 10])
def test_schemes_follow_the_heat_kernel(half: int) -> None:
    """No sources: a Gaussian spreads as the analytic heat kernel, on the coarse field and in
    the window (whose edges come from the coarse field); errors shrink with the spacing."""
    steps = 10
    errors = []
    for hc, sc in ((0.5, 2), (0.25, 8)):
        cg = Grid(10.0, hc)
        x, y = np.meshgrid(cg.coords, cg.coords)
        coarse = _gaussian(x, y, 0.0)[None, None].copy()
        size = 2 * half + 1 if half else 0
        window = np.zeros((1, 1, size, size))
        origin = np.full((1, 1, 2), -1, dtype=np.int64)
        pos = np.array([[[5.37, 4.81]]])
        for _ in range(steps):
            _advance(
                pos,
                np.zeros((1, 1), bool),
                np.zeros((1, 1), bool),
                coarse,
                window,
                origin,
                hc,
                _kw(hc, sc, 50),
                False,
            )
        t = steps * DT
        want_c = _gaussian(x, y, t)
        err = np.abs(coarse[0, 0] - want_c).max()
        if half:
            oy, ox = origin[0, 0]
            wx, wy = np.meshgrid((ox + np.arange(size)) * 0.1, (oy + np.arange(size)) * 0.1)
            err = max(err, np.abs(window[0, 0] - _gaussian(wx, wy, t)).max())
        errors.append(err)
    assert errors[1] < errors[0] < 0.05, errors
    assert errors[1] < 0.01, errors


@pytest.mark.parametrize("half", [0, 4])
def test_compiled_nested_step_with_per_cell_values_equals_reference(half: int) -> None:
    # Overlapping disks of different values and a cell of value 0 (it holds nothing).
    pos, mask = _cluster()
    values = np.array([1.0, 0.5, 0.5, 0.0, 1.0, 0.25, 0.5, 1.0])
    cg = Grid(10.0, 0.25)
    size = 2 * half + 1 if half else 0
    rng = np.random.default_rng(5)
    coarse = rng.random((1, 8, cg.n, cg.n))
    window = rng.random((1, 8, size, size))
    origin = np.full((1, 8, 2), -1, dtype=np.int64)
    kw = _kw(0.25, 8, 50)
    want = {}
    for f in range(8):
        src, val = pos[0][mask[f]], values[mask[f]]
        c, w, o = coarse[0, f], window[0, f], (-1, -1)
        for _ in range(2):
            if half:
                c, w, o = ne.nested_step_reference(
                    c,
                    w,
                    o,
                    pos[0, f],
                    src,
                    grid=GRID,
                    coarse_grid=cg,
                    radius=RADIUS,
                    value=val,
                    boundary="zero_flux",
                    **kw,
                )
            else:
                c = ne.coarse_step_reference(
                    c,
                    src,
                    coarse_grid=cg,
                    radius=RADIUS,
                    value=val,
                    r=kw["r_coarse"],
                    decay_dt=0.0,
                    boundary="zero_flux",
                    substeps=8,
                )
        want[f] = (c, w)
    for _ in range(2):
        nk.advance_nested(
            pos,
            np.ones((1, 8), bool),
            np.ones((1, 8), bool),
            mask,
            coarse,
            window,
            origin,
            n=N,
            spacing=GRID.spacing,
            coarse_spacing=0.25,
            radius=RADIUS,
            value=values,
            absorbing=False,
            **kw,
        )
    for f, (c, w) in want.items():
        np.testing.assert_allclose(coarse[0, f], c, rtol=0, atol=1e-12)
        np.testing.assert_allclose(window[0, f], w, rtol=0, atol=1e-12)
    # A node two disks cover is held toward the larger w v; a value-0 disk holds nothing.
    nodes, w, v = ne.coverage_holds(
        cg, [(5.0, 5.0), (5.1, 5.0), (7.0, 7.0)], RADIUS, [0.25, 1.0, 0.0]
    )
    ref_nodes, _ = ne.coverage_weights(cg, [(5.1, 5.0)], RADIUS)
    assert set(ref_nodes.tolist()) <= set(nodes.tolist())
    assert v.max() == 1.0 and not set(ne.coverage_weights(cg, [(7.0, 7.0)], RADIUS)[0]) & set(nodes)
