"""HDF5 output with XDMF sidecars for ParaView and meshio.

Output file ``FILE.h5`` (format ``jaxsph.output``, version 1)
--------------------------------------------------------------
Time-major datasets, one row per snapshot (T snapshots, N particles, ``dim`` = 2 or 3;
units are SI as below, or the scene's own units, see "Units")::

    /time   (T,)         float64  simulated time of each snapshot          units "s"
    /step   (T,)         int64    step counter of each snapshot            units "1"
    /r      (T, N, dim)  float    positions                                units "m"
    /v      (T, N, dim)  float    velocities                               units "m/s"
    /rho    (T, N)       float    densities                                units "kg/m^3"
    /p      (T, N)       float    pressures (Tait equation of state)       units "Pa"
    /kind   (N,)         int32    0 fluid, 1 wall, 2 colloid (stored once) units "1"
    /mass   (N,)         float    particle masses (stored once)            units "kg" (2D: "kg/m")
    /params/<name>       float    the physical parameters (``Params``), each with units

Scenes with rigid colloids (``rigid.ColloidScene``; ``n_colloid > 0`` rows of kind 2 are the
colloids' member particles) also write one row per snapshot of each colloid's rigid state
(nc colloids; 2D: orient is the angle, omega and torque the z component; 2D quantities are
per unit length)::

    /colloids/R        (T, nc, dim)       centres                         units "m"
    /colloids/V        (T, nc, dim)       centre velocities               units "m/s"
    /colloids/orient   (T, nc) | (T, nc, 4)  angle | quaternion (w,x,y,z)  units "rad" | "1"
    /colloids/omega    (T, nc) | (T, nc, 3)  angular velocities           units "rad/s"
    /colloids/force    /f_hydro           total / hydrodynamic force      units "N" (2D: N/m)
    /colloids/torque   /t_hydro           total / hydrodynamic torque     units "N m" (2D: N)
    /setup/bodies/<leaf>, /setup/external/<leaf>   the rigid bodies (members, masses, moments,
                       free flags) and the external drive (field, trap, wall), stored once
                       (``SETUP_UNITS``)

A partial file (see below) has its datasets at the planned size T from the start; rows not
written yet have ``step = -1`` (``read_output`` returns the written rows only).

Units: every dataset carries a ``units`` attribute and a ``description``. The root attribute
``unit_system`` says which: "SI" (the fluid scenes), or "scene" (the rigid-colloid scenes,
which are nondimensional): then ``units`` is written in the scene's units of length, time,
mass and magnetic field, L, T, M and B ("L/T" for a velocity, "M/(L T^2)" for a pressure);
the scene's documentation states them (e.g. colloid radius, fluid density and kinematic
viscosity = 1). Floats are stored in the precision the run used (float32 by default).

Root attributes: ``format = "jaxsph.output"``, ``format_version = 1``, ``jaxsph_version``,
``created`` (UTC, ISO 8601), ``run_id`` (shared with the run's checkpoints), ``config_toml``
and ``config_json`` (the whole resolved run configuration, every default filled in; the TOML
text is a valid config for ``jaxsph run``), ``static_json`` (the ``Static`` settings), ``dt``
[s], ``n_steps`` (steps planned to ``t_end``), ``dim``, ``n_particles``, ``n_fluid``,
``n_wall``, ``n_colloid``, ``scene``, ``unit_system``, ``status`` ("running", "complete",
"unstable: ...", "interrupted") and ``complete`` (bool).

Completeness: a run writes ``FILE.h5.partial`` and, only after the last snapshot, sets
``complete = True`` and ``status = "complete"``, closes, fsyncs and renames it to
``FILE.h5``. So a file named ``FILE.h5`` is always complete; a ``.partial`` file is not (its
``complete`` attribute stays False unless the process died between that flag and the
rename, which ``jaxsph run --resume`` then finishes). Readers should still check
``complete`` (``read_output`` refuses an incomplete file unless asked).

XDMF sidecars (written after the rename; XDMF 3, read by ParaView's Xdmf3 and XDMF readers
and by ``meshio.xdmf.TimeSeriesReader``): ``FILE.xmf`` a temporal collection of Polyvertex
grids over the N particles, one per snapshot, geometry ``XY``/``XYZ``, node attributes
``position``, ``velocity``, ``density``, ``pressure``, ``kind``, ``mass``; colloid scenes
also ``FILE.colloids.xmf``, one point per colloid with ``position``, ``velocity``,
``orientation`` (the body's x axis), ``spin``, ``force``, ``torque``, ``moment`` (magnetic
colloids) and ``radius``, the vectors with 3 components (for glyphs). Their data items are
the per-snapshot datasets of ``/xdmf`` (``write_xdmf_views``: views of the time-major rows,
written when the file is finalised), referenced by the relative file name. ``position``
repeats the geometry for readers that take the geometry of the first snapshot only (meshio).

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

# /setup/<group>/<leaf> -> (3D units, 2D units, description); 2D quantities are per unit length
SETUP_UNITS = {
    "bodies/member_of": ("1", "1", "colloid index of each member particle"),
    "bodies/offsets": ("m", "m", "member offsets from the centre, body frame"),
    "bodies/mass": ("kg", "kg/m", "colloid masses"),
    "bodies/inertia": ("kg m^2", "kg m", "moments of inertia"),
    "bodies/radius": ("m", "m", "colloid radii"),
    "bodies/moment_body": ("A m^2", "A m", "magnetic moments, body frame"),
    "bodies/free_trans": ("1", "1", "1 free translation, 0 prescribed"),
    "bodies/free_rot": ("1", "1", "1 free rotation, 0 prescribed"),
    "bodies/volume": ("m^3", "m^2", "member volume (2D: area)"),
    "external/b0": ("T", "T", "AC field amplitude"),
    "external/freq": ("Hz", "Hz", "AC field frequency"),
    "external/axis": ("1", "1", "AC field direction (unit vector)"),
    "external/steric": ("1", "1", "steric repulsion: 1 on, 0 off"),
    "external/kappa": ("N/m", "N/m^2", "harmonic confinement stiffness (0: off)"),
    "external/centre": ("m", "m", "confinement centre"),
    "external/force": ("N", "N/m", "constant extra force on every colloid"),
    "external/period": ("m", "m", "periodic box lengths of the colloid pair terms (0: open)"),
    "external/wall.z": ("m", "m", "contact wall plane"),
    "external/wall.f_contact": ("N", "N/m", "contact force at touching"),
    "external/wall.h_res": ("m", "m", "film thickness the SPH resolves"),
    "external/wall.lubrication": ("1", "1", "lubrication film: 1 on, 0 off"),
    "external/wall.stokes": ("1", "1", "1 'stokes' lubrication model, 0 'film'"),
    "external/wall.friction": ("1", "1", "contact friction coefficient zeta"),
    "external/wall.friction_height": ("m", "m", "height where the friction's load factor is 1"),
    "external/wall.friction_load_max": ("1", "1", "largest friction load factor"),
    "external/wall.z_top": ("m", "m", "lid plane above the wall"),
}

# the unit systems of an output file (root attribute ``unit_system``): the fluid scenes are in
# SI; the rigid-colloid scenes (jaxsph.scenes.colloid_cases, roller_cases) are nondimensional
UNIT_SYSTEMS = {
    "SI": "SI units",
    "scene": ("nondimensional scene units: L, T, M, B are the scene's units of length, time, mass "
              "and magnetic field (its documentation states them, e.g. colloid radius, fluid density "
              "and kinematic viscosity = 1)"),
}
# SI unit -> the same quantity in scene units
_SCENE_UNITS = {
    "1": "1", "rad": "rad", "s": "T", "Hz": "1/T", "m": "L", "m^2": "L^2", "m^3": "L^3", "m/s": "L/T",
    "m/s^2": "L/T^2", "m^2/s": "L^2/T", "rad/s": "rad/T", "kg": "M", "kg/m": "M/L", "kg/m^3": "M/L^3",
    "kg m": "M L", "kg m^2": "M L^2", "Pa": "M/(L T^2)", "N": "M L/T^2", "N/m": "M/T^2",
    "N/m^2": "M/(L T^2)", "N m": "M L^2/T^2", "T": "B", "A m": "M L/(T^2 B)", "A m^2": "M L^2/(T^2 B)",
}


def unit_system_of(state) -> str:
    """The unit system of a run's output: "scene" for a rigid-colloid scene, else "SI"."""
    return "scene" if colloid_state(state) is not None else "SI"


