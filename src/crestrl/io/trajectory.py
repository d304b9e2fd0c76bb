"""Particle trajectories: an in-memory container, ``.npz`` storage and extended XYZ export.

A trajectory holds ``T`` frames of ``N`` particles. ``N`` counts every particle: the neural
crest (NC) cells first (leaders and followers), then the fixed placode cells. Positions are in
the simulation box ``[0, box] x [0, box]``.

It may also hold chemical fields, for plots and videos: C3a at some frames (the field changes
every step; storing a subset keeps files small) and the stationary Sdf1 field once. Field
arrays are ``C[iy, ix]`` at nodes ``x = ix * field_spacing``, ``y = iy * field_spacing``, the
layout of :mod:`crestrl.fields.grid`, possibly every k-th node of the simulation grid.

Particle kinds (:data:`LEADER`, :data:`FOLLOWER`, :data:`PLACODE`) and cell states
(:data:`MOVING`, :data:`ARRIVED`, :data:`REMOVED`) are small integers stored as ``int8``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Final

import numpy as np
import numpy.typing as npt

from crestrl.io.atomic import atomic_path
from crestrl.io.atomic import save_npz as _save_arrays
from crestrl.kinds import ARRIVED, FOLLOWER, LEADER, MOVING, PLACODE, REMOVED

__all__ = [
    "ARRIVED",
    "FOLLOWER",
    "KIND_SYMBOLS",
    "LEADER",
    "MOVING",
    "PLACODE",
    "REMOVED",
    "Trajectory",
    "load_npz",
    "save_npz",
    "write_extxyz",
]

StrPath = str | os.PathLike[str]

#: Chemical symbol written as the extended XYZ ``species`` of each kind. The symbols carry no
#: chemistry: readers such as ASE only accept real element symbols, and OVITO turns them into
#: particle types. The ``kind`` column is the authoritative type.
KIND_SYMBOLS: Final[Mapping[int, str]] = MappingProxyType(
    {LEADER: "C", FOLLOWER: "N", PLACODE: "O"}
)

_KINDS = (LEADER, FOLLOWER, PLACODE)
_STATES = (MOVING, ARRIVED, REMOVED)

# Bumped whenever the .npz layout changes incompatibly; load_npz refuses other versions. The
# optional field arrays were added without a bump: files without them still read the same.
_NPZ_FORMAT: Final = "crestrl.trajectory"
_NPZ_VERSION: Final = 1


def _as_array(name: str, value: object, dtype: type[np.generic]) -> npt.NDArray[np.generic]:
    arr = np.asarray(value)
    # "same_kind" allows int64 -> int8 or float32 -> float64 but refuses float -> int, which
    # would silently truncate.
    if not np.can_cast(arr.dtype, dtype, casting="same_kind"):
        raise ValueError(f"{name} has dtype {arr.dtype}, which cannot be converted to {dtype}")
    return arr.astype(dtype, copy=False)


@dataclass(frozen=True, eq=False)
class Trajectory:
    """``T`` frames of ``N`` particles (NC cells first, then placodes).

    Attributes:
        positions: ``(T, N, 2)`` float64, particle centres.
        velocities: ``(T, N, 2)`` float64, particle velocities.
        states: ``(T, N)`` int8, :data:`MOVING`, :data:`ARRIVED` or :data:`REMOVED`.
        kinds: ``(N,)`` int8, :data:`LEADER`, :data:`FOLLOWER` or :data:`PLACODE`.
        diameters: ``(N,)`` float64, particle diameters.
        steps: ``(T,)`` int64, the particle-dynamics step of each frame.
        dt: particle time step; frame ``t`` is at time ``steps[t] * dt``.
        box: side length of the square simulation box.
        c3a: ``(K, ny, nx)`` float32 or ``None``, the shared C3a field at ``K`` of the frames.
        c3a_frames: ``(K,)`` int64 or ``None``, the frame index (not the step) of each ``c3a``
            entry, strictly increasing in ``[0, T)``; given exactly when ``c3a`` is.
        sdf1: ``(ny, nx)`` float32 or ``None``, the stationary Sdf1 field.
        field_spacing: node distance of ``c3a`` and ``sdf1``; required when either is given.

    Inputs are converted to these dtypes (only where no truncation can happen, e.g. int64 to
    int8 but not float to int) and their shapes are checked; a mismatch raises ``ValueError``
    naming the field. The arrays are not copied when they already have the right dtype, so do
    not modify them afterwards. ``eq=False``: element-wise array comparison has no single truth
    value, so instances compare by identity.
    """

    positions: npt.NDArray[np.float64]
    velocities: npt.NDArray[np.float64]
    states: npt.NDArray[np.int8]
    kinds: npt.NDArray[np.int8]
    diameters: npt.NDArray[np.float64]
    steps: npt.NDArray[np.int64]
    dt: float
    box: float
    c3a: npt.NDArray[np.float32] | None = None
    c3a_frames: npt.NDArray[np.int64] | None = None
    sdf1: npt.NDArray[np.float32] | None = None
    field_spacing: float | None = None

    def __post_init__(self) -> None:
        dtypes: dict[str, type[np.generic]] = {
            "positions": np.float64,
            "velocities": np.float64,
            "states": np.int8,
            "kinds": np.int8,
            "diameters": np.float64,
            "steps": np.int64,
        }
        for name, dtype in dtypes.items():
            # Frozen dataclass: object.__setattr__ is the sanctioned way to normalise fields.
            object.__setattr__(self, name, _as_array(name, getattr(self, name), dtype))
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "box", float(self.box))

        for name in ("kinds", "steps"):
            if getattr(self, name).ndim != 1:
                raise ValueError(
                    f"{name} must be one-dimensional, got shape {getattr(self, name).shape}"
                )
        n_frames, n_particles = self.steps.shape[0], self.kinds.shape[0]
        expected = {
            "positions": ((n_frames, n_particles, 2), "(T, N, 2)"),
            "velocities": ((n_frames, n_particles, 2), "(T, N, 2)"),
            "states": ((n_frames, n_particles), "(T, N)"),
            "diameters": ((n_particles,), "(N,)"),
        }
        for name, (shape, symbolic) in expected.items():
            actual = getattr(self, name).shape
            if actual != shape:
                raise ValueError(
                    f"{name} has shape {actual}, expected {symbolic} = {shape} "
                    f"(T = {n_frames} from steps, N = {n_particles} from kinds)"
                )

        if not np.isin(self.kinds, _KINDS).all():
            raise ValueError(f"kinds must be in {_KINDS}, got {np.unique(self.kinds).tolist()}")
        if not np.isin(self.states, _STATES).all():
            raise ValueError(f"states must be in {_STATES}, got {np.unique(self.states).tolist()}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be positive and finite, got {self.dt}")
        if not (np.isfinite(self.box) and self.box > 0):
            raise ValueError(f"box must be positive and finite, got {self.box}")
        self._check_fields()

    def _check_fields(self) -> None:
        optional: dict[str, tuple[type[np.generic], int]] = {
            "c3a": (np.float32, 3),
            "c3a_frames": (np.int64, 1),
            "sdf1": (np.float32, 2),
        }
        for name, (dtype, ndim) in optional.items():
            value = getattr(self, name)
            if value is None:
                continue
            arr = _as_array(name, value, dtype)
            if arr.ndim != ndim:
                raise ValueError(f"{name} must have {ndim} dimensions, got shape {arr.shape}")
            object.__setattr__(self, name, arr)
        if (self.c3a is None) != (self.c3a_frames is None):
            raise ValueError("c3a and c3a_frames must be given together")
        if self.c3a is not None and self.c3a_frames is not None:
            frames = self.c3a_frames
            if frames.shape != (self.c3a.shape[0],):
                raise ValueError(
                    f"c3a_frames has shape {frames.shape}, expected (K,) = ({self.c3a.shape[0]},)"
                )
            if frames.size and (
                frames[0] < 0 or frames[-1] >= self.n_frames or np.any(np.diff(frames) <= 0)
            ):
                raise ValueError(
                    f"c3a_frames must increase strictly within [0, {self.n_frames}), "
                    f"got {frames.tolist()}"
                )
        if self.c3a is not None and self.sdf1 is not None and self.c3a.shape[1:] != self.sdf1.shape:
            raise ValueError(
                f"c3a frames have shape {self.c3a.shape[1:]} but sdf1 has {self.sdf1.shape}"
            )
        shape = self.field_shape
        if shape is None:
            if self.field_spacing is not None:
                raise ValueError("field_spacing is given but there is no c3a or sdf1 field")
            return
        if self.field_spacing is None:
            raise ValueError("field_spacing is required with c3a or sdf1")
        h = float(self.field_spacing)
        object.__setattr__(self, "field_spacing", h)
        extent = (max(shape) - 1) * h if np.isfinite(h) else np.inf
        if not (h > 0 and extent <= self.box * (1 + 1e-9)):
            raise ValueError(
                f"field_spacing = {h} with {shape} nodes does not fit the box [0, {self.box}]"
            )

    @property
    def n_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.steps.shape[0])

    @property
    def n_particles(self) -> int:
        """Number of particles ``N`` (NC cells and placodes)."""
        return int(self.kinds.shape[0])

    @property
    def times(self) -> npt.NDArray[np.float64]:
        """``(T,)`` float64, the time of each frame, ``steps * dt``."""
        return np.asarray(self.steps * self.dt, dtype=np.float64)

    @property
    def field_shape(self) -> tuple[int, int] | None:
        """``(ny, nx)`` of the stored fields, or ``None`` when there are none."""
        if self.sdf1 is not None:
            return (int(self.sdf1.shape[0]), int(self.sdf1.shape[1]))
        if self.c3a is not None:
            return (int(self.c3a.shape[1]), int(self.c3a.shape[2]))
        return None

    def c3a_at(self, frame: int) -> npt.NDArray[np.float32] | None:
        """The C3a field shown at ``frame``: the latest stored one at or before it, ``(ny, nx)``.

        ``None`` without C3a frames, or before the first stored one.
        """
        if self.c3a is None or self.c3a_frames is None:
            return None
        k = int(np.searchsorted(self.c3a_frames, frame, side="right")) - 1
        return self.c3a[k] if k >= 0 else None


def save_npz(traj: Trajectory, path: StrPath) -> None:
    """Save ``traj`` to a compressed ``.npz`` file at exactly ``path``, atomically.

    Stores every field under its own name (``dt``, ``box`` and ``field_spacing`` as 0-d float64
    arrays) plus a format tag and version; the optional fields only when present. :func:`load_npz`
    restores it bit for bit.
    """
    fields: dict[str, npt.NDArray[np.generic]] = {}
    if traj.c3a is not None and traj.c3a_frames is not None:
        fields["c3a"] = traj.c3a
        fields["c3a_frames"] = traj.c3a_frames
    if traj.sdf1 is not None:
        fields["sdf1"] = traj.sdf1
    if traj.field_spacing is not None:
        fields["field_spacing"] = np.array(traj.field_spacing, dtype=np.float64)
    _save_arrays(
        path,
        format=np.array(_NPZ_FORMAT),
        version=np.array(_NPZ_VERSION, dtype=np.int64),
        positions=traj.positions,
        velocities=traj.velocities,
        states=traj.states,
        kinds=traj.kinds,
        diameters=traj.diameters,
        steps=traj.steps,
        dt=np.array(traj.dt, dtype=np.float64),
        box=np.array(traj.box, dtype=np.float64),
        **fields,
    )


def load_npz(path: StrPath) -> Trajectory:
    """Load a trajectory written by :func:`save_npz`.

    Raises ``ValueError`` if the file is not a crestrl trajectory of a supported version, or
    if its arrays are inconsistent. Files without field frames (written before they existed, or
    without them) load with ``c3a``, ``sdf1`` and ``field_spacing`` set to ``None``.
    """
    # allow_pickle=False: a trajectory holds only numeric and string arrays, and unpickling an
    # untrusted file could run arbitrary code.
    with np.load(path, allow_pickle=False) as data:
        if "format" not in data.files or str(data["format"]) != _NPZ_FORMAT:
            raise ValueError(f"{path} is not a crestrl trajectory file")
        version = int(data["version"])
        if version != _NPZ_VERSION:
            raise ValueError(
                f"{path} has trajectory format version {version}; "
                f"this crestrl reads version {_NPZ_VERSION}"
            )
        return Trajectory(
            positions=data["positions"],
            velocities=data["velocities"],
            states=data["states"],
            kinds=data["kinds"],
            diameters=data["diameters"],
            steps=data["steps"],
            dt=float(data["dt"]),
            box=float(data["box"]),
            c3a=data["c3a"] if "c3a" in data.files else None,
            c3a_frames=data["c3a_frames"] if "c3a_frames" in data.files else None,
            sdf1=data["sdf1"] if "sdf1" in data.files else None,
            field_spacing=float(data["field_spacing"]) if "field_spacing" in data.files else None,
        )


def _fmt(x: float) -> str:
    # repr gives the shortest string that reads back as the same float64, so the file loses
    # no precision and stays as short as possible; "nan"/"inf" are read by ASE and OVITO.
    return repr(float(x))


def write_extxyz(traj: Trajectory, path: StrPath, *, every: int = 1) -> None:
    """Write ``traj`` as a multi-frame extended XYZ file (for OVITO and ASE), atomically.

    Writes frames ``0, every, 2 * every, ...`` (``traj`` frames ``[::every]``). Each frame is a
    particle-count line, a comment line and one line per particle. The comment line holds
    ``Lattice="L 0 0 0 L 0 0 0 1.0"`` (the box, with a unit z extent), the ``Properties``
    below, ``Time=<step * dt>``, ``Step=<step>`` and ``pbc="F F F"``.

    Per-particle columns, declared as::

        Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1:kind:I:1:id:I:1:state:I:1

    - ``species``: ``C`` for a leader, ``N`` for a follower, ``O`` for a placode
      (:data:`KIND_SYMBOLS`). These are stand-in element symbols, needed because ASE accepts
      only chemical symbols; OVITO shows them as particle types. ``kind`` is authoritative.
    - ``pos``: x, y and z = 0. ``velo``: vx, vy and vz = 0.
    - ``radius``: half the diameter (OVITO draws particles with it).
    - ``kind``, ``state``: the integer codes; ``id``: the 0-based particle index.

    ASE stores ``velo``, ``radius``, ``kind``, ``id`` and ``state`` in ``atoms.arrays``
    unchanged (``velo`` is not turned into momenta).
    """
    if isinstance(every, bool) or not isinstance(every, int | np.integer) or every < 1:
        raise ValueError(f"every must be a positive integer, got {every!r}")

    box = _fmt(traj.box)
    lattice = f'Lattice="{box} 0 0 0 {box} 0 0 0 1.0"'
    properties = "Properties=species:S:1:pos:R:3:velo:R:3:radius:R:1:kind:I:1:id:I:1:state:I:1"
    # Per-particle columns that do not change between frames, formatted once.
    symbols = [KIND_SYMBOLS[int(k)] for k in traj.kinds]
    radii = [_fmt(d / 2.0) for d in traj.diameters]
    kinds = [str(int(k)) for k in traj.kinds]
    n = traj.n_particles

    with atomic_path(path) as tmp, open(tmp, "w", encoding="ascii", newline="\n") as fh:
        for t in range(0, traj.n_frames, every):
            step = int(traj.steps[t])
            fh.write(f"{n}\n")
            fh.write(
                f'{lattice} {properties} Time={_fmt(step * traj.dt)} Step={step} pbc="F F F"\n'
            )
            pos = traj.positions[t].tolist()
            vel = traj.velocities[t].tolist()
            states = traj.states[t].tolist()
            fh.writelines(
                f"{symbols[i]} {pos[i][0]!r} {pos[i][1]!r} 0.0 {vel[i][0]!r} {vel[i][1]!r} 0.0 "
                f"{radii[i]} {kinds[i]} {i} {states[i]}\n"
                for i in range(n)
            )
