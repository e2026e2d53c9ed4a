"""PIV input: readers for the files experimentalists have, in SI units.

Every reader returns a ``PIVField`` (a vector field on a regular grid, possibly a time
series) or a ``RadialProfile`` (an azimuthal velocity profile V(r)), both made of numpy
arrays in SI units (m, m/s, s).

Containers
----------
``PIVField``: ``x`` (nx,) and ``y`` (ny,) grid axes [m], ascending; ``u``, ``v``
(T, ny, nx) velocity components [m/s]; ``mask`` (T, ny, nx) bool, **True = valid**;
``times`` (T,) [s] or None; ``source`` (file name) and ``meta`` (dict of what the file
said: tool, units, calibration). Invalid vectors (masked, flagged or NaN in the file) have
``mask == False`` and NaN in ``u``/``v``: they are excluded from fits, never zeroed.

``RadialProfile``: ``r`` (n,) [m], ``V`` (n,) azimuthal velocity [m/s], ``sigma`` (n,)
one-standard-deviation uncertainty of V [m/s] or None, ``source``, ``meta``.

Formats
-------
* Plain text / CSV (``read_text``): OpenPIV ``tools.save`` output (``# x y u v flags
  mask``, tab separated; older files have five columns ``x y u v mask``; flags > 0 and
  mask != 0 mark invalid vectors) and PIVlab ASCII export (two optional info lines, then a
  header such as ``x [m],y [m],u [m/s],v [m/s],vorticity [1/s],...``; masked vectors are
  NaN). The delimiter (comma, semicolon, tab, whitespace) is detected. Columns are found
  by header name (x, y, u/vx, v/vy, flags/flag, mask, valid) or given explicitly as
  ``columns={"x": 0, "y": 1, "u": "Vx", ...}`` (name or 0-based index). Units in square
  brackets in the header (``x [mm]``) are used unless given as arguments.
* MATLAB ``.mat`` (``read_mat``): PIVlab "all frames" export (cell arrays ``x``, ``y``,
  ``u_original``/``u_filtered``/``u_smoothed``, the same for v, ``typevector_*`` with 0 =
  masked, 1 = regular, 2 = filtered/replaced, and a ``units`` string such as
  ``'[m] respectively [m/s]'``) and MatPIV (matrices ``x``, ``y``, ``u``, ``v``; 3-D
  ``u``/``v`` are read as MATLAB-order (ny, nx, T)). Version-5 files are read with
  ``scipy.io.loadmat``, version 7.3 (HDF5) files with h5py.
* jaxsph PIV HDF5 (``read_hdf5`` / ``write_hdf5``), layout version 1::

      /            attrs: format = "jaxsph-piv", version = 1, source (str, optional)
      /x           (nx,)       float64, attr units (a length unit, "m" when written here)
      /y           (ny,)       float64, attr units
      /t           (T,)        float64, attr units (a time unit, "s"), optional
      /u, /v       (T, ny, nx) float64, attr units (a velocity unit, "m/s")
      /valid       (T, ny, nx) uint8, 1 = valid, optional (default: finite u and v)

  ``x`` and ``y`` are cell-centre coordinates of a regular grid, y varies along axis 1.
* Radial profile text/CSV (``read_profile`` / ``write_profile``): columns ``r``, ``V``
  (also ``v_theta``, ``vtheta``, ``v``), optional ``sigma`` (also ``err``, ``std``).

Units
-----
Lengths: m, cm, mm, um (also µm, micron), px (needs ``m_per_px``). Velocities: m/s, cm/s,
mm/s, um/s, px/frame (needs ``m_per_px`` and ``dt_frame`` or ``fps``), px/s, m/frame.
Times: s, ms, frame. Anything else is an ``InputError``.

All malformed input raises ``jaxsph.errors.InputError`` with one line naming the file, the
culprit and what is allowed.
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path
from typing import NamedTuple, Optional

import numpy as np

from jaxsph.errors import InputError

__all__ = [
    "PIVField", "RadialProfile", "Calibration", "read_text", "read_mat", "read_hdf5",
    "write_hdf5", "read_profile", "write_profile", "read_field", "time_average",
    "LENGTH_UNITS", "VELOCITY_UNITS", "TIME_UNITS",
]

HDF5_FORMAT = "jaxsph-piv"
HDF5_VERSION = 1


# --------------------------------------------------------------------------- containers

class PIVField(NamedTuple):
    """A (time series of) 2-D vector field(s) on a regular grid, SI units.

    x: (nx,) [m] ascending; y: (ny,) [m] ascending; u, v: (T, ny, nx) [m/s] (NaN where
    invalid); mask: (T, ny, nx) bool, True = valid; times: (T,) [s] or None.
    """

    x: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    mask: np.ndarray
    times: Optional[np.ndarray]
    source: str
    meta: dict

    @property
    def n_frames(self) -> int:
        return self.u.shape[0]

    @property
    def shape(self) -> tuple:
        return self.u.shape[1:]

    def grid(self):
        """(X, Y) meshgrid of cell centres, each (ny, nx) [m]."""
        return np.meshgrid(self.x, self.y, indexing="xy")


class RadialProfile(NamedTuple):
    """Azimuthal velocity profile V(r): r [m], V [m/s], sigma [m/s] or None."""

    r: np.ndarray
    V: np.ndarray
    sigma: Optional[np.ndarray]
    source: str
    meta: dict


@dataclasses.dataclass(frozen=True)
class Calibration:
    """Pixel/frame calibration of a PIV recording.

    m_per_px: image scale [m/px]; dt_frame: time between the two frames of a PIV pair
    [s] (or give fps, frames per second, dt_frame = 1/fps).
    """

    m_per_px: Optional[float] = None
    dt_frame: Optional[float] = None
    fps: Optional[float] = None

    def frame_seconds(self, where: str) -> float:
        if self.dt_frame is not None and self.fps is not None:
            if not np.isclose(self.dt_frame, 1.0 / self.fps, rtol=1e-9):
                raise InputError(f"{where}: dt_frame={self.dt_frame} and fps={self.fps} disagree; give one of them")
        if self.dt_frame is not None:
            if not self.dt_frame > 0:
                raise InputError(f"{where}: dt_frame must be > 0 s, got {self.dt_frame}")
            return float(self.dt_frame)
        if self.fps is not None:
            if not self.fps > 0:
                raise InputError(f"{where}: fps must be > 0, got {self.fps}")
            return 1.0 / float(self.fps)
        raise InputError(f"{where}: unit in frames needs dt_frame [s] or fps [1/s]")

    def metres_per_px(self, where: str) -> float:
        if self.m_per_px is None:
            raise InputError(f"{where}: unit in px needs m_per_px [m/px]")
        if not self.m_per_px > 0:
            raise InputError(f"{where}: m_per_px must be > 0, got {self.m_per_px}")
        return float(self.m_per_px)


# --------------------------------------------------------------------------- units

LENGTH_UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "um": 1e-6, "px": None}
VELOCITY_UNITS = {"m/s": 1.0, "cm/s": 1e-2, "mm/s": 1e-3, "um/s": 1e-6,
                  "px/frame": None, "px/s": None, "m/frame": None}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "frame": None}

_ALIASES = {"µm": "um", "μm": "um", "micron": "um", "microns": "um", "meter": "m",
            "metre": "m", "pixel": "px", "pixels": "px", "pix": "px", "sec": "s"}


def _norm_unit(unit: str) -> str:
    u = str(unit).strip().strip("[]()").strip().lower().replace(" ", "")
    u = u.replace("µ", "u").replace("μ", "u")
    for a, b in (("/sec", "/s"), ("pixel", "px"), ("pix", "px"), ("pxs", "px")):
        u = u.replace(a, b)
    return _ALIASES.get(u, u)


def length_factor(unit: str, cal: Calibration, where: str) -> float:
    """Factor converting a length in ``unit`` to metres."""
    u = _norm_unit(unit)
    if u not in LENGTH_UNITS:
        raise InputError(f"{where}: unknown length unit {unit!r}; allowed: {', '.join(LENGTH_UNITS)}")
    return cal.metres_per_px(where) if u == "px" else LENGTH_UNITS[u]


def velocity_factor(unit: str, cal: Calibration, where: str) -> float:
    """Factor converting a velocity in ``unit`` to m/s."""
    u = _norm_unit(unit)
    if u not in VELOCITY_UNITS:
        raise InputError(f"{where}: unknown velocity unit {unit!r}; allowed: {', '.join(VELOCITY_UNITS)}")
    if u == "px/frame":
        return cal.metres_per_px(where) / cal.frame_seconds(where)
    if u == "px/s":
        return cal.metres_per_px(where)
    if u == "m/frame":
        return 1.0 / cal.frame_seconds(where)
    return VELOCITY_UNITS[u]


def time_factor(unit: str, cal: Calibration, where: str) -> float:
    """Factor converting a time in ``unit`` to seconds."""
    u = _norm_unit(unit)
    if u not in TIME_UNITS:
        raise InputError(f"{where}: unknown time unit {unit!r}; allowed: {', '.join(TIME_UNITS)}")
    return cal.frame_seconds(where) if u == "frame" else TIME_UNITS[u]


# --------------------------------------------------------------------------- grids

def _axis_from_points(vals: np.ndarray, where: str, name: str, rtol: float = 0.02):
    """Unique, regularly spaced axis values of scattered coordinates, and each point's index.

    Coordinates written as text carry ~5 significant digits, so values closer than
    1e-4 of the extent are taken as equal and the spacing must be uniform within ``rtol``.
    """
    order = np.argsort(vals, kind="stable")
    s = vals[order]
    extent = s[-1] - s[0]
    if extent == 0:
        return np.array([s[0]]), np.zeros(vals.shape, int)
    tol = 1e-4 * extent
    new = np.concatenate([[True], np.diff(s) > tol])
    cluster = np.cumsum(new) - 1
    centres = np.bincount(cluster, weights=s) / np.bincount(cluster)
    if centres.size > 1:
        d = np.diff(centres)
        if np.any(np.abs(d - d.mean()) > rtol * d.mean()):
            raise InputError(f"{where}: {name} values do not form a regular grid "
                             f"(spacing {d.min():.4g}..{d.max():.4g}); a regular PIV grid is required")
    idx = np.empty(vals.shape, int)
    idx[order] = cluster
    return centres, idx


def _grid_points(x, y, cols: dict, where: str):
    """Scattered (x, y, values...) -> regular axes and (ny, nx) arrays for each value."""
    gx, ix = _axis_from_points(x, where, "x")
    gy, iy = _axis_from_points(y, where, "y")
    nx, ny = gx.size, gy.size
    if x.size != nx * ny:
        raise InputError(f"{where}: {x.size} vectors do not fill the {nx} x {ny} grid their "
                         f"x and y values span; every grid point needs one row")
    flat = iy * nx + ix
    if np.unique(flat).size != flat.size:
        raise InputError(f"{where}: duplicate (x, y) grid points; each grid point must appear once")
    out = {}
    for k, val in cols.items():
        a = np.full(nx * ny, np.nan if val.dtype.kind == "f" else 0, dtype=val.dtype)
        a[flat] = val
        out[k] = a.reshape(ny, nx)
    return gx, gy, out


def _regular_axes_from_mesh(X, Y, where: str):
    """Axes of a meshgrid pair (ny, nx) (either orientation of y), checked regular.

    Returns (x (nx,), y (ny,), flip_y) with y ascending; flip_y says the rows must be
    reversed to match.
    """
    X = np.asarray(X, float)
    Y = np.asarray(Y, float)
    if X.ndim == 1 and Y.ndim == 1:
        X, Y = np.meshgrid(X, Y)
    if X.shape != Y.shape or X.ndim != 2:
        raise InputError(f"{where}: x {X.shape} and y {Y.shape} are not matching 2-D grids")
    xa, ya = X[0, :], Y[:, 0]
    if not (np.allclose(X, xa[None, :], rtol=0, atol=1e-6 * (np.ptp(X) + 1e-300))
            and np.allclose(Y, ya[:, None], rtol=0, atol=1e-6 * (np.ptp(Y) + 1e-300))):
        raise InputError(f"{where}: x/y are not a meshgrid (x must vary along columns, y along rows)")
    flip_x = xa.size > 1 and xa[1] < xa[0]
    if flip_x:
        raise InputError(f"{where}: x decreases along columns; expected ascending x")
    flip_y = ya.size > 1 and ya[1] < ya[0]
    if flip_y:
        ya = ya[::-1]
    for name, a in (("x", xa), ("y", ya)):
        if a.size > 1:
            d = np.diff(a)
            if np.any(d <= 0) or np.any(np.abs(d - d.mean()) > 0.02 * d.mean()):
                raise InputError(f"{where}: {name} values do not form a regular grid; a regular PIV grid is required")
    return xa.copy(), ya.copy(), flip_y


def _finish(x, y, u, v, valid, times, where, meta) -> PIVField:
    u = np.asarray(u, float)
    v = np.asarray(v, float)
    if u.ndim == 2:
        u, v = u[None], v[None]
        valid = None if valid is None else np.asarray(valid)[None]
    if u.shape != v.shape or u.shape[1:] != (y.size, x.size):
        raise InputError(f"{where}: u {u.shape} and v {v.shape} do not match the grid "
                         f"(ny, nx) = ({y.size}, {x.size})")
    ok = np.isfinite(u) & np.isfinite(v)
    if valid is not None:
        valid = np.asarray(valid)
        if valid.shape != u.shape:
            raise InputError(f"{where}: validity mask {valid.shape} does not match u {u.shape}")
        ok &= valid.astype(bool)
    if not ok.any():
        raise InputError(f"{where}: no valid vector (all NaN, masked or flagged)")
    u = np.where(ok, u, np.nan)
    v = np.where(ok, v, np.nan)
    if times is not None:
        times = np.asarray(times, float).reshape(-1)
        if times.size != u.shape[0]:
            raise InputError(f"{where}: {times.size} times for {u.shape[0]} frames")
    return PIVField(x=np.asarray(x, float), y=np.asarray(y, float), u=u, v=v, mask=ok,
                    times=times, source=str(where), meta=dict(meta))


# --------------------------------------------------------------------------- text

_ROLE_NAMES = {
    "x": ("x",), "y": ("y",), "u": ("u", "vx", "ux", "u_x"), "v": ("v", "vy", "uy", "u_y"),
    "flags": ("flags", "flag"), "mask": ("mask",), "valid": ("valid", "typevector"),
    "r": ("r", "radius", "distance"), "V": ("v", "v_theta", "vtheta", "vphi", "u_theta", "speed"),
    "sigma": ("sigma", "err", "error", "std", "sd", "stderr", "dv"),
}
_HEADER_TOKEN = re.compile(r"^\s*([^\[\(]*?)\s*(?:[\[\(]\s*([^\]\)]*)\s*[\]\)])?\s*$")


def _detect_delimiter(line: str):
    for d in (",", ";", "\t"):
        if d in line:
            return d
    return None  # whitespace


def _split(line: str, delim):
    parts = line.split(delim) if delim else line.split()
    return [p.strip() for p in parts]


def _is_number(tok: str) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return tok.lower() in ("nan", "inf", "-inf")


def _read_table(path, delimiter=None):
    """Read a text table: header names (or None), unit per column, float data, metadata lines."""
    where = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8", errors="strict")
    except FileNotFoundError:
        raise InputError(f"{where}: file not found") from None
    except UnicodeDecodeError:
        raise InputError(f"{where}: not a text file (undecodable bytes); expected a CSV/text table") from None
    lines = [ln.rstrip("\r\n") for ln in text.splitlines()]
    lines = [ln for ln in lines if ln.strip()]
    first_data = None
    for i, ln in enumerate(lines):
        body = ln.lstrip()
        if body.startswith("#") or body.startswith("%"):
            continue
        d = delimiter if delimiter is not None else _detect_delimiter(body)
        toks = _split(body, d)
        if toks and all(_is_number(t) for t in toks):
            first_data = i
            break
    if first_data is None:
        raise InputError(f"{where}: no numeric rows; expected a table of numbers")
    delim = delimiter if delimiter is not None else _detect_delimiter(lines[first_data])
    names = units = None
    info = lines[:first_data]
    if info:
        head = info[-1].lstrip().lstrip("#%").strip()
        toks = _split(head, delim)
        ncol = len(_split(lines[first_data], delim))
        if len(toks) == ncol:
            names, units = [], []
            for t in toks:
                m = _HEADER_TOKEN.match(t)
                names.append((m.group(1) if m else t).strip().lower())
                units.append(m.group(2) if m and m.group(2) else None)
            info = info[:-1]
    rows = []
    for k, ln in enumerate(lines[first_data:], start=first_data):
        toks = _split(ln.strip(), delim)
        if not all(_is_number(t) for t in toks):
            raise InputError(f"{where}: line {k + 1} is not numeric: {ln.strip()[:60]!r}")
        rows.append([float(t) for t in toks])
    widths = {len(r) for r in rows}
    if len(widths) != 1:
        raise InputError(f"{where}: rows have different numbers of columns {sorted(widths)}")
    return names, units, np.asarray(rows, float), info


def _resolve_columns(names, ncol, columns, roles_required, roles_optional, where, positional):
    """Map roles -> column index from explicit ``columns``, header names, or position."""
    out = {}
    columns = dict(columns or {})
    for role in columns:
        if role not in roles_required + roles_optional:
            raise InputError(f"{where}: unknown column role {role!r}; allowed: "
                             f"{', '.join(roles_required + roles_optional)}")
    for role, spec in columns.items():
        if isinstance(spec, (int, np.integer)):
            if not 0 <= spec < ncol:
                raise InputError(f"{where}: column {role}={spec} out of range (file has {ncol} columns)")
            out[role] = int(spec)
        else:
            if names is None or str(spec).lower() not in names:
                raise InputError(f"{where}: column {spec!r} for {role} not in header {names}")
            out[role] = names.index(str(spec).lower())
    if names is not None:
        for role in roles_required + roles_optional:
            if role in out:
                continue
            for alias in _ROLE_NAMES[role]:
                if alias in names and names.index(alias) not in out.values():
                    out[role] = names.index(alias)
                    break
    elif not all(r in out for r in roles_required):
        pos = positional.get(ncol)
        if pos is None:
            raise InputError(f"{where}: no header and {ncol} columns; name them with columns="
                             f"{{'{roles_required[0]}': 0, ...}} (allowed roles: "
                             f"{', '.join(roles_required + roles_optional)})")
        for i, role in enumerate(pos):
            out.setdefault(role, i)
    missing = [r for r in roles_required if r not in out]
    if missing:
        raise InputError(f"{where}: missing column(s) {', '.join(missing)}; header has {names}; "
                         f"pass columns={{'{missing[0]}': <name or index>}}")
    return out


def _pick_unit(given, header_units, idxs, where, kind):
    """Unit of a group of columns: the argument if given, else the header's (must agree)."""
    found = {header_units[i] for i in idxs if header_units and header_units[i]}
    if len(found) > 1:
        raise InputError(f"{where}: {kind} columns have different units {sorted(found)}")
    hdr = found.pop() if found else None
    if given is not None:
        if hdr is not None and _norm_unit(hdr) != _norm_unit(given):
            raise InputError(f"{where}: {kind} unit {given!r} given but header says {hdr!r}")
        return given
    if hdr is None:
        raise InputError(f"{where}: {kind} unit not in the header; pass it (e.g. "
                         f"{'length_unit=' + repr('mm') if kind == 'length' else 'velocity_unit=' + repr('mm/s')})")
    return hdr


