"""Tests of gradient sampling: exactness on linear fields, walls, numba = NumPy, unit vectors."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from crestrl.fields import (
    Grid,
    gradient_at,
    gradient_at_each,
    gradient_at_each_reference,
    gradient_at_reference,
    interpolate,
    ring_gradient,
    unit,
)

GRID = Grid()
X = GRID.coords[None, :]
Y = GRID.coords[:, None]
LINEAR = 0.3 * X - 0.7 * Y + 2.0  # grad = (0.3, -0.7)


@pytest.fixture(autouse=True)
def _raise_on_fp_errors() -> Iterator[None]:
    with np.errstate(all="raise"):
        yield


@pytest.mark.parametrize("boundary", ["zero_flux", "absorbing"])
def test_gradient_of_linear_field_is_exact_in_the_interior(boundary: str) -> None:
    points = np.random.default_rng(0).uniform(0.1, 9.9, size=(200, 2))
    g = gradient_at_reference(LINEAR, points, 0.1, boundary)
    assert np.abs(g - [0.3, -0.7]).max() < 1e-12


def test_absorbing_one_sided_differences_are_exact_on_the_walls() -> None:
    points = np.array([[0.0, 0.0], [10.0, 3.33], [4.2, 10.0], [0.05, 9.97]])
    g = gradient_at_reference(LINEAR, points, 0.1, "absorbing")
    assert np.abs(g - [0.3, -0.7]).max() < 1e-12


def test_zero_flux_wall_has_no_normal_gradient() -> None:
    points = np.array([[0.0, 2.34], [10.0, 7.5], [-1.0, 5.0], [3.3, 12.0]])  # last two clipped
    g = gradient_at_reference(LINEAR, points, 0.1, "zero_flux")
    assert np.abs(g[:3, 0]).max() == 0.0  # x walls: no d/dx
    assert g[3, 1] == 0.0  # top wall: no d/dy
    assert g[0, 1] == pytest.approx(-0.7, abs=1e-12)  # the tangential part is kept


def test_interpolate_is_exact_for_bilinear_fields() -> None:
    field = (X - 1.0) * (Y + 2.0)
    points = np.random.default_rng(1).uniform(0.0, 10.0, size=(50, 2))
    expected = (points[:, 0] - 1.0) * (points[:, 1] + 2.0)
    assert np.abs(interpolate(field, points) - expected).max() < 1e-12


@pytest.mark.parametrize("boundary", ["zero_flux", "absorbing"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_numba_gradients_equal_numpy(boundary: str, dtype: type) -> None:
    rng = np.random.default_rng(2)
    C = rng.random(GRID.shape).astype(dtype)
    points = rng.uniform(-0.5, 10.5, size=(300, 2))
    points[:5] = [[0.0, 0.0], [10.0, 10.0], [10.0, 0.0], [0.0, 10.0], [5.0, 10.0]]
    absorbing = boundary == "absorbing"
    compiled = gradient_at(C, points, 0.1, absorbing)
    assert np.abs(compiled - gradient_at_reference(C, points, 0.1, boundary)).max() <= 1e-12
    fields = rng.random((7, *GRID.shape)).astype(dtype)
    each = gradient_at_each_reference(fields, points[:7], 0.1, boundary)
    assert np.abs(gradient_at_each(fields, points[:7], 0.1, absorbing) - each).max() <= 1e-12
    assert (
        np.abs(each[3] - gradient_at_reference(fields[3], points[3:4], 0.1, boundary)[0]).max()
        == 0.0
    )


def test_nan_points_are_refused() -> None:
    with pytest.raises(ValueError, match="NaN"):
        gradient_at_reference(LINEAR, [[np.nan, 1.0]])
    with pytest.raises(ValueError, match="NaN"):
        gradient_at(LINEAR, np.array([[1.0, np.nan]]), 0.1, False)


def test_unit_vectors_and_the_zero_guard() -> None:
    v = np.array([[3.0, 4.0], [0.0, 0.0], [1e-13, -1e-13], [-2e-3, 0.0]])
    u = unit(v)
    np.testing.assert_allclose(u[0], [0.6, 0.8], rtol=0, atol=1e-15)
    assert (u[1] == 0.0).all() and (u[2] == 0.0).all()
    np.testing.assert_array_equal(u[3], [-1.0, 0.0])
    assert np.abs(np.hypot(u[[0, 3], 0], u[[0, 3], 1]) - 1.0).max() < 1e-15
    assert (unit(v, eps=1.0)[0] != 0.0).all() and (unit(v, eps=1.0)[3] == 0.0).all()


def test_ring_gradient_is_exact_for_linear_fields() -> None:
    points = np.random.default_rng(3).uniform(1.0, 9.0, size=(20, 2))
    g = ring_gradient(LINEAR, points, radius=0.5)
    assert np.abs(g - [0.3, -0.7]).max() < 1e-12


def test_ring_gradient_at_a_zero_flux_wall_sees_the_mirror() -> None:
    # A field symmetric under the x-mirror at x = 0 has no x-gradient there.
    field = np.cos(X) + Y**2
    g = ring_gradient(field, [[0.0, 5.0]], radius=0.5, n_samples=32)
    assert abs(g[0, 0]) < 1e-12
    assert g[0, 1] == pytest.approx(10.0, rel=0.01)  # d/dy y^2 at y = 5


def test_ring_gradient_approximates_a_smooth_gradient() -> None:
    field = np.exp(-((X - 5.0) ** 2 + (Y - 5.0) ** 2) / 4.0)
    p = np.array([[6.0, 5.5]])
    exact = -0.5 * np.array([1.0, 0.5]) * np.exp(-(1.0 + 0.25) / 4.0)
    g = ring_gradient(field, p, radius=0.25)
    # Bilinear sampling of a curved field on a 0.1 grid costs about 1.5 %.
    assert np.abs(g[0] - exact).max() / np.abs(exact).max() < 0.03


def test_unit_keeps_leading_axes() -> None:
    v = np.zeros((3, 4, 2))
    v[1, 2] = (0.0, -5.0)
    u = unit(v)
    assert u.shape == (3, 4, 2)
    np.testing.assert_array_equal(u[1, 2], [0.0, -1.0])
    assert np.abs(u).sum() == 1.0
