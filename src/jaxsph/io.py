"""HDF5 output with an XDMF sidecar for ParaView.

Output file ``FILE.h5`` (format ``jaxsph.output``, version 1)
--------------------------------------------------------------
Time-major datasets, one row per snapshot (T snapshots, N particles, ``dim`` = 2 or 3)::

    /time   (T,)         float64  simulated time of each snapshot          units "s"
    /step   (T,)         int64    step counter of each snapshot            units "1"
    /r      (T, N, dim)  float    positions                                units "m"
    /v      (T, N, dim)  float    velocities                               units "m/s"
    /rho    (T, N)       float    densities                                units "kg/m^3"
    /p      (T, N)       float    pressures (Tait equation of state)       units "Pa"
    /kind   (N,)         int32    0 fluid, 1 wall, 2 colloid (stored once) units "1"
    /mass   (N,)         float    particle masses (stored once)            units "kg"
    /params/<name>       float    the physical parameters (``Params``), each with units

Scenes with rigid colloids (``rigid.ColloidScene``; ``n_colloid > 0`` rows of kind 2 are the
colloids' member particles) also write one row per snapshot of each colloid's rigid state
(nc colloids; 2D: orient is the angle, omega and torque the z component)::

    /colloids/R        (T, nc, dim)       centres                         units "m"
    /colloids/V        (T, nc, dim)       centre velocities               units "m/s"
    /colloids/orient   (T, nc) | (T, nc, 4)  angle | quaternion (w,x,y,z)  units "rad" | "1"
    /colloids/omega    (T, nc) | (T, nc, 3)  angular velocities           units "rad/s"
    /colloids/force    /f_hydro           total / hydrodynamic force      units "N" (2D: N/m)
    /colloids/torque   /t_hydro           total / hydrodynamic torque     units "N m" (2D: N)
    /setup/bodies/<leaf>, /setup/external/<leaf>   the rigid bodies (members, masses, moments,
                       free flags) and the external drive (field, trap, wall), stored once

A partial file (see below) has its datasets at the planned size T from the start; rows not
written yet have ``step = -1`` (``read_output`` returns the written rows only).

Every dataset carries a ``units`` attribute (SI; a nondimensional scene is written in its own
consistent units, which the scene's documentation states) and a ``description``.
Floats are stored in the precision the run used (float32 by default).

Root attributes: ``format = "jaxsph.output"``, ``format_version = 1``, ``jaxsph_version``,
``created`` (UTC, ISO 8601), ``run_id`` (shared with the run's checkpoints), ``config_toml``
and ``config_json`` (the whole resolved run configuration, every default filled in; the TOML
text is a valid config for ``jaxsph run``), ``static_json`` (the ``Static`` settings), ``dt``
[s], ``n_steps`` (steps planned to ``t_end``), ``dim``, ``n_particles``, ``n_fluid``,
``n_wall``, ``n_colloid``, ``scene``, ``status`` ("running", "complete", "unstable: ...",
"interrupted") and ``complete`` (bool).

Completeness: a run writes ``FILE.h5.partial`` and, only after the last snapshot, sets
``complete = True`` and ``status = "complete"``, closes, fsyncs and renames it to
``FILE.h5``. So a file named ``FILE.h5`` is always complete; a ``.partial`` file is not (its
``complete`` attribute stays False unless the process died between that flag and the
rename, which ``jaxsph run --resume`` then finishes). Readers should still check
``complete`` (``read_output`` refuses an incomplete file unless asked).

XDMF sidecar ``FILE.xmf`` (written after the rename): XDMF 2 with a temporal collection of
one Polyvertex grid per snapshot; Geometry ``XY``/``XYZ`` and attributes ``velocity``
(Vector), ``density``, ``pressure`` (Scalars) reference hyperslabs of the time-major datasets
above, ``kind`` and ``mass`` the whole per-particle datasets. Open ``FILE.xmf`` in ParaView
(Xdmf reader); the sidecar holds no data, only references into ``FILE.h5`` by relative name.

Checkpoints: ``jaxsph.checkpoint``.
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import os
import uuid
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import jax
import numpy as np

from jaxsph.errors import InputError

FORMAT = "jaxsph.output"
FORMAT_VERSION = 1

KIND_LEGEND = "0 = fluid, 1 = wall, 2 = colloid"

# name -> (units, description) for the snapshot datasets
SNAPSHOT_FIELDS = {
    "r": ("m", "particle positions"),
    "v": ("m/s", "particle velocities (wall particles: prescribed wall velocity)"),
    "rho": ("kg/m^3", "particle densities (wall particles: extrapolated from the fluid)"),
    "p": ("Pa", "pressures from the Tait equation of state"),
}
PARAM_UNITS = {
    "rho0": ("kg/m^3", "reference density"),
    "c0": ("m/s", "artificial sound speed"),
    "gamma": ("1", "Tait exponent"),
    "nu": ("m^2/s", "kinematic viscosity"),
    "body_force": ("m/s^2", "body acceleration"),
    "h": ("m", "smoothing length"),
    "p_background": ("Pa", "background pressure"),
}


COLLOID_FIELDS = {  # name -> (3D units, description); 2D units in _colloid_units
    "R": ("m", "colloid centres"),
    "V": ("m/s", "colloid centre velocities"),
    "orient": ("1", "orientation: 2D angle [rad], 3D unit quaternion (w, x, y, z)"),
    "omega": ("rad/s", "angular velocities (2D: z component)"),
    "force": ("N", "total force on each colloid (2D: per unit length)"),
    "torque": ("N m", "total torque on each colloid (2D: per unit length)"),
    "f_hydro": ("N", "hydrodynamic force on each colloid (2D: per unit length)"),
    "t_hydro": ("N m", "hydrodynamic torque on each colloid (2D: per unit length)"),
}
_COLLOID_UNITS_2D = {"orient": "rad", "force": "N/m", "torque": "N", "f_hydro": "N/m", "t_hydro": "N"}


def _colloid_units(name: str, units: str, dim: int) -> str:
    return _COLLOID_UNITS_2D.get(name, units) if dim == 2 else units


def fluid_state(state):
    """The ``SimState`` of a run's state (a ``rigid.CoupledState`` holds it as ``.sim``)."""
    return getattr(state, "sim", state)