def _pivlab_calibration_from_info(info):
    """PIVlab info line: 'conversion factor xy (px -> m): 1, conversion factor uv ...'."""
    meta = {}
    for ln in info:
        if "PIVlab" in ln:
            meta["tool"] = "PIVlab"
        m = re.search(r"conversion factor xy \(px -> m\):\s*([0-9.eE+-]+)", ln)
        if m:
            meta["pivlab_calxy"] = float(m.group(1))
        m = re.search(r"conversion factor uv \(px/frame -> m/s\):\s*([0-9.eE+-]+)", ln)
        if m:
            meta["pivlab_caluv"] = float(m.group(1))
    return meta


def read_text(path, *, columns=None, delimiter=None, length_unit=None, velocity_unit=None,
              m_per_px=None, dt_frame=None, fps=None, accept_interpolated=False) -> PIVField:
    """Read one PIV frame from an OpenPIV / PIVlab / generic text or CSV file.

    columns: optional {role: header name or 0-based index}, roles x, y, u, v, flags, mask,
    valid. flags > 0 (OpenPIV: 1 invalid, 2 interpolated; ``accept_interpolated`` keeps 2)
    and mask != 0 mark invalid vectors; valid == 0 marks invalid vectors.
    length_unit / velocity_unit: override or supply the units (see module docstring);
    px-based units need m_per_px [m/px] and dt_frame [s] or fps.
    """
    where = str(path)
    cal = Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps)
    names, hunits, data, info = _read_table(path, delimiter)
    positional = {4: ("x", "y", "u", "v"), 5: ("x", "y", "u", "v", "mask"),
                  6: ("x", "y", "u", "v", "flags", "mask")}
    col = _resolve_columns(names, data.shape[1], columns, ["x", "y", "u", "v"],
                           ["flags", "mask", "valid"], where, positional)
    meta = _pivlab_calibration_from_info(info)
    if names and "flags" in names and "mask" in names:
        meta.setdefault("tool", "OpenPIV")
    lu = _pick_unit(length_unit, hunits, [col["x"], col["y"]], where, "length")
    vu = _pick_unit(velocity_unit, hunits, [col["u"], col["v"]], where, "velocity")
    lf, vf = length_factor(lu, cal, where), velocity_factor(vu, cal, where)
    valid = np.ones(data.shape[0], bool)
    if "flags" in col:
        f = data[:, col["flags"]]
        valid &= (f == 0) | (accept_interpolated & (f == 2))
    if "mask" in col:
        valid &= data[:, col["mask"]] == 0
    if "valid" in col:
        valid &= data[:, col["valid"]] != 0
    x, y = data[:, col["x"]] * lf, data[:, col["y"]] * lf
    gx, gy, g = _grid_points(x, y, {"u": data[:, col["u"]] * vf, "v": data[:, col["v"]] * vf,
                                    "valid": valid}, where)
    meta.update(length_unit=lu, velocity_unit=vu, format="text")
    return _finish(gx, gy, g["u"], g["v"], g["valid"], None, where, meta)


