"""PIVlab exports: ASCII files, ``.mat`` exports and saved sessions.

* ASCII (File > Export > ASCII): optional info lines (``PIVlab by W.Th. & E.J.S., ASCII chart
  output - ...``, ``FRAME: 1, filenames: ..., conversion factor xy (px -> m): ..., ...``),
  an optional header ``x [m],y [m],u [m/s],v [m/s],Vector type [-],vorticity [1/s],...``
  (pixel units ``[px]``, ``[px/frame]``; older versions without the vector type column),
  comma separated by default, CRLF line ends; masked vectors are NaN. Headerless files:
  x y u v, then the vector type if there are more columns; their units must be given.
* ``.mat`` export, "all frames": cell arrays (one cell per frame) x, y, u_original,
  v_original, typevector_original, u_filtered, ..., u_smoothed, v_smoothed, and a ``units``
  string ``'[m] respectively [m/s]'``; "current frame": the same names as matrices. Empty
  stages (not computed in the GUI) are empty arrays.
* Session (File > Save session, MATLAB v7.3 = HDF5): ``resultslist`` (rows 1-5 x, y, u, v,
  typevector in image pixels; 7-9 the filtered u, v, typevector; 10-11 the smoothed u, v;
  one column per frame) with the calibration ``calxy`` [m/px] and ``calu`` / ``calv``
  [(m/s)/(px/frame)], and where the session has them the axis directions ``x_axis_direction`` (1
  right, 2 left), ``y_axis_direction`` (1 down, 2 up), the origin ``offset_x_true``,
  ``offset_y_true`` [m] and ``size_of_the_image`` [px]; read in the frame PIVlab's exports of
  the session hold: x = (x_px, or width - x_px) calxy - offset_x_true, likewise y, u and v
  signed by the directions. Its y convention is the session's own.

Vector type: 0 masked (invalid), 1 valid, 2 filtered = interpolated (excluded unless
``accept_interpolated``). PIVlab's coordinates are the image's, y pointing down, unless the
y axis was set to point up in its calibration.
"""

from __future__ import annotations

import re

import numpy as np

from jaxsph.analysis.piv.field import Calibration, PIVField, _finish, _regular_axes_from_mesh, length_factor, \
    velocity_factor
from jaxsph.analysis.piv.text import _read_table, _resolve_columns, table_field, validity_columns
from jaxsph.errors import InputError

__all__ = ["read_pivlab_ascii", "pivlab_mat_field", "pivlab_session_field", "STAGES"]

STAGES = ("original", "filtered", "smoothed")


def _calibration_from_info(info):
    """PIVlab info line: 'conversion factor xy (px -> m): 1, conversion factor uv ...'."""
    meta = {}
    for ln in info:
        m = re.search(r"conversion factor xy \(px -> m\):\s*([0-9.eE+-]+)", ln)
        if m:
            meta["pivlab_calxy"] = float(m.group(1))
        m = re.search(r"conversion factor uv \(px/frame -> m/s\):\s*([0-9.eE+-]+)", ln)
        if m:
            meta["pivlab_caluv"] = float(m.group(1))
    return meta


def read_pivlab_ascii(path, *, length_unit=None, velocity_unit=None, m_per_px=None, dt_frame=None, fps=None,
                      accept_interpolated=False) -> PIVField:
    """Read one PIVlab ASCII frame (layout above), in SI units, y as in the file."""
    where = str(path)
    t = _read_table(path)
    ncol = t.data.shape[1]
    positional = {n: ("x", "y", "u", "v") + (("typevector",) if n > 4 else ()) for n in range(4, 40)}
    col = _resolve_columns(t.names, ncol, None, ["x", "y", "u", "v"], ["typevector"], where, positional)
    if t.names is None and ncol > 4:
        col["typevector"] = 4
    valid, interp = validity_columns(t.data, col, where)
    meta = {"format": "pivlab", "tool": "PIVlab", **_calibration_from_info(t.info)}
    return table_field(t, col, where, length_unit=length_unit, velocity_unit=velocity_unit,
                       cal=Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps), valid=valid,
                       interpolated=interp, accept_interpolated=accept_interpolated, meta=meta)


def _frames(val):
    """A MATLAB variable as a list of 2-D frames (None for an empty cell or matrix)."""
    if isinstance(val, np.ndarray) and val.dtype == object:
        return [None if c is None or np.size(c) == 0 else np.asarray(c, float) for c in val.reshape(-1, order="F")]
    a = np.asarray(val)
    if a.size == 0:
        return [None]
    if a.dtype.kind not in "fiu":
        return [None]
    return [a.astype(float)] if a.ndim == 2 else [a[:, :, k].astype(float) for k in range(a.shape[2])]