def colloid_state(state):
    """The ``rigid.Colloids`` of a coupled state, or None for a fluid-only state."""
    return getattr(state, "colloids", None)


# --------------------------------------------------------------------------- paths


@dataclasses.dataclass(frozen=True)
class OutputPaths:
    """The files that belong to one output ``FILE.h5``."""

    final: Path

    @classmethod
    def for_output(cls, path) -> "OutputPaths":
        return cls(final=Path(path))

    @property
    def stem(self) -> Path:
        return self.final.with_suffix("") if self.final.suffix == ".h5" else self.final

    @property
    def partial(self) -> Path:
        return self.final.with_name(self.final.name + ".partial")

    @property
    def checkpoint(self) -> Path:
        return self.stem.with_name(self.stem.name + ".ckpt.h5")

    @property
    def xdmf(self) -> Path:
        return self.stem.with_name(self.stem.name + ".xmf")


def new_run_id() -> str:
    return uuid.uuid4().hex


# --------------------------------------------------------------------------- helpers


def _np(x) -> np.ndarray:
    return np.asarray(jax.device_get(x))


def static_to_json(static) -> str:
    """The ``Static`` settings as JSON text (tuples become arrays)."""
    return json.dumps(dataclasses.asdict(static), sort_keys=True, default=repr)


def _leaves_with_names(tree) -> list[tuple[str, object]]:
    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [(jax.tree_util.keystr(path).lstrip(".") or "value", leaf) for path, leaf in flat]


