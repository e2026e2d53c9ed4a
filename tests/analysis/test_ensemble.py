"""`jaxsph.analysis.ensemble.analyse_run` on a tiny full-model roller ensemble run by `jaxsph run`."""

import math

import h5py
import numpy as np
import pytest

from jaxsph import cli
from jaxsph import io as jio
from jaxsph.analysis.ensemble import analyse_run
from jaxsph.errors import InputError
from jaxsph.scenes import roller_ensemble

TINY = """
[scene]
name = "roller_ensemble"
kernel = "wendland_c2"
n_colloids = 2
n_lateral = 8
n_height = 4
[time]
t_end = {t_end}
[output]
snapshot_every = 157
checkpoint_every = 314
"""


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """Two rollers in an 8 x 8 x 4 slab for 1.25 field periods (786 steps)."""
    d = tmp_path_factory.mktemp("ens")
    p = d / "tiny.toml"
    p.write_text(TINY.format(t_end=1.25 * 1.864))
    assert cli.main(["run", str(p), "--out", str(d / "tiny.h5"), "--quiet"]) == 0
    return d / "tiny.h5"


def _quat_rotate(q, v):
    """v rotated by the unit quaternion q = (w, x, y, z): v + 2 w (u x v) + 2 u x (u x v)."""
    w, u = q[..., :1], q[..., 1:]
    c = np.cross(u, v)
    return v + 2 * w * c + 2 * np.cross(u, c)


def test_ensemble_analysis_matches_a_direct_computation(tiny_run):
    s = analyse_run(tiny_run, skip_periods=0.2)
    d = jio.read_output(tiny_run)
    col = d["colloids"]
    sc = roller_ensemble(kernel="wendland_c2", n_colloids=2, n_lateral=8, n_height=4)
    f = float(sc.ext.freq)
    assert s["complete"] and s["steps_done"] == d["attrs"]["n_steps"] and s["n_colloids"] == 2
    assert s["periods_done"] == pytest.approx(1.25, abs=0.01)
    assert s["wall_s"] is not None and s["wall_s"] >= 0
    # phi_R of the last snapshot from its definition: mean of (r - c) x v / (|r - c| |v|)
    c = np.asarray(sc.ext.centre)[:2]
    r, v = col["R"][-1, :, :2] - c, col["V"][-1, :, :2]
    phi = np.mean((r[:, 0] * v[:, 1] - r[:, 1] * v[:, 0]) / (np.linalg.norm(r, axis=1) * np.linalg.norm(v, axis=1)))
    assert s["series"]["phi_R"][-1] == pytest.approx(phi, abs=1e-5)
    # heights above the wall in radii: the start sits at the contact rest height
    z_wall = float(sc.ext.wall.z)
    assert s["series"]["height_mean"][0] == pytest.approx(s["s_rest"], abs=1e-6)
    assert s["series"]["height_max"][-1] == pytest.approx(np.max(col["R"][-1, :, 2] - z_wall), abs=1e-5)
    # slip and spin of the last snapshot
    w = 2 * math.pi * f
    vp, op = np.linalg.norm(col["V"][-1, :, :2], axis=1), np.linalg.norm(col["omega"][-1, :, :2], axis=1)
    assert s["series"]["slip"][-1] == pytest.approx(vp.mean() / op.mean(), rel=1e-4)
    assert s["series"]["spin_over_w"][-1] == pytest.approx(op.mean() / w, rel=1e-4)
    V3, O3 = col["V"][-1], col["omega"][-1]
    along = np.sum(np.cross(O3, [0.0, 0.0, 1.0]) * V3) / np.sum(op ** 2)  # V . (Omega x z) / |Omega_par|^2, a = 1
    assert s["series"]["slip_along"][-1] == pytest.approx(along, rel=1e-4, abs=1e-6)
    # the drive turns the rollers: after a period they spin at a sizeable fraction of omega
    assert s["late"]["spin_over_w"] > 0.05
    # stroboscopic cos(theta): the one zero crossing after the start-up is t f = 1 (snapshot 4)
    assert s["stroboscopic"]["frames"] == 1
    k = int(np.argmin(np.abs(d["time"] * f - 1.0)))
    m = _quat_rotate(col["orient"][k], np.asarray(sc.bodies.moment_body, float))
    cz = m[:, 2] / np.linalg.norm(m, axis=1)
    assert s["stroboscopic"]["mean"] == pytest.approx(np.mean(cz), abs=1e-5)
    # per period: the one whole period holds the snapshots at t f = 0, 1/4, 1/2, 3/4 and ends at
    # the zero crossing t f = 1
    (row,) = s["per_period"]
    first = (d["time"] * f) < 1.0 - 0.02
    assert row["period"] == 1 and row["snapshots"] == int(first.sum()) == 4
    assert row["phi_R"] == pytest.approx(np.mean(s["series"]["phi_R"][:4]), abs=1e-7)
    assert row["height_max"] == pytest.approx(max(s["series"]["height_max"][:4]), abs=1e-7)
    assert row["slip_along"] == pytest.approx(np.mean(s["series"]["slip_along"][:4]), abs=1e-7)
    assert row["cos_theta_mean"] == pytest.approx(np.mean(cz), abs=1e-5)
    assert row["cos_theta_std"] == pytest.approx(np.std(cz), abs=1e-5)


def test_ensemble_analysis_refuses_a_file_without_colloids(tmp_path):
    p = tmp_path / "fluid.h5"
    with h5py.File(p, "w") as f:
        f.create_dataset("step", data=np.arange(3))
    with pytest.raises(InputError, match="no /colloids"):
        analyse_run(p)
    with pytest.raises(InputError, match="cannot open"):
        analyse_run(tmp_path / "missing.h5")
