"""LaVision DaVis vector exports: text (.txt), CSV and .vc7.

* Text export: a first line ``#DaVis 8.4.0 2D-vector 16 64 48 "position" "mm" "position" "mm"
  "velocity" "m/s"`` (version, vector spacing [px], nx, ny, then label and unit of x, y and
  the velocity), then rows ``x y Vx Vy`` (tab or space separated).
* CSV export (DaVis 10): a header ``x [mm];y [mm];Vx [m/s];Vy [m/s];isValid`` (names also
  ``Velocity u``/``Velocity v``; semicolon separated; decimal commas in some locales).
* .vc7 (DaVis's own vector format) through LaVision's ``lvpyio``
  (``pip install jaxsph[davis]``): the frame's active choice, masked and disabled vectors
  invalid; smoothed or filled vectors (DaVis's pseudo-choices 4 and 5) interpolated; x, y
  and the velocity from the frame's scales (y up when the y scale's slope is negative).

Validity: an ``isValid`` column (0 = invalid) where present; otherwise DaVis writes disabled
vectors as 0 0, so a vector with Vx = Vy = 0 exactly is taken as disabled. DaVis
coordinates are its scaled (world) frame, y up.
"""

from __future__ import annotations

import shlex

import numpy as np

from jaxsph.analysis.piv.field import Calibration, PIVField, _finish, length_factor, velocity_factor
from jaxsph.analysis.piv.text import _resolve_columns, parse_table, read_lines, table_field
from jaxsph.errors import InputError

__all__ = ["read_davis_text", "read_vc7"]


def _davis_header(line, where):
    """Units (length, velocity) and grid (nx, ny) from a '#DaVis ...' first line."""
    try:
        toks = shlex.split(line.strip().lstrip("#"))
    except ValueError:
        raise InputError(f"{where}: unreadable #DaVis header line {line.strip()[:60]!r}") from None
    # DaVis <version> 2D-vector <spacing> <nx> <ny> <xlabel> <xunit> <ylabel> <yunit> <vlabel> <vunit>
    if len(toks) < 12 or not toks[2].lower().endswith("vector"):
        raise InputError(f"{where}: #DaVis header {line.strip()[:80]!r} is not a 2D-vector export "
                         f"(expected '#DaVis <version> 2D-vector <spacing> <nx> <ny> \"\" \"mm\" \"\" \"mm\" \"\" \"m/s\"')")
    try:
        nx, ny = int(toks[4]), int(toks[5])
    except ValueError:
        raise InputError(f"{where}: #DaVis header: grid size {toks[4]!r} x {toks[5]!r} is not two integers") from None
    return toks[7], toks[11], nx, ny


def read_davis_text(path, *, length_unit=None, velocity_unit=None, m_per_px=None, dt_frame=None, fps=None,
                    accept_interpolated=False) -> PIVField:
    """Read one DaVis text or CSV export frame (layouts above), SI units."""
    where = str(path)
    lines = read_lines(path)
    t = parse_table(lines, where)
    meta = {"format": "davis", "tool": "DaVis"}
    grid = None
    if lines and lines[0].lstrip().lower().startswith("#davis"):
        lu, vu, nx, ny = _davis_header(lines[0], where)
        grid = (nx, ny)
        length_unit = length_unit or lu
        velocity_unit = velocity_unit or vu
        meta["davis_header"] = lines[0].strip()
        if t.data.shape[0] != nx * ny:
            raise InputError(f"{where}: {t.data.shape[0]} vectors but the #DaVis header says {nx} x {ny} = "
                             f"{nx * ny} (truncated file?)")
    col = _resolve_columns(t.names, t.data.shape[1], None, ["x", "y", "u", "v"], ["valid"], where,
                           {n: ("x", "y", "u", "v") for n in range(4, 8)})
    d = t.data
    if "valid" in col:
        valid = d[:, col["valid"]] != 0
    else:  # disabled vectors are written as 0 0
        valid = ~((d[:, col["u"]] == 0) & (d[:, col["v"]] == 0))
        meta["zero_vectors_disabled"] = int((~valid).sum())
    f = table_field(t, col, where, length_unit=length_unit, velocity_unit=velocity_unit,
                    cal=Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps), valid=valid,
                    accept_interpolated=accept_interpolated, meta=meta)
    if grid is not None and f.shape != (grid[1], grid[0]):
        raise InputError(f"{where}: the vectors span {f.shape[1]} x {f.shape[0]}, the #DaVis header says "
                         f"{grid[0]} x {grid[1]}")
    return f