def _set_units(ds, units: str, description: str) -> None:
    ds.attrs["units"] = units
    ds.attrs["description"] = description


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def _write_params(group, params) -> None:
    for name, leaf in _leaves_with_names(params):
        ds = group.create_dataset(name, data=_np(leaf))
        _set_units(ds, *PARAM_UNITS.get(name, ("", name)))


def _utc_now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


# --------------------------------------------------------------------------- output file


def n_snapshots_planned(n_steps: int, snapshot_every: int) -> int:
    """Snapshots of a run: step 0, every ``snapshot_every`` steps, and the last step."""
    return 1 + -(-int(n_steps) // int(snapshot_every))


def _valid_rows(f) -> int:
    """Rows of the snapshot datasets that hold a written snapshot (``step >= 0``)."""
    step = f["step"][()]
    bad = np.flatnonzero(step < 0)
    return int(bad[0]) if bad.size else int(step.shape[0])


class OutputWriter:
    """Writes snapshots into ``FILE.h5.partial``; ``finalize`` makes it ``FILE.h5``.

    Crash safety: the snapshot datasets are created at their final size, with their storage
    allocated at once (``H5D_ALLOC_TIME_EARLY``, no fill: sparse on disk), so writing a
    snapshot only writes raw data into place and never changes the file's structure; a row
    counts as written once its ``step`` entry (initialised to -1, written last) is set. A
    process killed while writing a snapshot therefore leaves a readable file whose earlier
    snapshots are intact. The file is opened only while a snapshot is written, and without
    HDF5 file locking, so someone looking at the partial file (h5py, h5dump) cannot make the
    run fail at its next write.
    """

    def __init__(self, paths: OutputPaths, *, run_id: str, next_row: int):
        self.paths = paths
        self.run_id = run_id
        self.next_row = next_row

    @classmethod
    def create(cls, paths: OutputPaths, *, config, static, params, state, dt: float,
               n_steps: int, n_snapshots: int, run_id: str,
               jaxsph_version: str = "", setup=None) -> "OutputWriter":
        """Create a new partial output with room for ``n_snapshots`` (replacing any old one).

        setup: optional {group: pytree} stored once under /setup/<group>/<leaf> (a colloid
        scene's bodies and external drive)."""
        P = fluid_state(state).particles
        col = colloid_state(state)
        n, dim = P.r.shape
        fdtype = _np(P.r).dtype
        T = int(n_snapshots)
        tmp = paths.partial
        if tmp.exists():
            tmp.unlink()
        dcpl = h5py.h5p.create(h5py.h5p.DATASET_CREATE)
        dcpl.set_alloc_time(h5py.h5d.ALLOC_TIME_EARLY)
        dcpl.set_fill_time(h5py.h5d.FILL_TIME_NEVER)
        with h5py.File(tmp, "w", locking=False) as f:
            a = f.attrs
            a["format"] = FORMAT
            a["format_version"] = FORMAT_VERSION
            a["jaxsph_version"] = jaxsph_version
            a["created"] = _utc_now()
            a["run_id"] = run_id
            a["config_toml"] = config.to_toml()
            a["config_json"] = config.to_json()
            a["static_json"] = static_to_json(static)
            a["scene"] = config.scene_name
            a["dt"] = float(dt)
            a["n_steps"] = int(n_steps)
            a["dim"] = int(dim)
            a["n_particles"] = int(n)
            a["n_fluid"] = int(static.n_fluid)
            a["n_wall"] = int(static.n_wall)
            a["n_colloid"] = int(static.n_colloid)
            a["status"] = "running"
            a["complete"] = False
            _set_units(f.create_dataset("time", data=np.full(T, np.nan), maxshape=(None,)),
                       "s", "simulated time of each snapshot")
            _set_units(f.create_dataset("step", data=np.full(T, -1, np.int64), maxshape=(None,)),
                       "1", "step counter of each snapshot (-1: not written yet)")
            for name, (units, desc) in SNAPSHOT_FIELDS.items():
                shape = (n, dim) if name in ("r", "v") else (n,)
                ds = f.create_dataset(name, shape=(T, *shape), maxshape=(None, *shape),
                                      dtype=fdtype, chunks=(1, *shape), dcpl=dcpl)
                _set_units(ds, units, desc)
            kind = f.create_dataset("kind", data=_np(P.kind).astype(np.int32))
            _set_units(kind, "1", "particle kind: " + KIND_LEGEND)
            kind.attrs["legend"] = KIND_LEGEND
            _set_units(f.create_dataset("mass", data=_np(P.mass)), "kg", "particle masses")
            _write_params(f.create_group("params"), params)
            if col is not None:
                g = f.create_group("colloids")
                for name, (units, desc) in COLLOID_FIELDS.items():
                    shape = _np(getattr(col, name)).shape
                    ds = g.create_dataset(name, shape=(T, *shape), maxshape=(None, *shape), dtype=fdtype,
                                          chunks=(1, *shape), dcpl=dcpl)
                    _set_units(ds, _colloid_units(name, units, dim), desc)
            for group, tree in (setup or {}).items():
                sg = f.require_group("setup").create_group(group)
                for name, leaf in _leaves_with_names(tree):
                    sg.create_dataset(name, data=_np(leaf))
        return cls(paths, run_id=run_id, next_row=0)

    @classmethod
    def reopen(cls, paths: OutputPaths, *, run_id: str, n_snapshots: int) -> "OutputWriter":
        """Reopen a partial output for a resumed run; rows from ``n_snapshots`` on are redone."""
        path = paths.partial
        try:
            f = h5py.File(path, "r+", locking=False)
        except FileNotFoundError:
            raise InputError(f"cannot resume: the partial output {path} is missing") from None
        except OSError as exc:
            raise InputError(f"cannot resume: the partial output {path} is unreadable "
                             f"({' '.join(str(exc).split())})") from None
        with f:
            if f.attrs.get("run_id") != run_id:
                raise InputError(f"cannot resume: {path} belongs to another run than the checkpoint "
                                 f"(run_id {f.attrs.get('run_id')!r} != {run_id!r})")
            have = _valid_rows(f)
            if have < n_snapshots:
                raise InputError(f"cannot resume: {path} holds {have} snapshots but the checkpoint "
                                 f"expects {n_snapshots}")
            T = f["step"].shape[0]
            f["step"][n_snapshots:] = np.full(T - n_snapshots, -1, np.int64)
            f["time"][n_snapshots:] = np.full(T - n_snapshots, np.nan)
            f.attrs["status"] = "running"
            f.attrs["complete"] = False
        return cls(paths, run_id=run_id, next_row=n_snapshots)

    def n_snapshots(self) -> int:
        """Snapshots written so far (as the file says)."""
        with h5py.File(self.paths.partial, "r", locking=False) as f:
            return _valid_rows(f)

    def append(self, state, p) -> int:
        """Write the next snapshot (state and its pressures); returns the snapshot count."""
        sim, col = fluid_state(state), colloid_state(state)
        P = sim.particles
        rows = {"r": _np(P.r), "v": _np(P.v), "rho": _np(P.rho), "p": _np(p)}
        if col is not None:
            rows.update({f"colloids/{name}": _np(getattr(col, name)) for name in COLLOID_FIELDS})
        k = self.next_row
        with h5py.File(self.paths.partial, "r+", locking=False) as f:
            if k >= f["step"].shape[0]:  # more snapshots than planned: grow (not expected)
                for name in _time_major(f):
                    f[name].resize(k + 1, axis=0)
            for name, row in rows.items():
                f[name][k] = row
            f["time"][k] = float(_np(sim.t))
            f["step"][k] = int(_np(sim.step))  # last: marks the row as written
        self.next_row = k + 1
        return self.next_row

    def record_forced_dt(self, step: int) -> None:
        """Mark the output: the in-run time-step checks were switched off from ``step`` on."""
        with h5py.File(self.paths.partial, "r+", locking=False) as f:
            f.attrs["limits_unchecked_from_step"] = int(min(step, f.attrs.get("limits_unchecked_from_step", step)))

    def set_status(self, status: str) -> None:
        """Record why a run stopped (the file stays incomplete)."""
        try:
            with h5py.File(self.paths.partial, "r+", locking=False) as f:
                f.attrs["status"] = status
                f.attrs["complete"] = False
        except OSError:  # never let bookkeeping hide the original error
            pass

    def finalize(self) -> Path:
        """Mark complete, rename ``FILE.h5.partial`` -> ``FILE.h5``, write ``FILE.xmf``."""
        return finalize_partial(self.paths)


def finalize_partial(paths: OutputPaths) -> Path:
    with h5py.File(paths.partial, "r+", locking=False) as f:
        k = _valid_rows(f)
        if k != f["step"].shape[0]:  # fewer snapshots than planned: drop the unused rows
            for name in _time_major(f):
                f[name].resize(k, axis=0)
        f.attrs["status"] = "complete"
        f.attrs["complete"] = True
        f.attrs["finished"] = _utc_now()
    _fsync(paths.partial)
    if paths.xdmf.exists():  # a sidecar of an older output would point at the new file
        paths.xdmf.unlink()
    os.replace(paths.partial, paths.final)
    _fsync_dir(paths.final.parent)
    write_xdmf(paths.final, paths.xdmf)
    return paths.final


def _time_major(f) -> list:
    """Names of the file's time-major datasets (one row per snapshot)."""
    names = ["time", "step", *SNAPSHOT_FIELDS]
    if "colloids" in f:
        names += [f"colloids/{name}" for name in f["colloids"]]
    return names


def is_complete(path) -> bool:
    """True if ``path`` is a jaxsph output file marked complete."""
    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("format") == FORMAT and bool(f.attrs.get("complete", False))
    except (OSError, FileNotFoundError):
        return False


def read_output(path, *, allow_incomplete: bool = False) -> dict:
    """Load an output file into numpy arrays.

    Returns a dict with ``time``, ``step``, ``r``, ``v``, ``rho``, ``p``, ``kind``, ``mass``,
    ``params`` (dict), ``config`` (the resolved config dict), ``static`` (dict) and ``attrs``;
    for a colloid scene also ``colloids`` (dict of the ``COLLOID_FIELDS`` time series).
    Raises ``InputError`` for a file that is not a jaxsph output or is incomplete (unless
    ``allow_incomplete``).
    """
    try:
        f = h5py.File(path, "r")
    except (OSError, FileNotFoundError) as exc:
        raise InputError(f"cannot open {path}: {' '.join(str(exc).split())}") from None
    with f:
        if f.attrs.get("format") != FORMAT:
            raise InputError(f"{path} is not a jaxsph output file (format {f.attrs.get('format')!r})")
        if not allow_incomplete and not bool(f.attrs.get("complete", False)):
            raise InputError(f"{path} is incomplete (status {f.attrs.get('status')!r}); "
                             "pass allow_incomplete=True to read it anyway")
        k = _valid_rows(f)  # all rows in a complete file; the written ones in a partial file
        out = {name: f[name][:k] for name in ("time", "step", *SNAPSHOT_FIELDS)}
        out.update({name: f[name][()] for name in ("kind", "mass")})
        out["params"] = {k: f["params"][k][()] for k in f["params"]}
        if "colloids" in f:
            out["colloids"] = {name: f["colloids"][name][:k] for name in f["colloids"]}
        out["config"] = json.loads(f.attrs["config_json"])
        out["static"] = json.loads(f.attrs["static_json"])
        out["attrs"] = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in f.attrs.items()}
    return out