def unit_label(si: str, unit_system: str) -> str:
    """The ``units`` attribute of a quantity whose SI unit is ``si``, in ``unit_system``."""
    return si if unit_system == "SI" else _SCENE_UNITS[si]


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
    import jax  # here, not at the top: the CLI's --help and --dry-run do not load jax

    return np.asarray(jax.device_get(x))


def static_to_json(static) -> str:
    """The ``Static`` settings as JSON text (tuples become arrays)."""
    return json.dumps(dataclasses.asdict(static), sort_keys=True, default=repr)


def _leaves_with_names(tree) -> list[tuple[str, object]]:
    import jax

    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [(jax.tree_util.keystr(path).lstrip(".") or "value", leaf) for path, leaf in flat]


def _set_units(ds, units: str, description: str, unit_system: str = "SI") -> None:
    """The ``units`` (``units``: SI, written in ``unit_system``) and ``description`` attributes."""
    ds.attrs["units"] = unit_label(units, unit_system)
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


def _write_params(group, params, unit_system: str = "SI") -> None:
    for name, leaf in _leaves_with_names(params):
        ds = group.create_dataset(name, data=_np(leaf))
        _set_units(ds, *PARAM_UNITS[name], unit_system)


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
        us = unit_system_of(state)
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
            a["unit_system"] = us
            a["status"] = "running"
            a["complete"] = False
            _set_units(f.create_dataset("time", data=np.full(T, np.nan), maxshape=(None,)),
                       "s", "simulated time of each snapshot", us)
            _set_units(f.create_dataset("step", data=np.full(T, -1, np.int64), maxshape=(None,)),
                       "1", "step counter of each snapshot (-1: not written yet)")
            for name, (units, desc) in SNAPSHOT_FIELDS.items():
                shape = (n, dim) if name in ("r", "v") else (n,)
                ds = f.create_dataset(name, shape=(T, *shape), maxshape=(None, *shape),
                                      dtype=fdtype, chunks=(1, *shape), dcpl=dcpl)
                _set_units(ds, units, desc, us)
            kind = f.create_dataset("kind", data=_np(P.kind).astype(np.int32))
            _set_units(kind, "1", "particle kind: " + KIND_LEGEND)
            kind.attrs["legend"] = KIND_LEGEND
            _set_units(f.create_dataset("mass", data=_np(P.mass)), "kg" if dim == 3 else "kg/m",
                       "particle masses (2D: per unit length)", us)
            _write_params(f.create_group("params"), params, us)
            if col is not None:
                g = f.create_group("colloids")
                for name, (units, desc) in COLLOID_FIELDS.items():
                    shape = _np(getattr(col, name)).shape
                    ds = g.create_dataset(name, shape=(T, *shape), maxshape=(None, *shape), dtype=fdtype,
                                          chunks=(1, *shape), dcpl=dcpl)
                    _set_units(ds, _colloid_units(name, units, dim), desc, us)
            for group, tree in (setup or {}).items():
                sg = f.require_group("setup").create_group(group)
                for name, leaf in _leaves_with_names(tree):
                    u3, u2, desc = SETUP_UNITS[f"{group}/{name}"]
                    _set_units(sg.create_dataset(name, data=_np(leaf)), u3 if dim == 3 else u2, desc, us)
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
        write_xdmf_views(f)
        f.attrs["status"] = "complete"
        f.attrs["complete"] = True
        f.attrs["finished"] = _utc_now()
    _fsync(paths.partial)
    for old in (paths.xdmf, colloid_xdmf_path(paths.xdmf)):  # sidecars of an older output
        old.unlink(missing_ok=True)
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