def read_vc7(path, *, length_unit=None, velocity_unit=None, m_per_px=None, dt_frame=None, fps=None,
             accept_interpolated=False) -> PIVField:
    """Read a DaVis .vc7 vector file (all its frames) with lvpyio; SI units, y up."""
    where = str(path)
    try:
        import lvpyio
    except ImportError:
        raise InputError(f"{where}: reading DaVis .vc7 files needs LaVision's lvpyio: "
                         f"pip install jaxsph[davis] (or pip install lvpyio)") from None
    try:
        buf = lvpyio.read_buffer(str(path))
    except Exception as exc:  # lvpyio raises RuntimeError / ValueError / OSError on a bad file
        raise InputError(f"{where}: not a readable DaVis vector file ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0][:80] if str(exc) else ''})") from None
    cal = Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps)
    U, V, M, I, times = [], [], [], [], []
    x = y = None
    for k in range(len(buf)):
        fr = buf[k]
        if type(fr).__name__ != "VectorFrame":
            raise InputError(f"{where}: frame {k} is an image, not a vector field")
        sc, gr = fr.scales, fr.grid
        ny, nx = fr.shape
        lu = length_unit or ("px" if sc.x.unit.lower() in ("pixel", "px", "") else sc.x.unit)
        vu = velocity_unit or ("px/frame" if sc.i.unit.lower() in ("pixel", "px", "") else sc.i.unit)
        lf, vf = length_factor(lu, cal, where), velocity_factor(vu, cal, where)
        xs = ((np.arange(nx) + 0.5) * gr.x * sc.x.slope + sc.x.offset) * lf
        ys = ((np.arange(ny) + 0.5) * gr.y * sc.y.slope + sc.y.offset) * lf
        arr = fr.as_masked_array()
        masked = np.ma.getmaskarray(arr)
        valid = ~(masked["u"] | masked["v"])
        interp = np.isin(np.asarray(fr.active_choice[0]), (4, 5))
        u, v = np.asarray(arr["u"].filled(np.nan), float), np.asarray(arr["v"].filled(np.nan), float)
        if ys.size > 1 and ys[1] < ys[0]:  # rows from the top: reverse for ascending y
            ys, u, v, valid, interp = ys[::-1], u[::-1], v[::-1], valid[::-1], interp[::-1]
        if x is not None and (xs.shape != x.shape or not np.allclose(xs, x) or not np.allclose(ys, y)):
            raise InputError(f"{where}: frame {k} has a different grid from frame 0")
        x, y = xs, ys
        U.append(u * vf)
        V.append(v * vf)
        M.append(valid)
        I.append(interp)
        t = fr.attributes.get("AcqTimeSeries") if hasattr(fr, "attributes") else None
        times.append(_davis_time(t))
    if x is None:
        raise InputError(f"{where}: no frame in the file")
    t = np.array(times) if all(tt is not None for tt in times) else None
    return _finish(x, y, np.stack(U), np.stack(V), np.stack(M), t, where,
                   {"format": "davis-vc7", "tool": "DaVis", "length_unit": lu, "velocity_unit": vu},
                   interpolated=np.stack(I), accept_interpolated=accept_interpolated)


def _davis_time(attr):
    """Seconds from DaVis's 'AcqTimeSeries' attribute ('12345 us' or a number in us), or None."""
    if attr is None:
        return None
    text = attr.decode(errors="replace") if isinstance(attr, bytes) else str(attr)
    toks = text.replace("\x00", "").split()
    if not toks:
        return None
    try:
        val = float(toks[0])
    except ValueError:
        return None
    unit = toks[1] if len(toks) > 1 else "us"
    return val * {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}.get(unit, 1e-6)