# --------------------------------------------------------------------------- XDMF


def _number_type(dtype: np.dtype) -> tuple[str, str]:
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return "Float", str(dtype.itemsize)
    if dtype.kind in "iu":
        return ("UInt" if dtype.kind == "u" else "Int"), str(dtype.itemsize)
    raise ValueError(f"no XDMF number type for {dtype}")  # pragma: no cover


def _data_item(parent, h5name: str, dataset: str, shape, dtype) -> ET.Element:
    nt, prec = _number_type(dtype)
    item = ET.SubElement(parent, "DataItem", Dimensions=" ".join(map(str, shape)), NumberType=nt,
                         Precision=prec, Format="HDF")
    item.text = f"{h5name}:/{dataset}"
    return item


def _slab(parent, h5name: str, dataset: str, k: int, full_shape, dtype) -> ET.Element:
    """Snapshot ``k`` of a time-major dataset as an XDMF HyperSlab."""
    rest = tuple(full_shape[1:])
    rank = len(full_shape)
    slab = ET.SubElement(parent, "DataItem", ItemType="HyperSlab",
                         Dimensions=" ".join(map(str, rest)), Type="HyperSlab")
    sel = ET.SubElement(slab, "DataItem", Dimensions=f"3 {rank}", Format="XML")
    start = [k] + [0] * (rank - 1)
    stride = [1] * rank
    count = [1, *rest]
    sel.text = " ".join(map(str, start + stride + count))
    _data_item(slab, h5name, dataset, full_shape, dtype)
    return slab


