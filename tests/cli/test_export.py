"""`jaxsph export RUN.h5 --to vtu|csv`: every snapshot's particles and colloids, read back exactly."""

import csv
import json
import shutil
import subprocess
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from jaxsph import cli
from jaxsph import export as jex
from jaxsph import io as jio

@pytest.fixture(scope="module")
def run(colloid_run):
    return colloid_run


def _csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def test_vtu_round_trips_every_snapshot_exactly(run, tmp_path):
    meshio = pytest.importorskip("meshio")
    out = tmp_path / "vtu"
    assert cli.main(["export", str(run), "--to", "vtu", "--out", str(out)]) == 0
    d = jio.read_output(run)
    col = d["colloids"]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"{g}_{k}.vtu" for g in ("particles", "colloids") for k in range(4)] + ["particles.pvd", "colloids.pvd"])
    for k in range(4):
        m = meshio.read(out / f"particles_{k}.vtu")
        assert m.cells[0].type == "vertex" and len(m.cells[0]) == d["r"].shape[1]
        np.testing.assert_array_equal(m.points[:, :2], d["r"][k])
        assert m.points.dtype == d["r"].dtype and np.all(m.points[:, 2] == 0)
        np.testing.assert_array_equal(m.point_data["velocity"][:, :2], d["v"][k])
        assert np.all(m.point_data["velocity"][:, 2] == 0)
        for name, ref in (("density", d["rho"][k]), ("pressure", d["p"][k]), ("kind", d["kind"]),
                          ("mass", d["mass"])):
            np.testing.assert_array_equal(m.point_data[name], ref, err_msg=name)
        c = meshio.read(out / f"colloids_{k}.vtu")
        np.testing.assert_array_equal(c.points[:, :2], col["R"][k])
        np.testing.assert_array_equal(c.point_data["orient"], col["orient"][k])
        np.testing.assert_array_equal(c.point_data["spin"][:, 2], col["omega"][k])
        np.testing.assert_array_equal(c.point_data["force"][:, :2], col["force"][k])
        np.testing.assert_array_equal(c.point_data["radius"], [1.0])
    assert not np.array_equal(d["r"][0], d["r"][-1])
    pvd = ET.parse(out / "particles.pvd").getroot()
    sets = pvd.findall("Collection/DataSet")
    assert [s.get("file") for s in sets] == [f"particles_{k}.vtu" for k in range(4)]
    np.testing.assert_array_equal([float(s.get("timestep")) for s in sets], d["time"])
    # the units, in the scene's own units, are named in each file
    assert "velocity L/T" in (out / "particles_0.vtu").read_text().splitlines()[1]


def test_csv_round_trips_every_snapshot_exactly(run, tmp_path):
    out = tmp_path / "csv"
    assert cli.main(["export", str(run), "--to", "csv", "--out", str(out)]) == 0
    d = jio.read_output(run)
    col = d["colloids"]
    for k in range(4):
        header, table = _csv(out / f"particles_{k}.csv")
        assert header == ["position_x [L]", "position_y [L]", "velocity_x [L/T]", "velocity_y [L/T]",
                          "density [M/L^3]", "pressure [M/(L T^2)]", "kind [1]", "mass [M/L]"]
        f32 = table.astype(np.float32)  # the stored type: parsing the text back gives each value exactly
        np.testing.assert_array_equal(f32[:, 0:2], d["r"][k])
        np.testing.assert_array_equal(f32[:, 2:4], d["v"][k])
        np.testing.assert_array_equal(f32[:, 4], d["rho"][k])
        np.testing.assert_array_equal(f32[:, 5], d["p"][k])
        np.testing.assert_array_equal(table[:, 6], d["kind"])
        header, table = _csv(out / f"colloids_{k}.csv")
        assert header[:4] == ["position_x [L]", "position_y [L]", "orient [rad]", "velocity_x [L/T]"]
        assert "spin_z [rad/T]" in header and header[-1] == "radius [L]"
        f32 = table.astype(np.float32)
        np.testing.assert_array_equal(f32[:, 0:2], col["R"][k])
        np.testing.assert_array_equal(f32[:, 2], col["orient"][k])
        np.testing.assert_array_equal(f32[:, header.index("spin_z [rad/T]")], col["omega"][k])


