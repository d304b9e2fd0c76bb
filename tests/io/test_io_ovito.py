"""OVITO opens our extended XYZ trajectories with the per-particle columns it knows."""

import numpy as np
import pytest

from crestrl.config import load_config
from crestrl.experiments import simulate
from crestrl.io.trajectory import write_extxyz
from crestrl.policies import GradientPolicy

ovito_io = pytest.importorskip("ovito.io")


def test_ovito_reads_positions_velocities_radius_ids(tmp_path):
    cfg = load_config("leaders_coa", ["leaders.count=3", "episode.max_steps=30"])
    res = simulate(cfg, lambda w: GradientPolicy(w.w_local), 1, seed=4, save_trajectories=1)
    traj = res.episodes[0].trajectory
    assert traj is not None
    path = tmp_path / "t.extxyz"
    write_extxyz(traj, path)
    pipeline = ovito_io.import_file(str(path))
    assert pipeline.source.num_frames == traj.positions.shape[0]
    frame = 7
    data = pipeline.compute(frame)
    assert data.particles.count == traj.positions.shape[1]
    np.testing.assert_allclose(data.particles.positions[:, :2], traj.positions[frame], atol=1e-12)
    np.testing.assert_allclose(data.particles.velocities[:, :2], traj.velocities[frame], atol=1e-12)
    np.testing.assert_allclose(data.particles["Radius"], traj.diameters / 2)
    np.testing.assert_array_equal(data.particles.identifiers, np.arange(traj.positions.shape[1]))
    np.testing.assert_array_equal(data.particles["kind"], traj.kinds)
    assert data.attributes["Step"] == frame
