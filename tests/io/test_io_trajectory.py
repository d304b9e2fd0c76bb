"""Trajectory container, exact .npz round trip, and extended XYZ read back with ASE."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crestrl.io import (
    ARRIVED,
    FOLLOWER,
    LEADER,
    MOVING,
    PLACODE,
    REMOVED,
    Trajectory,
    load_trajectory,
    save_npz,
    save_trajectory,
    write_extxyz,
)

ase_io = pytest.importorskip("ase.io")

T, N = 5, 6  # frames; particles: 2 leaders, 3 followers, 1 placode
KINDS = [LEADER, LEADER, FOLLOWER, FOLLOWER, FOLLOWER, PLACODE]


def _traj(n_frames: int = T) -> Trajectory:
    rng = np.random.default_rng(42)
    states = np.full((n_frames, N), MOVING)
    states[2:, 1] = ARRIVED
    states[3:, 4] = REMOVED
    velocities = rng.normal(size=(n_frames, N, 2))
    velocities[:, -1] = 0.0  # placodes are fixed
    return Trajectory(
        positions=rng.uniform(0.0, 10.0, size=(n_frames, N, 2)),
        velocities=velocities,
        states=states,
        kinds=np.array(KINDS),
        diameters=np.array([0.5] * 5 + [1.25]),
        steps=np.arange(n_frames) * 100 + 7,
        dt=1e-3,
        box=10.0,
    )


def test_dtypes_and_properties() -> None:
    traj = _traj()
    assert traj.positions.dtype == np.float64
    assert traj.states.dtype == np.int8
    assert traj.kinds.dtype == np.int8
    assert traj.steps.dtype == np.int64
    assert (traj.n_frames, traj.n_particles) == (T, N)
    np.testing.assert_allclose(traj.times, (np.arange(T) * 100 + 7) * 1e-3)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("positions", np.zeros((T, N, 3)), r"positions has shape \(5, 6, 3\), expected \(T, N"),
        ("velocities", np.zeros((T, N - 1, 2)), "velocities has shape"),
        ("states", np.zeros((T + 1, N), dtype=np.int8), "states has shape"),
        ("diameters", np.zeros(N + 1), r"diameters has shape \(7,\), expected \(N,\)"),
        ("kinds", np.zeros((N, 1), dtype=np.int8), "kinds must be one-dimensional"),
        ("kinds", np.full(N, 0.5), "kinds has dtype float64"),
        ("kinds", np.full(N, 3), "kinds must be in"),
        ("states", np.full((T, N), -1), "states must be in"),
        ("dt", 0.0, "dt must be positive"),
        ("box", float("nan"), "box must be positive"),
    ],
)
def test_validation(field: str, value: object, match: str) -> None:
    good = _traj()
    fields = {name: getattr(good, name) for name in good.__dataclass_fields__}
    fields[field] = value
    with pytest.raises(ValueError, match=match):
        Trajectory(**fields)


def test_npz_round_trip_exact(tmp_path: Path) -> None:
    traj = _traj()
    path = tmp_path / "traj.npz"
    save_trajectory(traj, path)
    back = load_trajectory(path)
    for name in ("positions", "velocities", "states", "kinds", "diameters", "steps"):
        a, b = getattr(traj, name), getattr(back, name)
        assert a.dtype == b.dtype, name
        np.testing.assert_array_equal(a, b, strict=True)
    assert back.dt == traj.dt
    assert back.box == traj.box
    assert [p.name for p in tmp_path.iterdir()] == ["traj.npz"]


def test_load_rejects_other_npz(tmp_path: Path) -> None:
    path = tmp_path / "other.npz"
    save_npz(path, positions=np.zeros((1, 1, 2)))
    with pytest.raises(ValueError, match="not a crestrl trajectory"):
        load_trajectory(path)


def test_extxyz_read_back_with_ase(tmp_path: Path) -> None:
    traj = _traj()
    path = tmp_path / "traj.extxyz"
    write_extxyz(traj, path)
    assert [p.name for p in tmp_path.iterdir()] == ["traj.extxyz"]
    frames = ase_io.read(path, index=":")
    assert len(frames) == T
    for t, atoms in enumerate(frames):
        assert len(atoms) == N
        assert atoms.get_chemical_symbols() == ["C", "C", "N", "N", "N", "O"]
        np.testing.assert_allclose(atoms.positions[:, :2], traj.positions[t], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(atoms.positions[:, 2], 0.0)
        # ASE keeps the non-standard "velo" column as a plain array (it does not become
        # momenta, so atoms.get_velocities() is all zero).
        velo = atoms.arrays["velo"]
        np.testing.assert_allclose(velo[:, :2], traj.velocities[t], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(velo[:, 2], 0.0)
        np.testing.assert_allclose(atoms.arrays["radius"], traj.diameters / 2, atol=1e-12)
        np.testing.assert_array_equal(atoms.arrays["kind"], traj.kinds)
        np.testing.assert_array_equal(atoms.arrays["id"], np.arange(N))
        np.testing.assert_array_equal(atoms.arrays["state"], traj.states[t])
        assert atoms.info["Step"] == traj.steps[t]
        assert atoms.info["Time"] == pytest.approx(traj.steps[t] * traj.dt, abs=1e-12)
        np.testing.assert_allclose(atoms.cell.array, np.diag([10.0, 10.0, 1.0]))
        assert not atoms.pbc.any()


def test_extxyz_every(tmp_path: Path) -> None:
    traj = _traj()
    path = tmp_path / "traj.extxyz"
    write_extxyz(traj, path, every=2)
    frames = ase_io.read(path, index=":")
    assert [a.info["Step"] for a in frames] == traj.steps[::2].tolist()  # frames 0, 2, 4
    for atoms, t in zip(frames, range(0, T, 2), strict=True):
        np.testing.assert_allclose(atoms.positions[:, :2], traj.positions[t], atol=1e-9)


@pytest.mark.parametrize("every", [0, -1, 1.5, True])
def test_extxyz_every_must_be_positive_int(tmp_path: Path, every: object) -> None:
    with pytest.raises(ValueError, match="every"):
        write_extxyz(_traj(), tmp_path / "t.extxyz", every=every)  # type: ignore[arg-type]
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------ field frames


def _with_fields(traj: Trajectory, n: int = 6) -> Trajectory:
    rng = np.random.default_rng(1)
    fields = {name: getattr(traj, name) for name in traj.__dataclass_fields__}
    fields.update(
        c3a=rng.random((3, n, n)),  # float64 in: stored as float32
        c3a_frames=np.array([0, 2, 4]),
        sdf1=rng.random((n, n)).astype(np.float32),
        field_spacing=2.0,  # 6 nodes over [0, 10]
    )
    return Trajectory(**fields)


def test_npz_round_trip_with_field_frames(tmp_path: Path) -> None:
    traj = _with_fields(_traj())
    assert traj.c3a is not None and traj.c3a.dtype == np.float32
    assert traj.field_shape == (6, 6)
    path = tmp_path / "traj.npz"
    save_trajectory(traj, path)
    back = load_trajectory(path)
    for name in ("c3a", "c3a_frames", "sdf1"):
        np.testing.assert_array_equal(getattr(back, name), getattr(traj, name), strict=True)
    assert back.field_spacing == 2.0
    np.testing.assert_array_equal(back.positions, traj.positions, strict=True)


def test_npz_without_field_frames_loads_as_none(tmp_path: Path) -> None:
    path = tmp_path / "traj.npz"
    save_trajectory(_traj(), path)
    with np.load(path) as data:
        assert "c3a" not in data.files and "sdf1" not in data.files
    back = load_trajectory(path)
    assert back.c3a is None and back.c3a_frames is None and back.sdf1 is None
    assert back.field_spacing is None and back.field_shape is None
    assert back.c3a_at(0) is None


def test_c3a_at_holds_the_latest_stored_frame() -> None:
    traj = _with_fields(_traj())
    assert traj.c3a is not None
    for frame, stored in [(0, 0), (1, 0), (2, 1), (3, 1), (4, 2)]:
        np.testing.assert_array_equal(traj.c3a_at(frame), traj.c3a[stored])


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"c3a_frames": None}, "together"),
        ({"c3a_frames": np.array([0, 2])}, "c3a_frames has shape"),
        ({"c3a_frames": np.array([0, 2, 2])}, "increase strictly"),
        ({"c3a_frames": np.array([0, 2, 5])}, "increase strictly"),
        ({"sdf1": np.zeros((5, 5))}, "sdf1 has"),
        ({"field_spacing": None}, "field_spacing is required"),
        ({"field_spacing": 2.5}, "does not fit"),
        ({"c3a": np.zeros((3, 6)), "sdf1": None}, "3 dimensions"),
    ],
)
def test_field_validation(changes: dict[str, object], match: str) -> None:
    good = _with_fields(_traj())
    fields = {name: getattr(good, name) for name in good.__dataclass_fields__}
    fields.update(changes)
    with pytest.raises(ValueError, match=match):
        Trajectory(**fields)
