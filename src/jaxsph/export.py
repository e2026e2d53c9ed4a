"""``jaxsph export RUN.h5 --to vtu|csv``: a run's output as files that any tool reads.

One file per snapshot k and grid, in DIR (default ``RUN_vtu/`` or ``RUN_csv/`` beside RUN.h5):

- ``particles_<k>.vtu|csv``: every particle (fluid, wall, colloid members) with ``position``,
  ``velocity``, ``density``, ``pressure``, ``kind`` (0 fluid, 1 wall, 2 colloid), ``mass``;
- colloid scenes also ``colloids_<k>.vtu|csv``: one point per colloid with ``position``,
  ``velocity``, ``orient`` (2D angle, 3D quaternion w, x, y, z), ``orientation`` (the body's
  x axis), ``spin`` (angular velocity), ``force``, ``torque``, ``moment`` (magnetic colloids)
  and ``radius``; the vectors after ``orient`` have 3 components (2D: z = 0, or the z
  component alone for spin and torque), as in the XDMF colloid grid (``jaxsph.io``);
  in VTU the positions are the points (z = 0 in 2D) and 2D particle vectors get z = 0 too;
- VTU also ``particles.pvd`` / ``colloids.pvd``: the time series for ParaView.

VTU: VTK XML UnstructuredGrid of vertex cells, data in base64 binary (the stored float type:
exact); each file names the units in an XML comment. It is
written here, not through a VTK library: a point cloud needs a few lines, and the package
stays free of another dependency. CSV: a header row with units (``position_x [m]``), then one
row per point; floats with 9 (float32) or 17 (float64) significant digits, so that parsing a
value back to the stored type gives it exactly. Units are the file's (``unit_system``
"scene": the scene's own units L, T, M, B; see ``jaxsph.io``).
"""

from __future__ import annotations

import base64
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import h5py
import numpy as np

from jaxsph.errors import ConfigError, InputError

FORMATS = ("vtu", "csv")

_VTK_TYPES = {"f4": "Float32", "f8": "Float64", "i4": "Int32", "i8": "Int64", "u1": "UInt8"}
_VTK_VERTEX = 1


def add_arguments(parser) -> None:
    parser.add_argument("run", metavar="RUN.h5", help="a complete jaxsph run output")
    parser.add_argument("--to", required=True, choices=FORMATS,
                        help="vtu (ParaView/VTK, with a .pvd time series) or csv")
    parser.add_argument("--out", default=None, metavar="DIR",
                        help="output folder (default: RUN_vtu or RUN_csv beside RUN.h5)")
    parser.epilog = "example: jaxsph export examples/out/taylor_green_2d.h5 --to vtu"


def grids(path) -> dict:
    """The grids of an output file: {name: (time (T,), fields)}.

    fields: [(name, array, units)], the first the positions (T, n, dim); an array is
    (T, n[, c]) per snapshot or (n,) constant over the run."""
    from jaxsph import io as jio

    d = jio.read_output(path)
    with h5py.File(path, "r") as f:
        u = lambda name: str(f[name].attrs["units"])
        system = str(f.attrs.get("unit_system", "SI"))
        out = {"particles": (d["time"], [
            ("position", d["r"], u("r")), ("velocity", d["v"], u("v")), ("density", d["rho"], u("rho")),
            ("pressure", d["p"], u("p")), ("kind", d["kind"], u("kind")), ("mass", d["mass"], u("mass"))])}
        if "colloids" in d:
            col = d["colloids"]
            mb = f["setup/bodies/moment_body"][()] if "setup/bodies/moment_body" in f else None
            vec = jio.colloid_vectors(col, mb)
            dim = col["R"].shape[-1]
            vec_units = {"velocity": u("colloids/V"), "orientation": "1", "spin": u("colloids/omega"),
                         "force": u("colloids/force"), "torque": u("colloids/torque"),
                         "moment": jio.unit_label("A m^2" if dim == 3 else "A m", system)}
            fields = [("position", col["R"], u("colloids/R")), ("orient", col["orient"], u("colloids/orient"))]
            fields += [(name, vec[name], vec_units[name]) for name in jio.COLLOID_XDMF if name in vec]
            if "setup/bodies/radius" in f:
                fields.append(("radius", f["setup/bodies/radius"][()], u("setup/bodies/radius")))
            out["colloids"] = (d["time"], fields)
    return out


def _at(a: np.ndarray, k: int, n_time: int, n: int) -> np.ndarray:
    """Snapshot k of a per-snapshot array, or the constant one."""
    return a[k] if a.ndim >= 2 and a.shape[:2] == (n_time, n) else a


def _pad3(a: np.ndarray) -> np.ndarray:
    """2-component vectors with z = 0 appended (glyphs want 3); anything else unchanged."""
    return np.concatenate([a, np.zeros((a.shape[0], 1), a.dtype)], 1) if a.ndim == 2 and a.shape[1] == 2 else a


def _units_comment(fields) -> str:
    return "units: " + ", ".join(f"{name} {units}" for name, _, units in fields)