# --------------------------------------------------------------------------- MATLAB

def _h5_matlab_value(f, obj):
    """Convert one MATLAB v7.3 (HDF5) dataset to numpy / str / list (cells), MATLAB order."""
    import h5py

    cls = obj.attrs.get("MATLAB_class", b"")
    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
    if isinstance(obj, h5py.Group):
        return {k: _h5_matlab_value(f, obj[k]) for k in obj}
    if obj.attrs.get("MATLAB_empty", 0):
        return [] if cls == "cell" else np.zeros((0, 0))
    data = obj[()]
    if cls == "cell" or data.dtype == h5py.ref_dtype:
        # stored transposed: MATLAB (n, 1) cell -> HDF5 (1, n); column-major flattening
        refs = np.asarray(data).T
        return [_h5_matlab_value(f, f[r]) for r in refs.reshape(-1, order="F")]
    if cls == "char":
        return "".join(chr(c) for c in np.asarray(data).T.reshape(-1, order="F"))
    return np.asarray(data).T


def _load_mat(path):
    """All variables of a .mat file as {name: ndarray | str | list-of-cells}."""
    import h5py
    import scipy.io

    where = str(path)
    if not Path(path).exists():
        raise InputError(f"{where}: file not found")
    if h5py.is_hdf5(path):
        try:
            with h5py.File(path, "r") as f:
                return {k: _h5_matlab_value(f, f[k]) for k in f if not k.startswith("#")}, "7.3"
        except (OSError, KeyError, ValueError) as exc:
            raise InputError(f"{where}: corrupt MATLAB v7.3 file ({type(exc).__name__})") from None
    try:
        raw = scipy.io.loadmat(path, squeeze_me=False, struct_as_record=False)
    except Exception as exc:  # scipy raises ValueError, TypeError, MatReadError, ...
        raise InputError(f"{where}: not a readable MATLAB .mat file ({type(exc).__name__}: "
                         f"{str(exc).splitlines()[0][:80] if str(exc) else ''})") from None
    out = {}
    for k, val in raw.items():
        if k.startswith("__"):
            continue
        if isinstance(val, np.ndarray) and val.dtype == object:
            out[k] = [np.asarray(c) if not isinstance(c, str) else c for c in val.reshape(-1, order="F")]
        elif isinstance(val, np.ndarray) and val.dtype.kind == "U":
            out[k] = "".join(val.reshape(-1).tolist())
        else:
            out[k] = np.asarray(val)
    return out, "5"


