"""HDF5 output schema, XDMF sidecar, checkpoints, and no complete-looking file after a failure."""

import dataclasses
import json
import tomllib
import xml.etree.ElementTree as ET

import h5py
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import cli
from jaxsph import checkpoint as jck
from jaxsph import io as jio
from jaxsph.config import parse_config
from jaxsph.errors import InputError
from jaxsph.sph.state import make_params, make_particles, make_state

CFG = """
[scene]
name = "taylor_green"
n = 12
[time]
t_end = {t_end}
dt = 1e-3
[output]
snapshot_every = 10
checkpoint_every = 20
"""

UNITS = {"time": "s", "step": "1", "r": "m", "v": "m/s", "rho": "kg/m^3", "p": "Pa", "kind": "1",
         "mass": "kg/m"}  # a 2D scene: mass per unit length

def run_cli(argv):
    return cli.main(argv)


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """One small complete run (25 steps: snapshots at steps 0, 10, 20, 25)."""
    d = tmp_path_factory.mktemp("run")
    (d / "cfg.toml").write_text(CFG.format(t_end=0.025))
    rc = run_cli(["run", str(d / "cfg.toml"), "--out", str(d / "out.h5"), "--quiet"])
    assert rc == 0
    return d


def test_schema_and_units(finished_run):
    path = finished_run / "out.h5"
    assert path.exists() and not (finished_run / "out.h5.partial").exists()
    assert not (finished_run / "out.ckpt.h5").exists()  # removed after success
    with h5py.File(path, "r") as f:
        a = f.attrs
        assert a["format"] == jio.FORMAT and a["format_version"] == jio.FORMAT_VERSION
        assert bool(a["complete"]) and a["status"] == "complete"
        assert a["unit_system"] == "SI"
        T, N, dim = f["r"].shape
        assert (T, dim) == (4, 2) and N == a["n_particles"] == 144
        assert f["v"].shape == (T, N, dim) and f["rho"].shape == f["p"].shape == (T, N)
        assert f["kind"].shape == f["mass"].shape == (N,)
        for name, units in UNITS.items():
            assert f[name].attrs["units"] == units, name
        for name in f["params"]:
            assert "units" in f["params"][name].attrs, name
        assert f["params/nu"].attrs["units"] == "m^2/s"
        np.testing.assert_array_equal(f["step"][()], [0, 10, 20, 25])
        np.testing.assert_allclose(f["time"][()], [0.0, 0.01, 0.02, 0.025], rtol=1e-5, atol=1e-7)
        assert a["dt"] == pytest.approx(1e-3) and a["n_steps"] == 25
        # the stored config is the whole resolved config, in TOML and JSON, and is runnable
        cfg_json = json.loads(a["config_json"])
        assert tomllib.loads(a["config_toml"]) == cfg_json
        assert parse_config(a["config_toml"]).resolved == cfg_json
        assert cfg_json["scene"]["n"] == 12 and "re" in cfg_json["scene"]
        static = json.loads(a["static_json"])
        assert static["n_fluid"] == N and static["dim"] == 2
        # pressure is the Tait pressure of the stored density
        rho0, c0, g = (f["params"][k][()] for k in ("rho0", "c0", "gamma"))
        p_expect = rho0 * c0**2 / g * ((f["rho"][-1] / rho0) ** g - 1) + f["params/p_background"][()]
        np.testing.assert_allclose(f["p"][-1], p_expect, rtol=1e-4, atol=1e-4)


def test_read_output_round_trip(finished_run):
    d = jio.read_output(finished_run / "out.h5")
    assert d["r"].shape == (4, 144, 2) and d["r"].dtype == np.float32
    assert d["config"]["time"]["t_end"] == 0.025
    assert set(d["params"]) >= {"rho0", "c0", "gamma", "nu", "body_force", "h", "p_background"}
    assert np.all(d["kind"] == 0)