def _stack(where, xs, ys, us, vs, tvs, lf, vf, frames, meta, accept_interpolated, times=None):
    """Frames of matrices (image row order) -> PIVField with y ascending as in the file."""
    idx = [k for k in range(len(us)) if us[k] is not None and vs[k] is not None]
    if frames is not None:
        bad = [k for k in frames if k not in idx]
        if bad:
            raise InputError(f"{where}: frames {bad} not available; frames with data: {idx}")
        idx = list(frames)
    if not idx:
        raise InputError(f"{where}: no frame with velocity data")
    k0 = idx[0]
    if xs[k0] is None or ys[k0] is None:
        raise InputError(f"{where}: frame {k0}: x / y empty")
    gx, gy, flip = _regular_axes_from_mesh(xs[k0], ys[k0], where)
    U, V, M, I = [], [], [], []
    for k in idx:
        if xs[k] is None or np.shape(xs[k]) != np.shape(xs[k0]) or not np.allclose(xs[k], xs[k0]) \
                or not np.allclose(ys[k], ys[k0]):
            raise InputError(f"{where}: frame {k} has a different grid from frame {k0}")
        uk, vk = us[k], vs[k]
        if uk.shape != np.shape(xs[k]) or vk.shape != uk.shape:
            raise InputError(f"{where}: frame {k}: u {uk.shape} / v {vk.shape} do not match x {np.shape(xs[k])}")
        ok, it = np.ones(uk.shape, bool), np.zeros(uk.shape, bool)
        if tvs[k] is not None:
            tv = np.asarray(tvs[k])
            if tv.shape != uk.shape:
                raise InputError(f"{where}: frame {k}: typevector {tv.shape} does not match u {uk.shape}")
            ok, it = tv != 0, tv == 2
        if flip:
            uk, vk, ok, it = uk[::-1], vk[::-1], ok[::-1], it[::-1]
        U.append(uk * vf)
        V.append(vk * vf)
        M.append(ok)
        I.append(it)
    meta = dict(meta, frames=idx)
    return _finish(gx * lf, gy * lf, np.stack(U), np.stack(V), np.stack(M), times, where, meta,
                   interpolated=np.stack(I), accept_interpolated=accept_interpolated)


def _choose_stage(where, stage, present):
    if stage not in ("auto", *STAGES):
        raise InputError(f"{where}: stage {stage!r} unknown; allowed: auto, {', '.join(STAGES)}")
    if stage == "auto":
        stage = next((s for s in ("smoothed", "filtered", "original") if present(s)), None)
        if stage is None:
            raise InputError(f"{where}: PIVlab file holds no velocity (u_original, u_filtered and u_smoothed empty)")
    elif not present(stage):
        raise InputError(f"{where}: PIVlab stage {stage!r} holds no data; stages with data: "
                         f"{', '.join(s for s in STAGES if present(s)) or 'none'}")
    return stage


def pivlab_mat_field(where, vars_, *, stage="auto", frames=None, length_unit=None, velocity_unit=None,
                     cal: Calibration, accept_interpolated=False, meta=None) -> PIVField:
    """The PIVField of a PIVlab .mat export ("all frames" cells or "current frame" matrices)."""
    names = {"original": ("u_original", "v_original", "typevector_original"),
             "filtered": ("u_filtered", "v_filtered", "typevector_filtered"),
             "smoothed": ("u_smoothed", "v_smoothed", "typevector_filtered")}

    def present(s):
        un = names[s][0]
        return un in vars_ and any(c is not None for c in _frames(vars_[un]))

    stage = _choose_stage(where, stage, present)
    un, vn, tn = names[stage]
    units = vars_.get("units")
    if isinstance(units, str) and length_unit is None and velocity_unit is None:
        found = re.findall(r"\[([^\]]+)\]", units)
        if len(found) == 2:
            length_unit, velocity_unit = found
    if length_unit is None or velocity_unit is None:
        raise InputError(f"{where}: PIVlab file states no units (no 'units' variable); pass length_unit= "
                         f"and velocity_unit= (e.g. 'px' and 'px/frame')")
    lf, vf = length_factor(length_unit, cal, where), velocity_factor(velocity_unit, cal, where)
    us, vs = _frames(vars_[un]), _frames(vars_[vn])
    tvs = _frames(vars_[tn]) if tn in vars_ else [None] * len(us)
    if len(tvs) != len(us):
        tvs = [None] * len(us)
    xs, ys = _frames(vars_["x"]), _frames(vars_["y"])
    if len(xs) == 1 and len(us) > 1:
        xs, ys = xs * len(us), ys * len(us)
    if not (len(xs) == len(ys) == len(us) == len(vs)):
        raise InputError(f"{where}: frame counts differ (x {len(xs)}, y {len(ys)}, u {len(us)}, v {len(vs)})")
    meta = dict(meta or {}, tool="PIVlab", pivlab_stage=stage, length_unit=length_unit, velocity_unit=velocity_unit)
    return _stack(where, xs, ys, us, vs, tvs, lf, vf, frames, meta, accept_interpolated)


