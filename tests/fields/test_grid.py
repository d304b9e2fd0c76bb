"""Tests of the node grid: sizes, disk sources and the conserved trapezoid total."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from crestrl.errors import ConfigError
from crestrl.fields import Grid
from crestrl.fields import kernels as fk


@pytest.fixture(autouse=True)
def _raise_on_fp_errors() -> Iterator[None]:
    with np.errstate(all="raise"):
        yield


def _brute_disk(grid: Grid, center: tuple[float, float], radius: float) -> np.ndarray:
    x = grid.coords[None, :]
    y = grid.coords[:, None]
    inside = (x - center[0]) ** 2 + (y - center[1]) ** 2 <= (radius + 1e-9) ** 2
    return np.flatnonzero(inside.ravel())


def test_paper_grid_has_101_nodes_per_side() -> None:
    grid = Grid()
    assert grid.n == 101
    assert grid.shape == (101, 101)
    assert grid.coords.shape == (101,)
    assert grid.coords[-1] == pytest.approx(10.0, abs=1e-12)
    assert grid.coords[1] == pytest.approx(0.1, abs=1e-15)


def test_grid_refuses_non_integer_cell_count() -> None:
    with pytest.raises(ConfigError, match=r"size=10\.0, spacing=0\.3") as info:
        Grid(10.0, 0.3)
    assert "\n" not in str(info.value)
    with pytest.raises(ConfigError):
        Grid(10.0, -0.1)


def test_disk_of_radius_quarter_covers_21_nodes() -> None:
    grid = Grid()
    nodes = grid.disk_nodes((5.0, 5.0), 0.25)
    # Offsets (i, j) with i^2 + j^2 <= 6.25: 5 + 2 * 5 + 2 * 3 = 21.
    assert len(nodes) == 21
    assert nodes.dtype == np.int64
    assert 50 * 101 + 50 in nodes
    np.testing.assert_array_equal(nodes, _brute_disk(grid, (5.0, 5.0), 0.25))


def test_disk_in_a_corner_keeps_only_the_quarter_inside() -> None:
    nodes = Grid().disk_nodes((0.0, 0.0), 0.25)
    # Quarter of the 21-node disk, axes included: 3 + 3 + 2.
    assert len(nodes) == 8


def test_disk_nodes_match_brute_force_at_off_grid_centres() -> None:
    grid = Grid()
    rng = np.random.default_rng(3)
    for center in rng.uniform(-0.3, 10.3, size=(40, 2)):
        c = (float(center[0]), float(center[1]))
        np.testing.assert_array_equal(grid.disk_nodes(c, 0.25), _brute_disk(grid, c, 0.25))


def test_source_table_pads_with_minus_one() -> None:
    grid = Grid()
    table = grid.source_table([(5.0, 5.0), (0.0, 0.0), (20.0, 20.0)], 0.25)
    assert table.shape == (3, 21)
    assert (table[0] >= 0).sum() == 21
    assert (table[1] >= 0).sum() == 8
    assert (table[2] == -1).all()
    assert Grid().source_table(np.zeros((0, 2)), 0.25).shape == (0, 1)


@pytest.mark.parametrize("spacing", [0.1, 0.25])
def test_compiled_source_tables_match_grid_source_table(spacing: float) -> None:
    grid = Grid(10.0, spacing)
    rng = np.random.default_rng(11)
    # Centres inside, on nodes, on the walls and outside the box.
    pos = rng.uniform(-0.4, 10.4, size=(3, 7, 2))
    pos[0, 0] = (5.0, 5.0)
    pos[0, 1] = (0.0, 10.0)
    pos[1, 2] = (3.0 + spacing / 2, 7.0)
    secreting = rng.random((3, 7)) < 0.8
    secreting[2, :] = False
    got = fk.source_tables(pos, secreting, 0.25, grid.n, grid.spacing)
    assert got.shape[:2] == (3, 7)
    for b in range(3):
        want = grid.source_table(pos[b], 0.25)
        for j in range(7):
            row = got[b, j]
            if not secreting[b, j]:
                assert (row == -1).all()
                continue
            nodes = want[j][want[j] >= 0]
            np.testing.assert_array_equal(row[: len(nodes)], nodes)
            assert (row[len(nodes) :] == -1).all()


def test_integrate_constant_and_linear_fields() -> None:
    grid = Grid()
    assert grid.integrate(np.ones(grid.shape)) == pytest.approx(100.0, rel=1e-13)
    # The trapezoid rule is exact for a linear field: int x dx dy = 10 * 50.
    x = np.broadcast_to(grid.coords[None, :], grid.shape)
    assert grid.integrate(x) == pytest.approx(500.0, rel=1e-13)
