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
         "mass": "kg"}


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


def test_xdmf_is_well_formed_and_references_datasets(finished_run):
    xmf = finished_run / "out.xmf"
    root = ET.parse(xmf).getroot()
    assert root.tag == "Xdmf"
    series = root.find("Domain/Grid")
    assert series.get("GridType") == "Collection" and series.get("CollectionType") == "Temporal"
    grids = series.findall("Grid")
    with h5py.File(finished_run / "out.h5", "r") as f:
        times = f["time"][()]
        assert len(grids) == len(times)
        for k, grid in enumerate(grids):
            assert float(grid.find("Time").get("Value")) == pytest.approx(times[k])
            topo = grid.find("Topology")
            assert topo.get("TopologyType") == "Polyvertex"
            assert int(topo.get("NumberOfElements")) == f["r"].shape[1]
            assert grid.find("Geometry").get("GeometryType") == "XY"
            names = {a.get("Name") for a in grid.findall("Attribute")}
            assert {"velocity", "density", "pressure"} <= names
            for item in grid.iter("DataItem"):
                if item.get("Format") != "HDF":
                    continue
                fname, dset = item.text.strip().split(":")
                assert (xmf.parent / fname).exists()
                shape = tuple(int(s) for s in item.get("Dimensions").split())
                assert f[dset].shape == shape, dset
            for slab in grid.iter("DataItem"):
                if slab.get("ItemType") != "HyperSlab":
                    continue
                sel, data = slab.findall("DataItem")
                rank = len(data.get("Dimensions").split())
                start, stride, count = np.array(sel.text.split(), int).reshape(3, rank)
                assert start[0] == k and count[0] == 1 and np.all(stride == 1)
                assert tuple(count[1:]) == tuple(int(s) for s in slab.get("Dimensions").split())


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

    def boom(group, params):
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