XDMF_GROUP = "xdmf"

# the colloid grid's node attributes: name -> description (3-component vectors, for glyphs)
COLLOID_XDMF = {
    "velocity": "centre velocity (/colloids/V)",
    "orientation": "the body's x axis in the lab frame (unit vector; 2D: (cos, sin, 0) of the angle)",
    "spin": "angular velocity (/colloids/omega; 2D: (0, 0, omega))",
    "force": "total force (/colloids/force)",
    "torque": "total torque (/colloids/torque; 2D: (0, 0, torque))",
    "moment": "magnetic moment in the lab frame (only for magnetic colloids)",
}


def _vec3(a: np.ndarray) -> np.ndarray:
    """(T, nc, 3) from (T, nc, 2) vectors (z = 0 appended), (T, nc, 3) ones, or (T, nc) z components."""
    if a.ndim == 3:
        return a if a.shape[-1] == 3 else np.concatenate([a, np.zeros((*a.shape[:-1], 1), a.dtype)], -1)
    return np.stack([np.zeros_like(a), np.zeros_like(a), a], -1)


def rotation(orient: np.ndarray, dim: int) -> np.ndarray:
    """Rotation matrices (..., D, D) from angles (2D) or unit quaternions (w, x, y, z) (3D): the
    convention of ``jaxsph.colloids.rigid.rotation``, in numpy (output needs no SPH code)."""
    if dim == 2:
        c, s = np.cos(orient), np.sin(orient)
        return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    w, x, y, z = np.moveaxis(orient, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def colloid_vectors(col: dict, moment_body=None) -> dict:
    """The colloid grid's per-snapshot vectors, each (T, nc, 3) (``COLLOID_XDMF``).

    col: the ``/colloids`` time series (``read_output(...)["colloids"]``); moment_body: the
    bodies' (nc, dim) moments in the body frame (``/setup/bodies/moment_body``), or None."""
    dim = col["R"].shape[-1]
    rot = rotation(col["orient"], dim)  # (T, nc, dim, dim)
    out = {"velocity": _vec3(col["V"]), "orientation": _vec3(rot[..., :, 0]), "spin": _vec3(col["omega"]),
           "force": _vec3(col["force"]), "torque": _vec3(col["torque"])}
    if moment_body is not None and np.any(moment_body):
        out["moment"] = _vec3(np.einsum("tnij,nj->tni", rot, moment_body.astype(rot.dtype)))
    return out


def _view(group, name: str, source, k: int) -> None:
    """``group[name]``: row ``k`` of the time-major dataset ``source``, as a virtual dataset.

    No data is copied; the source file is named '.', i.e. the file holding the view, so the
    view stays valid when the file is renamed or moved."""
    layout = h5py.VirtualLayout(shape=source.shape[1:], dtype=source.dtype)
    layout[...] = h5py.VirtualSource(".", source.name, shape=source.shape, dtype=source.dtype)[k]
    group.create_virtual_dataset(name, layout)


def write_xdmf_views(f) -> None:
    """(Re)write the ``/xdmf`` group of an open, writable output file.

    XDMF readers that cannot select a row of a dataset (meshio reads whole datasets only) get
    one dataset per snapshot: ``/xdmf/particles/<k>/<r|v|rho|p>`` are virtual views of row k
    of ``/r``, ``/v``, ``/rho``, ``/p`` (no copy), ``/xdmf/particles/ids`` the vertex list.
    Colloid scenes add ``/xdmf/colloids/ids`` and ``/xdmf/colloids/<k>/<name>``: the centre
    (a view of ``/colloids/R``) and the 3-component vectors of ``COLLOID_XDMF`` (computed, so
    stored: nc x 3 numbers each)."""
    if XDMF_GROUP in f:
        del f[XDMF_GROUP]
    g = f.create_group(XDMF_GROUP)
    g.attrs["description"] = "per-snapshot datasets for the XDMF sidecars (views of the time-major data)"
    k_rows, n = f["r"].shape[:2]
    gp = g.create_group("particles")
    gp.create_dataset("ids", data=np.arange(n, dtype=np.int32)[:, None])
    for k in range(k_rows):
        row = gp.create_group(str(k))
        for name in SNAPSHOT_FIELDS:
            _view(row, name, f[name], k)
    if "colloids" not in f:
        return
    col = {name: f["colloids"][name][()] for name in ("R", "V", "orient", "omega", "force", "torque")}
    mb = f["setup/bodies/moment_body"][()] if "setup/bodies/moment_body" in f else None
    vectors = colloid_vectors(col, mb)
    unit_system = f.attrs.get("unit_system", "SI")
    dim = col["R"].shape[-1]
    vec_units = {"velocity": "m/s", "orientation": "1", "spin": "rad/s",
                 "force": _colloid_units("force", "N", dim), "torque": _colloid_units("torque", "N m", dim),
                 "moment": "A m^2" if dim == 3 else "A m"}
    gc = g.create_group("colloids")
    gc.create_dataset("ids", data=np.arange(col["R"].shape[1], dtype=np.int32)[:, None])
    for k in range(k_rows):
        row = gc.create_group(str(k))
        _view(row, "R", f["colloids/R"], k)
        for name, v in vectors.items():
            _set_units(row.create_dataset(name, data=v[k]), unit_label(vec_units[name], unit_system),
                       COLLOID_XDMF[name])


def _number_type(dtype: np.dtype) -> tuple[str, str]:
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return "Float", str(dtype.itemsize)
    if dtype.kind in "iu":
        return ("UInt" if dtype.kind == "u" else "Int"), str(dtype.itemsize)
    raise ValueError(f"no XDMF number type for {dtype}")  # pragma: no cover


def _data_item(parent, h5name: str, ds) -> ET.Element:
    nt, prec = _number_type(ds.dtype)
    item = ET.SubElement(parent, "DataItem", DataType=nt, Precision=prec,
                         Dimensions=" ".join(map(str, ds.shape)), Format="HDF")
    item.text = f"{h5name}:{ds.name}"
    return item


def _attribute(grid, h5name: str, name: str, ds) -> None:
    kind = "Scalar" if ds.ndim == 1 else "Vector"
    _data_item(ET.SubElement(grid, "Attribute", Name=name, AttributeType=kind, Center="Node"), h5name, ds)


def _series(name: str, h5name: str, time, ids, rows, attributes, units: str) -> str:
    """XDMF 3 text: a temporal collection of Polyvertex grids, one per snapshot.

    rows[k]: the group of snapshot k; attributes: [(XDMF name, dataset name in the row group,
    or a dataset of its own for a per-particle constant)]; the geometry is the row's first."""
    root = ET.Element("Xdmf", Version="3.0")
    domain = ET.SubElement(root, "Domain")
    ET.SubElement(domain, "Information", Name="units", Value=units)
    series = ET.SubElement(domain, "Grid", Name=name, GridType="Collection", CollectionType="Temporal")
    n = ids.shape[0]
    for k, t in enumerate(time):
        grid = ET.SubElement(series, "Grid", Name=f"{name}_{k}", GridType="Uniform")
        ET.SubElement(grid, "Time", Value=repr(float(t)))
        topo = ET.SubElement(grid, "Topology", TopologyType="Polyvertex", NumberOfElements=str(n),
                             NodesPerElement="1")
        _data_item(topo, h5name, ids)
        geometry, *rest = attributes
        r = rows[k][geometry[1]]
        _data_item(ET.SubElement(grid, "Geometry", GeometryType="XY" if r.shape[1] == 2 else "XYZ"), h5name, r)
        for attr_name, source in attributes:
            _attribute(grid, h5name, attr_name, rows[k][source] if isinstance(source, str) else source)
    ET.indent(root)
    return '<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def colloid_xdmf_path(xmf_path) -> Path:
    """The colloid sidecar beside the particle sidecar ``FILE.xmf``: ``FILE.colloids.xmf``."""
    xmf_path = Path(xmf_path)
    return xmf_path.with_name(xmf_path.stem + ".colloids.xmf")


def write_xdmf(h5path, xmf_path=None) -> list:
    """Write the XDMF 3 sidecars of a complete output file (atomically); returns their paths.

    ``FILE.xmf``: the particles; colloid scenes also ``FILE.colloids.xmf``: one point per
    colloid. Both reference ``FILE.h5`` by relative name, datasets of its ``/xdmf`` group,
    which an output file from before that group is given here (opened for writing once)."""
    h5path = Path(h5path)
    xmf_path = Path(xmf_path) if xmf_path else h5path.with_suffix(".xmf")
    h5name = os.path.relpath(h5path, xmf_path.parent)  # the sidecar sits next to the data
    with h5py.File(h5path, "r") as f:
        has_views = XDMF_GROUP in f
    if not has_views:
        with h5py.File(h5path, "r+") as f:
            write_xdmf_views(f)
    written = []
    with h5py.File(h5path, "r") as f:
        time = f["time"][()]
        system = f.attrs.get("unit_system", "SI")
        u = lambda name: f[name].attrs["units"]
        g = f[XDMF_GROUP]
        rows = [g["particles"][str(k)] for k in range(time.size)]
        attrs = [("position", "r"), ("velocity", "v"), ("density", "rho"), ("pressure", "p"),
                 ("kind", f["kind"]), ("mass", f["mass"])]
        units = (f"{UNIT_SYSTEMS[system]}; time {u('time')}, position {u('r')}, velocity {u('v')}, "
                 f"density {u('rho')}, pressure {u('p')}, kind 0 fluid 1 wall 2 colloid, mass {u('mass')}")
        _write_text(xmf_path, _series("particles", h5name, time, g["particles/ids"], rows, attrs, units))
        written.append(xmf_path)
        if "colloids" in g:
            rows = [g["colloids"][str(k)] for k in range(time.size)]
            names = [n for n in COLLOID_XDMF if n in rows[0]]
            attrs = [("position", "R"), *((n, n) for n in names)]
            if "setup/bodies/radius" in f:
                attrs.append(("radius", f["setup/bodies/radius"]))
            units = (f"{UNIT_SYSTEMS[system]}; time {u('time')}, position {u('colloids/R')}, "
                     + ", ".join(f"{n} {rows[0][n].attrs['units']}" for n in names)
                     + (f", radius {u('setup/bodies/radius')}" if "setup/bodies/radius" in f else ""))
            path = colloid_xdmf_path(xmf_path)
            _write_text(path, _series("colloids", h5name, time, g["colloids/ids"], rows, attrs, units))
            written.append(path)
    return written