def _as_frames(val, name, where):
    """A MATLAB variable as a list of 2-D frames (cell arrays or a 2-D / 3-D matrix)."""
    if isinstance(val, list):
        frames = [np.asarray(c, float) if np.size(c) else None for c in val]
        return frames
    a = np.asarray(val)
    if a.dtype.kind not in "fiu":
        raise InputError(f"{where}: variable {name!r} is not numeric (dtype {a.dtype})")
    a = a.astype(float)
    if a.ndim == 2:
        return [a]
    if a.ndim == 3:
        return [a[:, :, k] for k in range(a.shape[2])]
    raise InputError(f"{where}: variable {name!r} has shape {a.shape}; expected 2-D or (ny, nx, T)")


def read_mat(path, *, stage="auto", frames=None, length_unit=None, velocity_unit=None,
             m_per_px=None, dt_frame=None, fps=None, accept_interpolated=True) -> PIVField:
    """Read a PIVlab or MatPIV ``.mat`` file (v5 via scipy.io, v7.3 via h5py).

    stage (PIVlab): "auto" (smoothed if present, else filtered, else original),
    "original", "filtered" or "smoothed". frames: optional list of 0-based frame indices.
    PIVlab typevector 0 (masked) is invalid; 2 (filtered/replaced) is kept unless
    ``accept_interpolated=False``. Units: PIVlab's ``units`` string is used when present;
    MatPIV files carry no units, so length_unit and velocity_unit must be given.
    """
    where = str(path)
    cal = Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps)
    vars_, version = _load_mat(path)
    meta = {"format": f"mat-v{version}"}
    for need in ("x", "y"):
        if need not in vars_:
            raise InputError(f"{where}: variable {need!r} missing; have {sorted(vars_)}; "
                             f"expected PIVlab (x, y, u_original, ...) or MatPIV (x, y, u, v)")
    if "u_original" in vars_ or "u_filtered" in vars_:
        meta["tool"] = "PIVlab"
        stages = {"original": ("u_original", "v_original", "typevector_original"),
                  "filtered": ("u_filtered", "v_filtered", "typevector_filtered"),
                  "smoothed": ("u_smoothed", "v_smoothed", "typevector_filtered")}
        if stage not in ("auto", *stages):
            raise InputError(f"{where}: stage {stage!r} unknown; allowed: auto, {', '.join(stages)}")

        def present(s):
            un = stages[s][0]
            return un in vars_ and any(
                c is not None for c in _as_frames(vars_[un], un, where))

        if stage == "auto":
            stage = next((s for s in ("smoothed", "filtered", "original") if present(s)), None)
            if stage is None:
                raise InputError(f"{where}: PIVlab file has no velocity frames (u_original/u_filtered/u_smoothed all empty)")
        elif not present(stage):
            raise InputError(f"{where}: PIVlab stage {stage!r} has no data; try stage='auto'")
        un, vn, tn = stages[stage]
        meta["pivlab_stage"] = stage
        units = vars_.get("units")
        if isinstance(units, str) and length_unit is None and velocity_unit is None:
            found = re.findall(r"\[([^\]]+)\]", units)
            if len(found) == 2:
                length_unit, velocity_unit = found
        us, vs = _as_frames(vars_[un], un, where), _as_frames(vars_[vn], vn, where)
        ts = _as_frames(vars_[tn], tn, where) if tn in vars_ else [None] * len(us)
    else:
        meta["tool"] = "MatPIV"
        for need in ("u", "v"):
            if need not in vars_:
                raise InputError(f"{where}: variable {need!r} missing; have {sorted(vars_)}")
        us, vs = _as_frames(vars_["u"], "u", where), _as_frames(vars_["v"], "v", where)
        ts = [None] * len(us)
    xs, ys = _as_frames(vars_["x"], "x", where), _as_frames(vars_["y"], "y", where)
    if len(xs) == 1 and len(us) > 1:
        xs, ys = xs * len(us), ys * len(us)
    if not (len(xs) == len(ys) == len(us) == len(vs) == len(ts)):
        raise InputError(f"{where}: frame counts differ (x {len(xs)}, y {len(ys)}, u {len(us)}, v {len(vs)})")
    idx = [k for k in range(len(us)) if us[k] is not None and vs[k] is not None]
    if frames is not None:
        bad = [k for k in frames if k not in idx]
        if bad:
            raise InputError(f"{where}: frames {bad} not available; frames with data: {idx}")
        idx = list(frames)
    if not idx:
        raise InputError(f"{where}: no frame with velocity data")
    if length_unit is None or velocity_unit is None:
        raise InputError(f"{where}: {meta['tool']} file does not state units; pass "
                         f"length_unit= and velocity_unit= (e.g. 'px' and 'px/frame')")
    lf, vf = length_factor(length_unit, cal, where), velocity_factor(velocity_unit, cal, where)
    gx, gy, flip = _regular_axes_from_mesh(xs[idx[0]], ys[idx[0]], where)
    U, Vv, M = [], [], []
    for k in idx:
        if np.shape(xs[k]) != np.shape(xs[idx[0]]) or not np.allclose(xs[k], xs[idx[0]]) \
                or not np.allclose(ys[k], ys[idx[0]]):
            raise InputError(f"{where}: frame {k} has a different grid from frame {idx[0]}")
        uk, vk = np.asarray(us[k], float), np.asarray(vs[k], float)
        if uk.shape != np.shape(xs[k]) or vk.shape != uk.shape:
            raise InputError(f"{where}: frame {k}: u {uk.shape} / v {vk.shape} do not match x {np.shape(xs[k])}")
        ok = np.ones(uk.shape, bool)
        if ts[k] is not None:
            tv = np.asarray(ts[k])
            if tv.shape != uk.shape:
                raise InputError(f"{where}: frame {k}: typevector {tv.shape} does not match u {uk.shape}")
            ok &= (tv == 1) | (accept_interpolated & (tv == 2))
        if flip:
            uk, vk, ok = uk[::-1], vk[::-1], ok[::-1]
        U.append(uk * vf)
        Vv.append(vk * vf)
        M.append(ok)
    meta.update(length_unit=length_unit, velocity_unit=velocity_unit, frames=idx)
    return _finish(gx * lf, gy * lf, np.stack(U), np.stack(Vv), np.stack(M), None, where, meta)