def write_xdmf(h5path, xmf_path=None) -> Path:
    """Write the ParaView sidecar for an output file (atomically); returns its path."""
    h5path = Path(h5path)
    xmf_path = Path(xmf_path) if xmf_path else h5path.with_suffix(".xmf")
    # the sidecar sits next to the data, so the reference is the bare file name
    h5name = os.path.relpath(h5path, xmf_path.parent)
    with h5py.File(h5path, "r") as f:
        time = f["time"][()]
        shapes = {k: f[k].shape for k in (*SNAPSHOT_FIELDS, "kind", "mass")}
        dtypes = {k: f[k].dtype for k in (*SNAPSHOT_FIELDS, "kind", "mass")}
        dim = int(f.attrs["dim"])
        n = int(f.attrs["n_particles"])
    root = ET.Element("Xdmf", Version="2.0")
    domain = ET.SubElement(root, "Domain")
    series = ET.SubElement(domain, "Grid", Name="particles", GridType="Collection",
                           CollectionType="Temporal")
    for k, t in enumerate(time):
        grid = ET.SubElement(series, "Grid", Name=f"snapshot_{k}", GridType="Uniform")
        ET.SubElement(grid, "Time", Value=repr(float(t)))
        ET.SubElement(grid, "Topology", TopologyType="Polyvertex", NumberOfElements=str(n),
                      NodesPerElement="1")
        geo = ET.SubElement(grid, "Geometry", GeometryType="XY" if dim == 2 else "XYZ")
        _slab(geo, h5name, "r", k, shapes["r"], dtypes["r"])
        for name, ds, atype in (("velocity", "v", "Vector"), ("density", "rho", "Scalar"),
                                ("pressure", "p", "Scalar")):
            attr = ET.SubElement(grid, "Attribute", Name=name, AttributeType=atype, Center="Node")
            _slab(attr, h5name, ds, k, shapes[ds], dtypes[ds])
        for name in ("kind", "mass"):
            attr = ET.SubElement(grid, "Attribute", Name=name, AttributeType="Scalar", Center="Node")
            _data_item(attr, h5name, name, shapes[name], dtypes[name])
    ET.indent(root)
    text = '<?xml version="1.0" ?>\n<!DOCTYPE Xdmf SYSTEM "Xdmf.dtd" []>\n' + ET.tostring(root, encoding="unicode") + "\n"
    tmp = xmf_path.with_name(xmf_path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, xmf_path)
    return xmf_path