def test_xdmf_is_xdmf3_and_references_datasets(finished_run):
    xmf = finished_run / "out.xmf"
    root = ET.parse(xmf).getroot()
    assert root.tag == "Xdmf" and root.get("Version") == "3.0"
    series = root.find("Domain/Grid")
    assert series.get("GridType") == "Collection" and series.get("CollectionType") == "Temporal"
    assert "velocity m/s" in root.find("Domain/Information").get("Value")
    grids = series.findall("Grid")
    with h5py.File(finished_run / "out.h5", "r") as f:
        times = f["time"][()]
        assert len(grids) == len(times) == 4
        for k, grid in enumerate(grids):
            assert float(grid.find("Time").get("Value")) == times[k]
            topo = grid.find("Topology")
            assert topo.get("TopologyType") == "Polyvertex"
            assert int(topo.get("NumberOfElements")) == f["r"].shape[1]
            assert grid.find("Geometry").get("GeometryType") == "XY"
            names = [a.get("Name") for a in grid.findall("Attribute")]
            assert names == ["position", "velocity", "density", "pressure", "kind", "mass"]
            for item in grid.iter("DataItem"):  # whole datasets only: no hyperslabs
                assert item.get("Format") == "HDF"
                fname, dset = item.text.strip().split(":")
                assert (xmf.parent / fname).exists()
                assert f[dset].shape == tuple(int(s) for s in item.get("Dimensions").split()), dset
            geometry = grid.find("Geometry/DataItem").text.split(":")[1]
            np.testing.assert_array_equal(f[geometry][()], f["r"][k])


def _meshio_series(path):
    """meshio's reading of an XDMF time series: (points, cells, [(t, point_data)])."""
    meshio = pytest.importorskip("meshio")
    with meshio.xdmf.TimeSeriesReader(path) as reader:
        points, cells = reader.read_points_cells()
        steps = [reader.read_data(k)[:2] for k in range(reader.num_steps)]
    return points, cells, steps


def test_meshio_reads_the_particle_series_exactly(finished_run):
    d = jio.read_output(finished_run / "out.h5")
    points, cells, steps = _meshio_series(finished_run / "out.xmf")
    np.testing.assert_array_equal(points, d["r"][0])  # meshio's geometry: the first snapshot's
    assert cells[0].type == "vertex" and len(cells[0]) == d["r"].shape[1]
    assert len(steps) == 4
    for k, (t, pdata) in enumerate(steps):
        assert t == d["time"][k]
        for name, ref in (("position", d["r"][k]), ("velocity", d["v"][k]), ("density", d["rho"][k]),
                          ("pressure", d["p"][k]), ("kind", d["kind"]), ("mass", d["mass"])):
            np.testing.assert_array_equal(pdata[name], ref, err_msg=name)
            assert pdata[name].dtype == ref.dtype, name
    assert not np.array_equal(steps[0][1]["position"], steps[-1][1]["position"])  # the particles moved


def test_colloid_grid_in_scene_units(colloid_run):
    """The colloid sidecar (meshio) holds each colloid's state; a nondimensional scene says so."""
    d = jio.read_output(colloid_run)
    col = d["colloids"]
    points, cells, steps = _meshio_series(colloid_run.with_name("sed.colloids.xmf"))
    assert cells[0].type == "vertex" and len(cells[0]) == 1
    assert len(steps) == 4
    for k, (t, pdata) in enumerate(steps):
        assert t == d["time"][k]
        np.testing.assert_array_equal(pdata["position"], col["R"][k])
        theta, omega = col["orient"][k], col["omega"][k]  # 2D: angle and z spin
        np.testing.assert_allclose(pdata["orientation"], np.stack([np.cos(theta), np.sin(theta), 0 * theta], -1),
                                   rtol=0, atol=1e-7)
        np.testing.assert_array_equal(pdata["spin"], np.stack([0 * omega, 0 * omega, omega], -1))
        np.testing.assert_array_equal(pdata["velocity"][:, :2], col["V"][k])
        np.testing.assert_array_equal(pdata["force"][:, :2], col["force"][k])
        assert np.all(pdata["velocity"][:, 2] == 0) and np.all(pdata["force"][:, 2] == 0)
        np.testing.assert_array_equal(pdata["torque"][:, 2], col["torque"][k])
        np.testing.assert_array_equal(pdata["radius"], [1.0])  # the scene's radius is its length unit
    assert col["V"][-1, 0, 1] < 0  # it sinks: the series is not constant
    with h5py.File(colloid_run) as f:
        assert f.attrs["unit_system"] == "scene"
        expect = {"time": "T", "r": "L", "v": "L/T", "rho": "M/L^3", "p": "M/(L T^2)", "mass": "M/L",
                  "colloids/R": "L", "colloids/omega": "rad/T", "colloids/force": "M/T^2",
                  "colloids/torque": "M L/T^2", "params/nu": "L^2/T", "setup/bodies/inertia": "M L",
                  "setup/external/b0": "B", "xdmf/colloids/3/spin": "rad/T"}
        for name, units in expect.items():
            assert f[name].attrs["units"] == units, name
        for group in ("setup/bodies", "setup/external", "params", "colloids"):
            for name, ds in f[group].items():
                assert ds.attrs["units"] and ds.attrs["description"], f"{group}/{name}"
    info = ET.parse(colloid_run.with_name("sed.colloids.xmf")).getroot().find("Domain/Information")
    assert info.get("Value").startswith("nondimensional scene units") and "spin rad/T" in info.get("Value")


