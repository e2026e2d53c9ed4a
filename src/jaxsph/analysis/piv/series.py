"""PIV files in, one ``PIVField`` out: format detection, time series, the y-axis direction.

``read_field(paths, ...)``: paths is one file, a glob (``"exp_*.txt"``) or a list of files
and globs; a glob's matches are sorted naturally (``exp2`` before ``exp10``), a list is
taken in its order. Every file is read by the reader of its format (``FORMATS``; "auto":
detected from the extension and the first lines) and the frames are stacked into one time
series on one grid. Frame times: from the files where they carry them (Tecplot
SOLUTIONTIME, DaVis .vc7, the jaxsph HDF5 layout), else k * dt_frame when dt_frame [s] or
fps [1/s] is given, else none. Times must increase.

y axis: "up", "down" (image coordinates: y pointing down, as PIVlab writes unless told
otherwise) or "auto" (the format's default: down for PIVlab, up for the others). A y-down
field is turned to y up on reading (y -> -y, v -> -v), so a vortex that turns
counter-clockwise seen with y up has a positive azimuthal velocity whatever the file's
convention.
"""

from __future__ import annotations

import glob
import re
from pathlib import Path

import numpy as np

from jaxsph.analysis.piv.davis import read_davis_text, read_vc7
from jaxsph.analysis.piv.field import PIVField, flip_y, stack_frames
from jaxsph.analysis.piv.hdf5 import read_hdf5
from jaxsph.analysis.piv.mat import read_mat
from jaxsph.analysis.piv.openpiv import read_openpiv
from jaxsph.analysis.piv.pivlab import read_pivlab_ascii
from jaxsph.analysis.piv.tecplot import is_tecplot, read_tecplot
from jaxsph.analysis.piv.text import _read_table, read_lines, read_text
from jaxsph.errors import InputError

__all__ = ["FORMATS", "Y_AXES", "read_field", "expand_paths", "detect_format", "natural_key"]

FORMATS = ("auto", "openpiv", "pivlab", "matpiv", "davis", "tecplot", "jaxsph", "text")
Y_AXES = ("auto", "up", "down")
_Y_DOWN_TOOLS = ("PIVlab",)