# --------------------------------------------------------------------------- HDF5

def _atomic_path(path):
    path = Path(path)
    return path, path.with_name(f".{path.name}.tmp{os.getpid()}")


def write_hdf5(path, field: PIVField) -> Path:
    """Write ``field`` in the jaxsph PIV HDF5 layout (SI units), atomically."""
    import h5py

    path, tmp = _atomic_path(path)
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format"] = HDF5_FORMAT
            f.attrs["version"] = HDF5_VERSION
            f.attrs["source"] = str(field.source)
            for name, arr, unit in (("x", field.x, "m"), ("y", field.y, "m"),
                                    ("u", field.u, "m/s"), ("v", field.v, "m/s")):
                f.create_dataset(name, data=np.asarray(arr, float)).attrs["units"] = unit
            if field.times is not None:
                f.create_dataset("t", data=np.asarray(field.times, float)).attrs["units"] = "s"
            f.create_dataset("valid", data=np.asarray(field.mask, np.uint8))
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_hdf5(path, *, m_per_px=None, dt_frame=None, fps=None) -> PIVField:
    """Read a jaxsph PIV HDF5 file (layout in the module docstring)."""
    import h5py

    where = str(path)
    cal = Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps)
    if not Path(path).exists():
        raise InputError(f"{where}: file not found")
    try:
        f = h5py.File(path, "r")
    except OSError:
        raise InputError(f"{where}: not a readable HDF5 file") from None
    with f:
        fmt = f.attrs.get("format", "")
        fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
        if fmt != HDF5_FORMAT:
            raise InputError(f"{where}: attribute format={fmt!r}; expected {HDF5_FORMAT!r} (jaxsph PIV layout v1)")
        for need in ("x", "y", "u", "v"):
            if need not in f:
                raise InputError(f"{where}: dataset /{need} missing; required: /x /y /u /v")

        def get(name, kind):
            ds = f[name]
            unit = ds.attrs.get("units", None)
            if unit is None:
                raise InputError(f"{where}: dataset /{name} has no 'units' attribute")
            unit = unit.decode() if isinstance(unit, bytes) else str(unit)
            fac = {"length": length_factor, "velocity": velocity_factor, "time": time_factor}[kind](
                unit, cal, f"{where}:/{name}")
            try:
                return np.asarray(ds[()], float) * fac, unit
            except (OSError, ValueError):
                raise InputError(f"{where}: dataset /{name} is unreadable (corrupt?)") from None

        x, lu = get("x", "length")
        y, _ = get("y", "length")
        u, vu = get("u", "velocity")
        v, _ = get("v", "velocity")
        t = get("t", "time")[0] if "t" in f else None
        valid = np.asarray(f["valid"][()]).astype(bool) if "valid" in f else None
    if x.ndim != 1 or y.ndim != 1:
        raise InputError(f"{where}: /x and /y must be 1-D axes, got {x.shape} and {y.shape}")
    for name, a in (("x", x), ("y", y)):
        if a.size > 1:
            d = np.diff(a)
            if np.any(d <= 0) or np.any(np.abs(d - d.mean()) > 1e-6 * abs(d.mean())):
                raise InputError(f"{where}: /{name} is not an ascending regular grid axis")
    if u.ndim == 2:
        u, v = u[None], v[None]
        valid = None if valid is None else valid[None]
    return _finish(x, y, u, v, valid, t, where, {"format": "jaxsph-piv-h5", "length_unit": lu,
                                                  "velocity_unit": vu})