def test_orientation_and_moment_vectors_3d():
    """Body x axis and lab-frame moment from quaternions, against rotations done by hand."""
    c = np.sqrt(0.5)
    orient = np.array([[[1, 0, 0, 0], [c, 0, 0, c], [c, c, 0, 0]]], float)  # none, 90 deg about z, about x
    col = {"R": np.zeros((1, 3, 3)), "V": np.zeros((1, 3, 3)), "orient": orient,
           "omega": np.array([[[0, 0, 1.0], [1, 2, 3], [0, 0, 0]]]), "force": np.zeros((1, 3, 3)),
           "torque": np.zeros((1, 3, 3))}
    vec = jio.colloid_vectors(col, moment_body=np.array([[0, 0, 2.0]] * 3))
    np.testing.assert_allclose(vec["orientation"][0], [[1, 0, 0], [0, 1, 0], [1, 0, 0]], atol=1e-15)
    np.testing.assert_allclose(vec["moment"][0], [[0, 0, 2], [0, 0, 2], [0, -2, 0]], atol=1e-15)
    np.testing.assert_array_equal(vec["spin"], col["omega"])
    assert "moment" not in jio.colloid_vectors(col, moment_body=np.zeros((3, 3)))


def test_rotation_matches_the_rigid_body_code():
    from jaxsph.colloids import rigid

    q = np.random.default_rng(1).normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    np.testing.assert_allclose(jio.rotation(q, 3), np.asarray(rigid.rotation(q.astype(np.float32), 3)), atol=1e-6)
    theta = np.linspace(-3, 3, 5)
    np.testing.assert_allclose(jio.rotation(theta, 2), np.asarray(rigid.rotation(theta.astype(np.float32), 2)),
                               atol=1e-6)


def test_write_xdmf_gives_an_older_file_its_views(colloid_run, tmp_path):
    """An output written before the /xdmf group existed gets it when its sidecars are rewritten."""
    import shutil

    old = tmp_path / "old.h5"
    shutil.copy(colloid_run, old)
    with h5py.File(old, "r+") as f:
        del f["xdmf"]
    written = jio.write_xdmf(old)
    assert written == [tmp_path / "old.xmf", tmp_path / "old.colloids.xmf"]
    _, _, steps = _meshio_series(tmp_path / "old.xmf")
    np.testing.assert_array_equal(steps[-1][1]["velocity"], jio.read_output(old)["v"][-1])


PVPYTHON_READ = """
import json, sys
from paraview import simple, servermanager
from vtk.numpy_interface import dataset_adapter as dsa
out = {}
for path in sys.argv[1:]:
    reader = simple.Xdmf3ReaderS(FileName=[path])
    reader.UpdatePipelineInformation()
    times = list(reader.TimestepValues)
    reader.UpdatePipeline(times[-1])
    data = dsa.WrapDataObject(servermanager.Fetch(reader))
    out[path] = {"times": times, "points": data.Points.tolist(),
                 "arrays": {k: data.PointData[k].tolist() for k in data.PointData.keys()}}
print("JSON" + json.dumps(out))
"""