def natural_key(path):
    """Sort key putting exp2 before exp10: digit runs compare as numbers."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", str(path))]


def expand_paths(paths) -> list:
    """Files of a path, a glob or a list of them (globs sorted naturally), as Paths."""
    items = [paths] if isinstance(paths, (str, Path)) else list(paths)
    if not items:
        raise InputError("PIV files: empty list; give a file, a glob or a list of files")
    out = []
    for item in items:
        s = str(item)
        if any(c in s for c in "*?["):
            hits = sorted((h for h in glob.glob(s) if Path(h).is_file()), key=natural_key)
            if not hits:
                raise InputError(f"{s}: no file matches this pattern")
            out.extend(Path(h) for h in hits)
        else:
            if not Path(s).is_file():
                raise InputError(f"{s}: file not found" if not Path(s).exists() else
                                 f"{s}: not a file; give a PIV export file or a glob such as '{s}/*.txt'")
            out.append(Path(s))
    return out


def detect_format(path) -> str:
    """The format of one file (one of FORMATS but "auto"), from its extension and first lines."""
    ext = Path(path).suffix.lower()
    if ext == ".mat":
        return "mat"  # PIVlab or MatPIV: told apart by the variables (read_mat)
    if ext == ".vc7":
        return "davis"
    if ext in (".h5", ".hdf5"):
        return "jaxsph"
    lines = read_lines(path)
    if is_tecplot(lines):
        return "tecplot"
    if lines and lines[0].lstrip().lower().startswith("#davis"):
        return "davis"
    t = _read_table(path)
    if any("pivlab" in ln.lower() for ln in t.info):
        return "pivlab"
    names = t.names
    if names is not None:
        if tuple(names) in (("x", "y", "u", "v", "flags", "mask"), ("x", "y", "u", "v", "mask")):
            return "openpiv"
        if "vector type" in names:
            return "pivlab"
        if "isvalid" in names or "vx" in names or "velocity u" in names:
            return "davis"
        return "text"
    ncol = t.data.shape[1]
    if t.delimiter == ",":
        return "pivlab"  # PIVlab's ASCII export is comma separated
    if ncol in (5, 6):
        return "openpiv"
    return "text"


def _read_one(path, fmt, opts):
    common = {k: opts[k] for k in ("length_unit", "velocity_unit", "m_per_px", "dt_frame", "fps",
                                   "accept_interpolated")}
    ext = Path(path).suffix.lower()
    special = {k: opts[k] for k in ("stage", "snr_min", "pkh_min", "columns") if opts.get(k) is not None}
    allowed = {"mat": ("stage", "snr_min", "pkh_min"), "pivlab": ("stage",), "matpiv": ("snr_min", "pkh_min"),
               "text": ("columns",)}.get(fmt, ())
    for k in special:
        if k not in allowed or (fmt == "pivlab" and ext != ".mat"):
            raise InputError(f"{path}: option {k} does not apply to format {fmt!r}"
                             + (" (a text export)" if fmt == "pivlab" else ""))
    if fmt in ("mat", "matpiv") or (fmt == "pivlab" and ext == ".mat"):
        f = read_mat(path, **common, **special)
        if fmt == "matpiv" and f.meta.get("tool") != "MatPIV":
            raise InputError(f"{path}: format 'matpiv' given but the file is a {f.meta.get('tool')} file")
        return f
    if fmt == "jaxsph":
        return read_hdf5(path, **{k: common[k] for k in ("m_per_px", "dt_frame", "fps")})
    if fmt == "davis" and ext == ".vc7":
        return read_vc7(path, **common)
    reader = {"openpiv": read_openpiv, "pivlab": read_pivlab_ascii, "davis": read_davis_text,
              "tecplot": read_tecplot, "text": read_text}[fmt]
    return reader(path, **common, **special)


def read_field(paths, *, format="auto", y_axis="auto", length_unit=None, velocity_unit=None, m_per_px=None,
               dt_frame=None, fps=None, accept_interpolated=False, stage=None, snr_min=None, pkh_min=None,
               columns=None) -> PIVField:
    """Read PIV files (a path, a glob or a list) into one PIVField in SI units, y up.

    format: one of FORMATS ("auto" detects each file's). length_unit / velocity_unit: for
    files that do not state them (OpenPIV: px and px/frame by default), or to check the
    stated ones. m_per_px [m/px], dt_frame [s] or fps [1/s]: the calibration of pixel and
    frame units and the frame interval of a series. accept_interpolated: keep vectors the
    tool interpolated or replaced (default: excluded). stage (PIVlab .mat), snr_min /
    pkh_min (MatPIV), columns (generic text): as the readers take them.
    """
    if format not in FORMATS:
        raise InputError(f"PIV format {format!r} unknown; allowed: {', '.join(FORMATS)}")
    if y_axis not in Y_AXES:
        raise InputError(f"PIV y axis {y_axis!r} unknown; allowed: {', '.join(Y_AXES)}")
    files = expand_paths(paths)
    opts = dict(length_unit=length_unit, velocity_unit=velocity_unit, m_per_px=m_per_px, dt_frame=dt_frame,
                fps=fps, accept_interpolated=accept_interpolated, stage=stage, snr_min=snr_min,
                pkh_min=pkh_min, columns=columns)
    fields, fmts = [], []
    for p in files:
        fmt = detect_format(p) if format == "auto" else format
        try:
            fields.append(_read_one(p, fmt, opts))
        except InputError:
            raise
        except (ValueError, TypeError, KeyError, IndexError, OSError) as exc:
            # a layout none of the checks foresaw (a cell holding text, a dataset of the wrong kind, ...)
            first = str(exc).splitlines()[0][:80] if str(exc) else ""
            raise InputError(f"{p}: not readable as a {fmt} file ({type(exc).__name__}: {first})") from None
        fmts.append(fmt)
    tools = {f.meta.get("tool", f.meta.get("format")) for f in fields}
    if len(tools) > 1:
        raise InputError(f"{files[0]} ..: the files are of different formats ({', '.join(sorted(map(str, tools)))}); "
                         f"read one recording at a time")
    where = str(files[0]) if len(files) == 1 else f"{files[0]} .. {files[-1].name} ({len(files)} files)"
    field = fields[0] if len(fields) == 1 else stack_frames(fields, [str(p) for p in files], where)
    if field.times is None and (dt_frame is not None or fps is not None) and field.n_frames > 1:
        dt = dt_frame if dt_frame is not None else 1.0 / fps
        field = field._replace(times=np.arange(field.n_frames) * float(dt))
    tool = fields[0].meta.get("tool")
    # a file that records its own frame (a PIVlab session) says which way its y axis turns the field
    own = fields[0].meta.get("file_y_axis", "down" if tool in _Y_DOWN_TOOLS else "up")
    down = y_axis == "down" or (y_axis == "auto" and own == "down")
    if down:
        field = flip_y(field)
    meta = {**field.meta, "y_axis": "down" if down else "up", "files": [str(p) for p in files],
            "format": fields[0].meta.get("format", fmts[0])}
    return field._replace(source=where, meta=meta)