# --------------------------------------------------------------------------- dispatch

def read_field(path, **kwargs) -> PIVField:
    """Read a PIV field choosing the reader by extension (.mat, .h5/.hdf5, else text)."""
    ext = Path(path).suffix.lower()
    if ext == ".mat":
        return read_mat(path, **kwargs)
    if ext in (".h5", ".hdf5"):
        return read_hdf5(path, **kwargs)
    return read_text(path, **kwargs)


def time_average(field: PIVField):
    """Time average over valid frames: (mean_u, mean_v, count, sem_u, sem_v), each (ny, nx).

    Cells with no valid frame are NaN; sem (standard error of the mean) is NaN where
    count < 2.
    """
    m = field.mask
    n = m.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = np.where(m, field.u, 0).sum(0) / n
        mv = np.where(m, field.v, 0).sum(0) / n
        su = np.sqrt(np.where(m, (field.u - mu) ** 2, 0).sum(0) / (n - 1) / n)
        sv = np.sqrt(np.where(m, (field.v - mv) ** 2, 0).sum(0) / (n - 1) / n)
    mu[n == 0] = np.nan
    mv[n == 0] = np.nan
    su[n < 2] = np.nan
    sv[n < 2] = np.nan
    return mu, mv, n, su, sv


# --------------------------------------------------------------------------- profiles

