"""Shared output of the tests/cli modules."""

import pytest

from jaxsph import cli

# a small 2D scene with one free colloid (nondimensional): 30 steps, snapshots at steps 0, 10, 20, 30
SEDIMENTATION = """
[scene]
name = "sedimentation"
n_radius = 3
box_ratio = 6.0
[time]
t_end = 0.3
dt = 0.01
[output]
snapshot_every = 10
checkpoint_every = 20
"""


@pytest.fixture(scope="session")
def colloid_run(tmp_path_factory):
    """One small complete `jaxsph run` of a scene with one free colloid: the path of its output."""
    d = tmp_path_factory.mktemp("colloid_run")
    (d / "sed.toml").write_text(SEDIMENTATION)
    assert cli.main(["run", str(d / "sed.toml"), "--out", str(d / "sed.h5"), "--quiet"]) == 0
    return d / "sed.h5"