def test_paraview_xdmf3_reader_reads_the_sidecars(colloid_run):
    """ParaView's Xdmf3 reader (run by pvpython; skipped where ParaView is not installed)."""
    import shutil
    import subprocess

    pvpython = shutil.which("pvpython")
    if pvpython is None:
        pytest.skip("ParaView's pvpython is not installed")
    paths = [str(colloid_run.with_suffix(".xmf").resolve()), str(colloid_run.with_name("sed.colloids.xmf").resolve())]
    proc = subprocess.run([pvpython, "-c", PVPYTHON_READ, *paths], capture_output=True, text=True, timeout=300)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("JSON")), None)
    assert line is not None, proc.stderr[-2000:]
    got = json.loads(line[4:])
    d = jio.read_output(colloid_run)
    particles, colloids = got[paths[0]], got[paths[1]]
    np.testing.assert_array_equal(np.float32(particles["times"]), np.float32(d["time"]))
    np.testing.assert_array_equal(np.float32(particles["points"])[:, :2], d["r"][-1])
    np.testing.assert_array_equal(np.float32(particles["arrays"]["velocity"]), d["v"][-1])
    np.testing.assert_array_equal(np.float32(particles["arrays"]["pressure"]), d["p"][-1])
    np.testing.assert_array_equal(np.float32(colloids["points"])[:, :2], d["colloids"]["R"][-1])
    np.testing.assert_array_equal(np.float32(colloids["arrays"]["spin"])[:, 2], d["colloids"]["omega"][-1])
    assert set(colloids["arrays"]) >= {"velocity", "orientation", "spin", "force", "torque", "radius"}