def test_csv_float64_and_quaternion_columns(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, 3)) * 10.0 ** rng.integers(-30, 30, size=(7, 3))
    q = rng.normal(size=(7, 4)).astype(np.float32)
    jex.write_csv(tmp_path / "t.csv", [("position", x, "m"), ("orient", q, "1"), ("kind", np.arange(7), "1")])
    header, table = _csv(tmp_path / "t.csv")
    assert header == ["position_x [m]", "position_y [m]", "position_z [m]", "orient_w [1]", "orient_x [1]",
                      "orient_y [1]", "orient_z [1]", "kind [1]"]
    np.testing.assert_array_equal(table[:, :3], x)  # 17 significant digits: float64 exactly
    np.testing.assert_array_equal(table[:, 3:7].astype(np.float32), q)
    np.testing.assert_array_equal(table[:, 7], np.arange(7))


def test_default_folder_beside_the_run(run, tmp_path, capsys):
    copy = tmp_path / "copy.h5"
    shutil.copy(run, copy)
    assert cli.main(["export", str(copy), "--to", "csv"]) == 0
    assert (tmp_path / "copy_csv" / "particles_3.csv").exists()
    assert "8 csv files" in capsys.readouterr().out


@pytest.mark.parametrize("case", ["missing", "not_jaxsph", "incomplete"])
def test_bad_input_is_a_one_line_error(case, run, tmp_path, capsys):
    path = tmp_path / "x.h5"
    if case == "not_jaxsph":
        with h5py.File(path, "w") as f:
            f["r"] = np.zeros((1, 2, 2))
    elif case == "incomplete":
        shutil.copy(run, path)
        with h5py.File(path, "r+") as f:
            f.attrs["complete"] = False
            f.attrs["status"] = "running"
    capsys.readouterr()
    assert cli.main(["export", str(path), "--to", "vtu", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxsph export: error: ") and str(path) in err[0]
    assert {"missing": "no such file", "not_jaxsph": "not a jaxsph output",
            "incomplete": "incomplete"}[case] in err[0]
    assert not (tmp_path / "o").exists()


PVPYTHON_READ = """
import json, sys
from paraview import simple, servermanager
from vtk.numpy_interface import dataset_adapter as dsa
reader = simple.PVDReader(FileName=sys.argv[1])
reader.UpdatePipelineInformation()
times = list(reader.TimestepValues)
reader.UpdatePipeline(times[-1])
data = dsa.WrapDataObject(servermanager.Fetch(reader))
print("JSON" + json.dumps({"times": times, "points": data.Points.tolist(),
                           "spin": data.PointData["spin"].tolist()}))
"""


def test_paraview_reads_the_vtu_series(run, tmp_path):
    """ParaView's PVD/VTU reader (run by pvpython; skipped where ParaView is not installed)."""
    pvpython = shutil.which("pvpython")
    if pvpython is None:
        pytest.skip("ParaView's pvpython is not installed")
    jex.export(run, "vtu", tmp_path)
    proc = subprocess.run([pvpython, "-c", PVPYTHON_READ, str(tmp_path / "colloids.pvd")], capture_output=True,
                          text=True, timeout=300)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("JSON")), None)
    assert line is not None, proc.stderr[-2000:]
    got = json.loads(line[4:])
    col = jio.read_output(run)["colloids"]
    np.testing.assert_array_equal(np.float32(got["points"])[:, :2], col["R"][-1])
    np.testing.assert_array_equal(np.float32(got["spin"])[:, 2], col["omega"][-1])
    assert len(got["times"]) == 4