def read_profile(path, *, columns=None, delimiter=None, length_unit=None,
                 velocity_unit=None) -> RadialProfile:
    """Read a radial velocity profile (r, V, optional sigma) from CSV/text.

    Header names r, V (or v_theta), sigma (or err/std); units in brackets in the header or
    as arguments (length_unit for r, velocity_unit for V and sigma). sigma must be > 0.
    Rows with NaN V are dropped (kept out of fits); a profile with no finite V is an error.
    """
    where = str(path)
    cal = Calibration()
    names, hunits, data, _ = _read_table(path, delimiter)
    col = _resolve_columns(names, data.shape[1], columns, ["r", "V"], ["sigma"], where,
                           {2: ("r", "V"), 3: ("r", "V", "sigma")})
    lu = _pick_unit(length_unit, hunits, [col["r"]], where, "length")
    vidx = [col["V"]] + ([col["sigma"]] if "sigma" in col else [])
    vu = _pick_unit(velocity_unit, hunits, vidx, where, "velocity")
    lf, vf = length_factor(lu, cal, where), velocity_factor(vu, cal, where)
    r, V = data[:, col["r"]] * lf, data[:, col["V"]] * vf
    sigma = data[:, col["sigma"]] * vf if "sigma" in col else None
    keep = np.isfinite(V) & np.isfinite(r)
    if sigma is not None:
        keep &= np.isfinite(sigma)
    if not keep.any():
        raise InputError(f"{where}: no finite (r, V) row; the profile is empty")
    r, V = r[keep], V[keep]
    if sigma is not None:
        sigma = sigma[keep]
        if np.any(sigma <= 0):
            raise InputError(f"{where}: sigma must be > 0 in every row (found {sigma.min():.3g})")
    if np.any(r < 0):
        raise InputError(f"{where}: r must be >= 0 (found {r.min():.3g} m)")
    return RadialProfile(r=r, V=V, sigma=sigma, source=where,
                         meta={"length_unit": lu, "velocity_unit": vu, "dropped_rows": int((~keep).sum())})


def write_profile(path, profile: RadialProfile, *, length_unit="mm", velocity_unit="mm/s",
                  comment: str = "") -> Path:
    """Write a profile as CSV with a units header (atomically); inverse of read_profile."""
    cal = Calibration()
    lf = length_factor(length_unit, cal, str(path))
    vf = velocity_factor(velocity_unit, cal, str(path))
    cols = [profile.r / lf, profile.V / vf]
    head = [f"r [{length_unit}]", f"V [{velocity_unit}]"]
    if profile.sigma is not None:
        cols.append(profile.sigma / vf)
        head.append(f"sigma [{velocity_unit}]")
    path, tmp = _atomic_path(path)
    lines = [f"# {c}" for c in comment.splitlines()] + [",".join(head)]
    lines += [",".join(f"{val:.8g}" for val in row) for row in np.column_stack(cols)]
    tmp.write_text("\n".join(lines) + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path