def test_refuses_to_overwrite_complete_output(finished_run, capsys):
    before = (finished_run / "out.h5").stat().st_mtime_ns
    rc = run_cli(["run", str(finished_run / "cfg.toml"), "--out", str(finished_run / "out.h5"),
                  "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--overwrite" in err[0]
    assert (finished_run / "out.h5").stat().st_mtime_ns == before


# ---------------------------------------------------------------- writer-level tests (no run)


def _toy(n=5, dim=2, t=0.0, step=0, seed=0):
    rng = np.random.default_rng(seed)
    parts = make_particles(rng.random((n, dim)), rng.random((n, dim)), 1 + 0.01 * rng.random(n),
                           np.full(n, 0.1), np.zeros(n, int))
    state = make_state(parts, t=t)._replace(step=jnp.asarray(step, jnp.int32))
    params = make_params(rho0=1.0, c0=10.0, nu=0.01, h=0.1, body_force=[0.0, 0.0])
    return state, params


@dataclasses.dataclass(frozen=True)
class _St:
    n_fluid: int = 5
    n_wall: int = 0
    n_colloid: int = 0
    dim: int = 2


def _toy_config():
    def builder(*, n: int = 5):
        raise AssertionError

    return parse_config("[scene]\nname = 'toy'\n[time]\nt_end = 1.0\n", registry={"toy": builder})


def test_writer_truncates_on_reopen_and_checks_run_id(tmp_path):
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class St:
        n_fluid: int = 5
        n_wall: int = 0
        n_colloid: int = 0
        dim: int = 2

    paths = jio.OutputPaths.for_output(tmp_path / "o.h5")
    state, params = _toy()
    w = jio.OutputWriter.create(paths, config=_toy_config(), static=St(), params=params, state=state,
                                dt=0.1, n_steps=10, n_snapshots=6, run_id="abc")
    for k in range(4):
        s, _ = _toy(t=0.1 * k, step=k, seed=k)
        assert w.append(s, s.particles.rho) == k + 1
    assert not paths.final.exists() and not jio.is_complete(paths.partial)
    d = jio.read_output(paths.partial, allow_incomplete=True)  # the 4 written of 6 planned rows
    np.testing.assert_array_equal(d["step"], [0, 1, 2, 3])
    w2 = jio.OutputWriter.reopen(paths, run_id="abc", n_snapshots=2)
    assert w2.n_snapshots() == 2
    with pytest.raises(InputError, match="another run"):
        jio.OutputWriter.reopen(paths, run_id="xyz", n_snapshots=2)
    with pytest.raises(InputError, match="holds 2 snapshots"):
        jio.OutputWriter.reopen(paths, run_id="abc", n_snapshots=3)
    w2.finalize()
    assert jio.is_complete(paths.final) and not paths.partial.exists() and paths.xdmf.exists()
    d = jio.read_output(paths.final)
    np.testing.assert_array_equal(d["step"], [0, 1])


def test_read_output_refuses_incomplete(tmp_path):
    p = tmp_path / "x.h5.partial"
    with h5py.File(p, "w") as f:
        f.attrs["format"] = jio.FORMAT
        f.attrs["complete"] = False
        f.attrs["status"] = "running"
    with pytest.raises(InputError, match="incomplete"):
        jio.read_output(p)


def test_checkpoint_round_trip_and_atomic_replace(tmp_path, monkeypatch):
    import dataclasses

    @dataclasses.dataclass(frozen=True)
    class St:
        dim: int = 2

    cfg = _toy_config()
    path = tmp_path / "o.ckpt.h5"
    s1, params = _toy(t=0.5, step=7, seed=1)
    jck.write_checkpoint(path, state=s1, params=params, static=St(), config=cfg, dt=0.1, n_steps=10,
                         n_snapshots=3, run_id="r1")
    ck = jck.read_checkpoint(path)
    assert (ck.step, ck.n_snapshots, ck.n_steps, ck.run_id) == (7, 3, 10, "r1")
    restored = ck.restore_state(s1)
    for a, b in zip(restored.particles, s1.particles):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        assert a.dtype == b.dtype
    assert float(restored.t) == 0.5 and int(restored.step) == 7

    # a write that dies half-way leaves the previous checkpoint intact and readable
    s2, _ = _toy(t=0.9, step=9, seed=2)

    def boom(*args):
        raise KeyboardInterrupt("killed mid-write")

    monkeypatch.setattr(jck, "_write_params", boom)
    with pytest.raises(KeyboardInterrupt):
        jck.write_checkpoint(path, state=s2, params=params, static=St(), config=cfg, dt=0.1,
                             n_steps=10, n_snapshots=4, run_id="r1")
    assert jck.read_checkpoint(path).step == 7

    # a leaf with the wrong dtype/shape is refused, naming the leaf
    bad_template = s1._replace(particles=s1.particles._replace(r=jnp.zeros((6, 2))))
    with pytest.raises(InputError, match="particles.r"):
        ck.restore_state(bad_template)


def test_unreadable_checkpoint_is_input_error(tmp_path):
    p = tmp_path / "bad.ckpt.h5"
    p.write_bytes(b"not hdf5 at all")
    with pytest.raises(InputError, match="unreadable"):
        jck.read_checkpoint(p)


def test_vtk_xdmf_reader_reads_the_sidecar(finished_run):
    """ParaView's "XDMF Reader" is VTK's vtkXdmfReader: check it sees what the file holds.

    Skipped unless the ``vtk`` package is importable (it is not a jaxsph dependency).
    """
    xdmf2 = pytest.importorskip("vtkmodules.vtkIOXdmf2")
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as sddp

    reader = xdmf2.vtkXdmfReader()
    reader.SetFileName(str(finished_run / "out.xmf"))
    reader.UpdateInformation()
    times = reader.GetOutputInformation(0).Get(sddp.TIME_STEPS())
    d = jio.read_output(finished_run / "out.h5")
    np.testing.assert_allclose(times, d["time"])
    for k in (0, len(times) - 1):
        reader.UpdateTimeStep(times[k])
        grid = reader.GetOutputDataObject(0)
        assert grid.GetNumberOfPoints() == d["r"].shape[1]
        np.testing.assert_allclose(vtk_to_numpy(grid.GetPoints().GetData())[:, :2], d["r"][k])
        pd = grid.GetPointData()
        np.testing.assert_allclose(vtk_to_numpy(pd.GetArray("velocity"))[:, :2], d["v"][k])
        np.testing.assert_allclose(vtk_to_numpy(pd.GetArray("density")), d["rho"][k])
        np.testing.assert_allclose(vtk_to_numpy(pd.GetArray("pressure")), d["p"][k])


WRITE_FOREVER = """
import sys
import numpy as np
from jaxsph import io as jio
from tests.cli.test_io import _toy, _toy_config, _St
paths = jio.OutputPaths.for_output(sys.argv[1])
state, params = _toy(n=20000)
w = jio.OutputWriter.create(paths, config=_toy_config(), static=_St(), params=params, state=state,
                            dt=0.1, n_steps=100000, n_snapshots=100000, run_id="x")
print("ready", flush=True)
k = 0
while True:
    s, _ = _toy(n=20000, t=0.1 * k, step=k, seed=k % 7)
    w.append(s, s.particles.rho)
    k += 1
"""


def test_partial_file_survives_sigkill_during_writes(tmp_path):
    """SIGKILL a process that does nothing but write snapshots: the file must stay readable."""
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    for trial in range(3):
        out = tmp_path / f"w{trial}.h5"
        proc = subprocess.Popen([sys.executable, "-c", WRITE_FOREVER, str(out)], cwd=root,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        assert proc.stdout.readline().strip() == "ready", proc.stderr.read()
        time.sleep(0.3 + 0.17 * trial)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        d = jio.read_output(out.with_name(out.name + ".partial"), allow_incomplete=True)
        k = len(d["step"])
        assert k > 0
        np.testing.assert_array_equal(d["step"], np.arange(k))
        ref, _ = _toy(n=20000, t=0.1 * (k - 1), step=k - 1, seed=(k - 1) % 7)
        np.testing.assert_array_equal(d["r"][-1], np.asarray(ref.particles.r))


# ---------------------------------------------------------------- the unit attribute in the other outputs


def test_sweep_output_has_units_on_every_dataset(tmp_path):
    import types

    from jaxsph import sweep

    metrics = {k: np.full((2, 3), 0.5) for k in ("phi_R", "phi_R_signed", "polar", "flock_order", "speed")}
    cfg = types.SimpleNamespace(kind="rollers", n=8)
    h5p, _ = sweep.write_outputs(tmp_path, cfg, [10.0, 20.0], [25.0, 50.0, 75.0], metrics)
    with h5py.File(h5p) as f:
        units = {name: f[name].attrs["units"] for name in f}
        assert not any("unit" in ds.attrs for ds in f.values())  # one name: units
    assert units == {"f": "Hz", "H0": "Oe", "speed": "m/s", "phi_R": "1", "phi_R_signed": "1", "polar": "1",
                     "flock_order": "1"}


def test_calibration_result_has_units_on_curves_and_plot(tmp_path, monkeypatch):
    from jaxsph.calibration import FitResult, output

    res = FitResult(names=["alpha_s", "alpha_r"], values=np.array([0.3, 5e-15]), stderr=np.array([0.01, 1e-16]),
                    cov=np.diag([1e-4, 1e-32]), init=np.array([0.2, 4e-15]), loss_history=np.array([2.0, 1.0]),
                    chi2_red=1.0, n_data=4, sigma_given=True, method="lbfgs", converged=True, wall_s=1.0,
                    units=["-", "N m s"])
    curves = {"x": np.array([1e-4, 2e-4, 1e-4, 2e-4]), "data": np.ones(4), "sigma": np.full(4, 0.1),
              "model_init": np.zeros(4), "model_fit": np.ones(4), "x_units": "m", "y_units": "m/s",
              "segments": [("v_theta", np.array([0, 1])), ("v_r", np.array([2, 3]))],
              "xlabel": "r [mm]", "ylabel": "velocity [mm/s]", "x_scale": 1e3, "y_scale": 1e3}
    figures = []
    real_close = output.plotting.close
    monkeypatch.setattr(output.plotting, "close", lambda fig: (figures.append(
        (fig.axes[0].get_xlabel(), fig.axes[1].get_ylabel(), fig.axes[1].texts[0].get_text())), real_close(fig)))
    h5p, _ = output.save_result(tmp_path, res, curves, campaign="t")
    with h5py.File(h5p) as f:
        assert list(f["values"].attrs["units"]) == ["-", "N m s"] == list(f["stderr"].attrs["units"])
        assert f["loss_history"].attrs["units"] == "1"
        assert f["curves/x"].attrs["units"] == "m"
        for k in ("data", "sigma", "model_init", "model_fit"):
            assert f["curves"][k].attrs["units"] == "m/s", k
        assert [s.decode() for s in f["curves/segment"][()]] == ["v_theta", "v_theta", "v_r", "v_r"]
    xlabel, loss_label, box = figures[0]
    assert xlabel == "r [mm]" and loss_label.startswith("loss")
    assert box.splitlines() == ["alpha_s = 0.3 ± 0.01", "alpha_r = 5e-15 ± 1e-16 [N m s]"]
