"""Tests of the FTCS scheme of eq. 9: conservation, the heat kernel, stability, numba = NumPy."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from crestrl.errors import ConfigError
from crestrl.fields import (
    Grid,
    check_stability,
    diffuse,
    diffuse_batch,
    diffuse_others,
    diffuse_reference,
    ftcs_step_reference,
    stability_number,
)

GRID = Grid()
N = GRID.n
R = 0.1  # D dt / dx^2 with the paper's D = 1, dt = 0.001, dx = 0.1
RADIUS = 0.25
CASES = [
    ("zero_flux", 0.0),
    ("zero_flux", 0.002),
    ("absorbing", 0.0),
    ("absorbing", 0.002),
]


@pytest.fixture(autouse=True)
def _raise_on_fp_errors() -> Iterator[None]:
    with np.errstate(all="raise"):
        yield


def _centres(rng: np.random.Generator, count: int) -> np.ndarray:
    # Include a source that overlaps a wall so held-versus-wall precedence is exercised.
    pts = rng.uniform(0.5, 9.5, size=(count, 2))
    pts[0] = (0.05, 3.0)
    return pts


def _held(centres: np.ndarray) -> np.ndarray:
    return GRID.source_table(centres, RADIUS).ravel()


# --- stability -------------------------------------------------------------------------------


def test_stability_number_of_paper_settings() -> None:
    assert stability_number(1.0, 0.001, 0.1) == pytest.approx(0.4, rel=1e-12)
    assert stability_number(1.0, 0.001, 0.1, decay=2.0) == pytest.approx(0.402, rel=1e-12)
    assert check_stability(1.0, 0.001, 0.1, name="c3a") == pytest.approx(0.1, rel=1e-12)
    # Exactly on the limit (4 r = 1 up to rounding) is still accepted.
    assert check_stability(1.0, 0.0025, 0.1) == pytest.approx(0.25, rel=1e-12)


def test_unstable_dt_is_refused_with_the_number() -> None:
    with pytest.raises(ConfigError) as info:
        check_stability(1.0, 0.003, 0.1, name="c3a")
    message = str(info.value)
    assert message.startswith("c3a: D*dt/dx^2 = 0.3 exceeds the 2D FTCS limit 0.25")
    assert "reduce dt to at most 0.0025" in message
    assert "\n" not in message


def test_decay_tightens_the_limit() -> None:
    with pytest.raises(ConfigError, match=r"= 1\.05 exceeds .*at most 0\.00238095"):
        check_stability(1.0, 0.0025, 0.1, decay=20.0, name="gdnf")


@pytest.mark.parametrize(
    ("D", "dt", "dx", "decay"),
    [(0.0, 0.001, 0.1, 0.0), (1.0, -0.001, 0.1, 0.0), (1.0, 0.001, 0.0, 0.0), (1, 1e-3, 0.1, -1)],
)
def test_non_positive_parameters_are_refused(D: float, dt: float, dx: float, decay: float) -> None:
    with pytest.raises(ConfigError, match="must be"):
        check_stability(D, dt, dx, decay)


def test_unknown_boundary_is_refused() -> None:
    with pytest.raises(ConfigError, match="periodic"):
        ftcs_step_reference(np.zeros((5, 5)), R, 0.0, "periodic")


# --- physics of the reference and the kernel --------------------------------------------------


def test_mass_is_conserved_with_zero_flux_walls() -> None:
    C0 = np.random.default_rng(0).random(GRID.shape)
    mass0 = GRID.integrate(C0)
    none = np.empty(0, dtype=np.int64)
    ref = diffuse_reference(C0, none, 1.0, R, 0.0, "zero_flux", 2000)
    compiled = C0.copy()
    diffuse(compiled, none, 1.0, R, 0.0, False, 2000)
    assert abs(GRID.integrate(ref) - mass0) / mass0 < 1e-10
    assert abs(GRID.integrate(compiled) - mass0) / mass0 < 1e-10
    # The field really did diffuse: the random field has almost flattened.
    assert np.ptp(ref) < 0.05 * np.ptp(C0)


def test_point_pulse_matches_the_heat_kernel() -> None:
    dx, D, t = GRID.spacing, 1.0, 0.5
    dt = 0.001
    C0 = np.zeros(GRID.shape)
    C0[N // 2, N // 2] = 1.0 / dx**2  # unit mass at the centre node (5, 5)
    r = check_stability(D, dt, dx)
    C = C0.copy()
    diffuse(C, np.empty(0, dtype=np.int64), 1.0, r, 0.0, False, round(t / dt))
    x = GRID.coords
    r2 = (x[None, :] - 5.0) ** 2 + (x[:, None] - 5.0) ** 2
    exact = np.exp(-r2 / (4.0 * D * t)) / (4.0 * np.pi * D * t)
    error = np.abs(C - exact).max() / exact.max()
    assert error < 0.02
    assert GRID.integrate(C) == pytest.approx(1.0, rel=1e-12)


def test_absorbing_walls_are_zero_except_held_nodes() -> None:
    centres = np.array([(0.0, 5.0), (5.0, 5.0)])
    held = _held(centres)
    C = np.random.default_rng(1).random(GRID.shape)
    diffuse(C, held, 1.0, R, 0.0, True, 7)
    edge = np.zeros(GRID.shape, dtype=bool)
    edge[0, :] = edge[-1, :] = edge[:, 0] = edge[:, -1] = True
    on_source = np.zeros(N * N, dtype=bool)
    on_source[held[held >= 0]] = True
    on_source = on_source.reshape(GRID.shape)
    assert np.abs(C[edge & ~on_source]).max() == 0.0
    assert (C[on_source] == 1.0).all()
    assert on_source[edge].sum() == 5  # the wall column of the source at x = 0


def test_zero_substeps_only_holds() -> None:
    held = np.array([3, -1, 7], dtype=np.int64)
    C = np.zeros(GRID.shape)
    diffuse(C, held, 2.5, R, 0.0, False, 0)
    assert C.sum() == 5.0
    assert C.flat[3] == 2.5


# --- numba kernels equal the NumPy reference --------------------------------------------------


@pytest.mark.parametrize(("boundary", "decay_dt"), CASES)
def test_diffuse_equals_reference_with_moving_sources(boundary: str, decay_dt: float) -> None:
    rng = np.random.default_rng(2)
    centres = _centres(rng, 4)
    ref = rng.random(GRID.shape)
    compiled = ref.copy()
    for substeps in (17, 100, 1, 0, 10):  # odd counts end in the scratch buffer
        held = _held(centres)
        ref = diffuse_reference(ref, held, 1.0, R, decay_dt, boundary, substeps)
        diffuse(compiled, held, 1.0, R, decay_dt, boundary == "absorbing", substeps)
        centres = centres + rng.normal(0.0, 0.3, size=centres.shape)
    assert np.abs(compiled - ref).max() <= 1e-12
    assert ref.max() > 0.5  # not a trivially empty field


@pytest.mark.parametrize(("boundary", "decay_dt"), CASES)
def test_diffuse_others_equals_separate_reference_runs(boundary: str, decay_dt: float) -> None:
    rng = np.random.default_rng(4)
    S, F = 4, 6
    centres = _centres(rng, S)
    exclude = np.array([0, 1, 2, 3, -1, 1], dtype=np.int64)
    fields = rng.random((F, N, N))
    refs = [f.copy() for f in fields]
    for step, substeps in enumerate((13, 100)):
        table = GRID.source_table(centres, RADIUS)
        if step == 1:
            table[2] = -1  # source 2 holds nothing this step
        diffuse_others(fields, table, exclude, 1.0, R, decay_dt, boundary == "absorbing", substeps)
        for f in range(F):
            held = np.concatenate([table[s] for s in range(S) if s != exclude[f]])
            refs[f] = diffuse_reference(refs[f], held, 1.0, R, decay_dt, boundary, substeps)
        centres = centres + rng.normal(0.0, 0.3, size=centres.shape)
    assert np.abs(fields - np.stack(refs)).max() <= 1e-12
    # The field that excludes source 1 is not held there; the one that holds all sources is.
    own = table[1][table[1] >= 0]
    assert (fields[4].flat[own] == 1.0).all()
    assert fields[1].flat[own].min() < 0.99


@pytest.mark.parametrize(("boundary", "decay_dt"), CASES)
def test_diffuse_batch_equals_reference_per_world(boundary: str, decay_dt: float) -> None:
    rng = np.random.default_rng(5)
    F = 5
    fields = rng.random((F, N, N))
    rows = [_held(_centres(rng, 1 + f)) for f in range(F)]
    width = max(len(r) for r in rows)
    held = np.full((F, width), -1, dtype=np.int64)
    for f, r in enumerate(rows):
        held[f, : len(r)] = r
    refs = [diffuse_reference(fields[f], held[f], 1.0, R, decay_dt, boundary, 31) for f in range(F)]
    diffuse_batch(fields, held, 1.0, R, decay_dt, boundary == "absorbing", 31)
    assert np.abs(fields - np.stack(refs)).max() <= 1e-12


@pytest.mark.parametrize("boundary", ["zero_flux", "absorbing"])
def test_float32_stays_float32_and_close_to_float64(boundary: str) -> None:
    rng = np.random.default_rng(6)
    held = _held(_centres(rng, 3))
    C64 = rng.random(GRID.shape)
    ref64 = diffuse_reference(C64, held, 1.0, R, 0.002, boundary, 100)
    ref32 = diffuse_reference(C64.astype(np.float32), held, 1.0, R, 0.002, boundary, 100)
    C32 = C64.astype(np.float32)
    diffuse(C32, held, 1.0, R, 0.002, boundary == "absorbing", 100)
    assert C32.dtype == np.float32
    assert ref32.dtype == np.float32
    assert np.abs(C32 - ref64).max() <= 1e-5
    assert np.abs(ref32 - ref64).max() <= 1e-5


@pytest.mark.parametrize("shape", [(2, 2), (3, 2), (4, 7)])
def test_tiny_and_rectangular_fields_equal_reference(shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(7)
    held = np.array([1, -1], dtype=np.int64)
    for boundary in ("zero_flux", "absorbing"):
        C = rng.random(shape)
        ref = diffuse_reference(C, held, 1.0, 0.2, 0.01, boundary, 9)
        diffuse(C, held, 1.0, 0.2, 0.01, boundary == "absorbing", 9)
        assert np.abs(C - ref).max() <= 1e-12


def test_kernels_refuse_fields_smaller_than_two_by_two() -> None:
    one = np.zeros(1, dtype=np.int64)
    with pytest.raises(ValueError, match="at least 2 x 2"):
        diffuse(np.zeros((1, 5)), one, 1.0, R, 0.0, False, 3)
    with pytest.raises(ValueError, match="n >= 2"):
        diffuse_batch(np.zeros((3, 5, 1)), one.reshape(1, 1).repeat(3, 0), 1.0, R, 0.0, False, 3)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("shape", [(2, 2), (2, 3), (3, 5), (5, 3), (9, 17), (33, 33)])
def test_small_fields_with_wall_sources_equal_reference(
    shape: tuple[int, int], dtype: type[np.floating]
) -> None:
    # Held nodes on every wall and in two corners; odd and even substep counts (the result
    # ends in either scratch buffer), both boundaries, both precisions.
    ny, nx = shape
    rng = np.random.default_rng(8)
    walls = [0, nx - 1, (ny - 1) * nx, ny * nx - 1, (ny // 2) * nx, (ny // 2) * nx + nx - 1]
    held = np.array([*walls, -1, nx // 2], dtype=np.int64)
    tol = 1e-12 if dtype == np.float64 else 1e-5
    for boundary in ("zero_flux", "absorbing"):
        for substeps in (0, 1, 2, 3, 8):
            C = rng.random(shape).astype(dtype)
            ref = diffuse_reference(C, held, 1.0, 0.2, 0.01, boundary, substeps)
            diffuse(C, held, 1.0, 0.2, 0.01, boundary == "absorbing", substeps)
            assert C.dtype == dtype
            assert np.abs(C.astype(np.float64) - ref).max() <= tol


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_kernel_ignores_what_the_scratch_held_before(dtype: type[np.floating]) -> None:
    # The kernel clears only the scratch cells its sweep reads and nothing writes (padding,
    # ghost rows); whatever the scratch held before, NaN included, must not reach the field.
    from crestrl.fields import ftcs, kernels

    ny, nx = 7, 11
    rng = np.random.default_rng(9)
    held = np.array([0, 12, 40, -1], dtype=np.int64)
    p, lo, _, need = ftcs.layout(ny, nx, np.dtype(dtype).itemsize)
    nodes = np.empty(held.shape[0], dtype=np.uint64)
    count = ftcs.held_nodes(held, ny, nx, p, lo, nodes)
    for absorbing in (False, True):
        for substeps in (1, 4, 7):
            C = rng.random((ny, nx)).astype(dtype)
            boundary = "absorbing" if absorbing else "zero_flux"
            ref = diffuse_reference(C, held, 1.0, 0.2, 0.0, boundary, substeps)
            scratch = np.full(need, np.nan, dtype=dtype)
            values = np.ones(count, dtype=dtype)
            kernels._run(C, nodes, values, count, 0.2, 0.0, absorbing, substeps, scratch, True)
            assert np.isfinite(C).all()
            assert np.abs(C.astype(np.float64) - ref).max() <= (
                1e-12 if dtype == np.float64 else 1e-5
            )


@pytest.mark.parametrize(("boundary", "decay_dt"), CASES)
@pytest.mark.parametrize("threads", [1, 2])
def test_diffuse_sources_equals_one_call_of_diffuse_per_job(
    boundary: str, decay_dt: float, threads: int
) -> None:
    import numba

    from crestrl.fields import kernels as fk

    rng = np.random.default_rng(6)
    B, S, F = 3, 5, 4  # worlds, sources per world, own fields per world
    tables = [GRID.source_table(_centres(rng, S), RADIUS) for _ in range(B + 1)]
    tables[1][3] = -1  # a source that holds nothing
    width = max(t.shape[1] for t in tables)
    stack = np.full((B + 1, S, width), -1, dtype=np.int64)
    for t, table in enumerate(tables):
        stack[t, :, : table.shape[1]] = table
    shared, leaders, own = rng.random((B, N, N)), rng.random((B, N, N)), rng.random((B, F, N, N))
    # (field, world, table, slot, exclude, stop); world 2 reads table 3, world 1 has no jobs
    # for its leader field, and own slot 2 of world 0 holds only sources below 2.
    jobs = np.array(
        [
            (fk.SHARED, 0, 0, 0, -1, S),
            (fk.SHARED, 2, 3, 0, -1, S),
            (fk.LEADERS, 0, 0, 0, -1, 2),
            (fk.LEADERS, 2, 3, 0, -1, 2),
            (fk.OWN, 0, 0, 0, 0, S),
            (fk.OWN, 0, 0, 2, 1, 2),
            (fk.OWN, 1, 1, 3, 3, S),
            (fk.OWN, 2, 3, 1, 4, S),
        ],
        dtype=np.int64,
    )
    expected = [a.copy() for a in (shared, leaders, own)]
    untouched = own[0, 0].copy()
    for kind, b, t, slot, exclude, stop in jobs:
        field = expected[2][b, slot] if kind == fk.OWN else expected[kind][b]
        held = np.concatenate([stack[t, s] for s in range(stop) if s != exclude])
        diffuse(field, held, 1.0, R, decay_dt, boundary == "absorbing", 37)
    before = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        fk.diffuse_sources(
            shared, leaders, own, stack, jobs, np.ones(S), R, decay_dt, boundary == "absorbing", 37
        )
    finally:
        numba.set_num_threads(before)
    # Bit for bit: the same kernel per field; fields without a job are left as they were.
    for got, want in zip((shared, leaders, own), expected, strict=True):
        np.testing.assert_array_equal(got, want)
    assert not np.array_equal(own[0, 0], untouched)  # the jobs did change the fields


def test_diffuse_sources_refuses_jobs_outside_its_arrays() -> None:
    from crestrl.fields import kernels as fk

    fields = np.zeros((1, 5, 5))
    table = np.full((1, 2, 1), -1, dtype=np.int64)
    for job in ((fk.OWN, 0, 0, 0, -1, 2), (fk.SHARED, 1, 0, 0, -1, 2), (fk.SHARED, 0, 0, 0, -1, 3)):
        with pytest.raises(ValueError, match="does not exist"):
            fk.diffuse_sources(
                fields,
                fields[:0],
                fields[:0, None],
                table,
                np.array([job], dtype=np.int64),
                1.0,
                R,
                0.0,
                False,
                1,
            )


def test_diffuse_sources_with_per_source_values_equals_the_reference() -> None:
    # Sources of different values, two of them overlapping (the node they share keeps the
    # larger value) and one of value 0 (it holds nothing): compiled = reference.
    from crestrl.fields import kernels as fk
    from crestrl.fields.diffusion import held_values

    rng = np.random.default_rng(8)
    centres = _centres(rng, 5)
    centres[1] = centres[0] + (0.3, 0.0)  # disks of radius 0.25 share nodes
    table = GRID.source_table(centres, RADIUS)
    values = np.array([0.4, 1.0, 0.0, 0.7, 0.4])
    own = rng.random((1, 2, N, N))
    shared = np.zeros((1, N, N))
    jobs = np.array(
        [(fk.OWN, 0, 0, 0, 3, 5), (fk.OWN, 0, 0, 1, -1, 5), (fk.SHARED, 0, 0, 0, -1, 2)],
        dtype=np.int64,
    )
    want = []
    for kind, _, _, slot, exclude, stop in jobs:
        keep = [s for s in range(stop) if s != exclude]
        nodes, vals = held_values(table[keep], values[keep])
        start = own[0, slot] if kind == fk.OWN else shared[0]
        want.append(diffuse_reference(start, nodes, vals, R, 0.0, "zero_flux", 23))
    assert set(held_values(table[:2], values[:2])[1]) == {0.4, 1.0}
    fk.diffuse_sources(shared, own[:0, 0], own, table[None], jobs, values, R, 0.0, False, 23)
    for got, ref in zip((own[0, 0], own[0, 1], shared[0]), want, strict=True):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)
    # The value-0 source holds nothing: the same as a source without nodes.
    empty = table.copy()
    empty[2] = -1
    again = np.zeros((1, N, N))
    jobs0 = np.array([(fk.SHARED, 0, 0, 0, -1, 5)], dtype=np.int64)
    fk.diffuse_sources(again, own[:0, 0], own[:0], table[None], jobs0, values, R, 0.0, False, 9)
    plain = np.zeros((1, N, N))
    fk.diffuse_sources(plain, own[:0, 0], own[:0], empty[None], jobs0, values, R, 0.0, False, 9)
    np.testing.assert_array_equal(again, plain)


def test_settled_asks_for_the_same_bits_at_every_node() -> None:
    from crestrl.fields.ftcs import layout, settled

    ny, nx = 4, 5
    p, lo, _, need = layout(ny, nx, 8)
    a = np.zeros(need)
    rng = np.random.default_rng(9)
    for iy in range(ny):
        a[lo + iy * p : lo + iy * p + nx] = rng.random(nx)
    b = a.copy()
    b[lo - 1] = 7.0  # a ghost column: not a node
    b[lo + nx] = 7.0  # the padding after row 0: not a node
    assert settled(a, b, ny, nx, p, lo)
    node = lo + 2 * p + 3
    for value in (np.nextafter(a[node], 1.0), np.nan):
        c = b.copy()
        c[node] = value
        assert not settled(a, c, ny, nx, p, lo)
    a[node] = b[node] = 0.0
    assert settled(a, b, ny, nx, p, lo)
    b[node] = -0.0  # equal, but another bit pattern
    assert not settled(a, b, ny, nx, p, lo)
    a[node] = b[node] = np.nan  # NaN equals nothing, itself included
    assert not settled(a, b, ny, nx, p, lo)


@pytest.mark.parametrize(("boundary", "decay_dt"), [("zero_flux", 0.0), ("absorbing", 0.002)])
def test_diffuse_sources_settles_a_field_only_where_that_changes_no_bit(
    boundary: str, decay_dt: float
) -> None:
    # A small field held at fixed sources reaches the point where one substep leaves it
    # unchanged; from there on the job is settled, with every substep run or not.
    from crestrl.fields import kernels as fk

    grid = Grid(1.4, 0.1)
    rng = np.random.default_rng(10)
    table = grid.source_table(np.array([[0.4, 0.5], [1.0, 0.9]]), RADIUS)[None]
    jobs = np.array([(fk.SHARED, 0, 0, 0, -1, 2), (fk.SHARED, 1, 0, 0, 0, 2)], dtype=np.int64)
    on = rng.random((2, *grid.shape))
    off = on.copy()
    args = (np.ones(2), 0.2, decay_dt, boundary == "absorbing", 25)
    settled = []
    for _ in range(600):
        settled.append(fk.diffuse_sources(on, on[:0], on[:0, None], table, jobs, *args))
        skipped = fk.diffuse_sources(off, off[:0], off[:0, None], table, jobs, *args, settle=False)
        assert skipped == 0
        np.testing.assert_array_equal(on, off)
    assert settled[0] == 0 and settled[-1] == 2
    first = settled.index(2)
    assert all(s == 2 for s in settled[first:])