def write_vtu(path: Path, points: np.ndarray, arrays: list, comment: str) -> None:
    """One VTK XML UnstructuredGrid of vertex cells; arrays: [(name, (n,) or (n, c))]."""
    n, dim = points.shape
    if dim == 2:
        points = np.concatenate([points, np.zeros((n, 1), points.dtype)], 1)

    def data_array(parent, name, a, components=None):
        a = np.ascontiguousarray(a, a.dtype.newbyteorder("<"))
        attrs = {"type": _VTK_TYPES[a.dtype.str[1:]], "Name": name, "format": "binary"}
        if components or a.ndim == 2:
            attrs["NumberOfComponents"] = str(components or a.shape[1])
        raw = a.tobytes()  # base64 of the byte count (UInt64) and the data
        ET.SubElement(parent, "DataArray", attrs).text = base64.b64encode(np.uint64(len(raw)).tobytes() + raw).decode()

    root = ET.Element("VTKFile", type="UnstructuredGrid", version="1.0", byte_order="LittleEndian",
                      header_type="UInt64")
    piece = ET.SubElement(ET.SubElement(root, "UnstructuredGrid"), "Piece", NumberOfPoints=str(n),
                          NumberOfCells=str(n))
    data_array(ET.SubElement(piece, "Points"), "Points", points, 3)
    cells = ET.SubElement(piece, "Cells")
    data_array(cells, "connectivity", np.arange(n, dtype=np.int64))
    data_array(cells, "offsets", np.arange(1, n + 1, dtype=np.int64))
    data_array(cells, "types", np.full(n, _VTK_VERTEX, dtype=np.uint8))
    pd = ET.SubElement(piece, "PointData")
    for name, a in arrays:
        data_array(pd, name, a)
    ET.indent(root)
    _write_text(path, f'<?xml version="1.0"?>\n<!-- {comment} -->\n' + ET.tostring(root, encoding="unicode") + "\n")


def _write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _columns(name: str, a: np.ndarray, units: str) -> list:
    if a.ndim == 1:
        return [f"{name} [{units}]"]
    c = a.shape[1]
    suffixes = ("w", "x", "y", "z") if (name == "orient" and c == 4) else ("x", "y", "z")[:c]
    return [f"{name}_{s} [{units}]" for s in suffixes]


def _fmt(a: np.ndarray) -> str:
    if a.dtype.kind in "iu":
        return "%d"
    return "%.17g" if a.dtype.itemsize == 8 else "%.9g"


def write_csv(path: Path, arrays: list) -> None:
    """One CSV table: arrays [(name, (n,) or (n, c), units)] side by side, one row per point."""
    header = ",".join(col for name, a, units in arrays for col in _columns(name, a, units))
    fmts = [_fmt(a) for _, a, _ in arrays for _ in range(1 if a.ndim == 1 else a.shape[1])]
    table = np.column_stack([a.reshape(a.shape[0], -1).astype(object) for _, a, _ in arrays])
    tmp = path.with_name(path.name + ".tmp")
    np.savetxt(tmp, table, fmt=fmts, delimiter=",", header=header, comments="")
    os.replace(tmp, path)


def export(path, to: str, out_dir) -> list:
    """Write ``path``'s grids as ``to`` ("vtu" or "csv") files into ``out_dir``; returns the files."""
    if to not in FORMATS:
        raise ConfigError(f"--to: {to!r} unknown; allowed: {', '.join(FORMATS)}")
    out_dir = Path(out_dir)
    all_grids = grids(path)  # reads (and checks) the whole file before anything is written
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for grid, (time, fields) in all_grids.items():
        T, n = fields[0][1].shape[:2]
        width = len(str(T - 1))
        series = []
        for k in range(T):
            rows = [(name, _at(a, k, T, n), units) for name, a, units in fields]
            file = out_dir / f"{grid}_{k:0{width}d}.{to}"
            if to == "vtu":
                write_vtu(file, rows[0][1], [(name, _pad3(a)) for name, a, _ in rows[1:]],
                          _units_comment(fields) + f"; time {time[k]!r}")
            else:
                write_csv(file, rows)
            series.append((time[k], file))
            written.append(file)
        if to == "vtu":
            written.append(_write_pvd(out_dir / f"{grid}.pvd", series))
    return written


def _write_pvd(path: Path, series) -> Path:
    root = ET.Element("VTKFile", type="Collection", version="0.1")
    coll = ET.SubElement(root, "Collection")
    for t, file in series:
        ET.SubElement(coll, "DataSet", timestep=repr(float(t)), part="0", file=file.name)
    ET.indent(root)
    _write_text(path, '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    return path


def main(args) -> int:
    run = Path(args.run)
    if not run.exists():
        raise InputError(f"{run}: no such file")
    out = Path(args.out) if args.out else run.with_name(f"{run.stem}_{args.to}")
    files = export(run, args.to, out)
    if not getattr(args, "quiet", False):
        print(f"wrote {len(files)} {args.to} files to {out}", flush=True)
    return 0