def pivlab_session_field(where, vars_, *, stage="auto", frames=None, cal: Calibration, accept_interpolated=False,
                         meta=None) -> PIVField:
    """The PIVField of a PIVlab session (``resultslist`` and its calibration), SI units."""
    rl = vars_["resultslist"]
    if not (isinstance(rl, np.ndarray) and rl.dtype == object and rl.ndim == 2 and rl.shape[0] >= 5):
        raise InputError(f"{where}: resultslist is not a cell array with rows x, y, u, v, typevector "
                         f"(shape {np.shape(rl)})")
    nrow = rl.shape[0]

    def row(i):  # 1-based MATLAB row -> frames
        if i > nrow:
            return [None] * rl.shape[1]
        return [None if c is None or np.size(c) == 0 else np.asarray(c, float) for c in rl[i - 1]]

    rows = {"original": (3, 4, 5), "filtered": (7, 8, 9), "smoothed": (10, 11, 9)}

    def present(s):
        return any(c is not None for c in row(rows[s][0]))

    stage = _choose_stage(where, stage, present)
    ur, vr, tr = rows[stage]

    def scalar(name, default):
        val = vars_.get(name)
        if val is None or np.size(val) != 1:
            return default
        return float(np.asarray(val, float).reshape(-1)[0])

    calxy, calu = scalar("calxy", 1.0), scalar("calu", 1.0)
    calv = scalar("calv", calu)
    if calxy <= 0 or calu == 0 or calv == 0:
        raise InputError(f"{where}: calibration calxy={calxy}, calu={calu}, calv={calv}; expected calxy > 0 "
                         f"and nonzero calu, calv")
    calibrated = not (calxy == 1.0 and abs(calu) == 1.0)  # else pixel units, scaled here
    if calibrated:  # u and v scaled separately; one velocity unit (m/s) for both
        lu, vu, lf, vf = "m", "m/s", 1.0, 1.0
    else:
        lu, vu = "px", "px/frame"
        lf, vf = length_factor(lu, cal, where), velocity_factor(vu, cal, where)
    # PIVlab's calibrated frame, the one its exports hold: x = (x_px, or width - x_px when its x axis
    # points left) calxy - offset_x_true, y likewise (height - y_px when y points up), u and v signed
    # by the axis directions. Sessions saved before these settings existed hold none of them.
    xdir, ydir = scalar("x_axis_direction", 1.0), scalar("y_axis_direction", 1.0)
    if xdir not in (1.0, 2.0) or ydir not in (1.0, 2.0):
        raise InputError(f"{where}: x_axis_direction = {xdir:g}, y_axis_direction = {ydir:g}; expected 1 or 2 "
                         f"(x right / left, y down / up)")
    size = np.asarray(vars_.get("size_of_the_image", np.zeros(0)), float).reshape(-1)
    if (xdir == 2.0 or ydir == 2.0) and size.size < 2:
        raise InputError(f"{where}: an axis of the calibration points left or up, but size_of_the_image "
                         f"(the image's height and width in px) is missing")
    height, width = (size[0], size[1]) if size.size >= 2 else (0.0, 0.0)
    sx, sy = (-1.0 if xdir == 2.0 else 1.0), (-1.0 if ydir == 2.0 else 1.0)
    scale = calxy if calibrated else 1.0

    def axis(frames_, sign, extent, offset):
        return [None if a is None else (a if sign > 0 else extent - a) * scale - offset for a in frames_]

    def scaled(frames_, factor):
        return [None if a is None else a * factor for a in frames_]

    xs = axis(row(1), sx, width, scalar("offset_x_true", 0.0))
    ys = axis(row(2), sy, height, scalar("offset_y_true", 0.0))
    us, vs, tvs = scaled(row(ur), abs(calu) * sx), scaled(row(vr), abs(calv) * sy), row(tr)
    if sx < 0:  # columns turned so that x ascends
        xs, ys, us, vs, tvs = ([None if a is None else a[:, ::-1] for a in fr] for fr in (xs, ys, us, vs, tvs))
    meta = dict(meta or {}, tool="PIVlab", pivlab_stage=stage, length_unit=lu, velocity_unit=vu,
                pivlab_calxy=calxy, pivlab_calu=calu, pivlab_axes=f"x {'left' if sx < 0 else 'right'}, "
                                                                 f"y {'up' if sy < 0 else 'down'}",
                # the session's own frame: turned like an image (y down) unless exactly one axis is reversed
                file_y_axis="down" if sx == sy else "up")
    return _stack(where, xs, ys, us, vs, tvs, lf, vf, frames, meta, accept_interpolated)
