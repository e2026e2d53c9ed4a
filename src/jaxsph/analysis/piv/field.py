"""PIV containers, units and grids, in SI units (m, m/s, s).

``PIVField``: x (nx,), y (ny,) grid axes [m], ascending; u, v (T, ny, nx) [m/s]; mask
(T, ny, nx) bool, True = valid (invalid vectors are NaN in u, v: excluded from fits, never
zeroed); times (T,) [s] or None. ``RadialProfile``: r (n,) [m], V (n,) azimuthal velocity
[m/s], sigma (n,) one-standard-deviation uncertainty [m/s] or None.

Units: lengths m, cm, mm, um (also µm, micron), px (needs m_per_px); velocities m/s, cm/s,
mm/s, um/s, px/frame (needs m_per_px and dt_frame or fps), px/s, m/frame; times s, ms,
frame. Anything else is an ``InputError``.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import NamedTuple, Optional

import numpy as np

from jaxsph.errors import InputError

__all__ = ["PIVField", "RadialProfile", "Calibration", "LENGTH_UNITS", "VELOCITY_UNITS", "TIME_UNITS",
           "length_factor", "velocity_factor", "time_factor", "time_average", "flip_y",
           "stack_frames"]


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

    Returns (x (nx,), y (ny,), rows_descend) with y ascending; rows_descend says the rows
    must be reversed to match.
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
    rows_descend = ya.size > 1 and ya[1] < ya[0]
    if rows_descend:
        ya = ya[::-1]
    for name, a in (("x", xa), ("y", ya)):
        if a.size > 1:
            d = np.diff(a)
            if np.any(d <= 0) or np.any(np.abs(d - d.mean()) > 0.02 * d.mean()):
                raise InputError(f"{where}: {name} values do not form a regular grid; a regular PIV grid is required")
    return xa.copy(), ya.copy(), rows_descend


def _finish(x, y, u, v, valid, times, where, meta, *, interpolated=None, accept_interpolated=False) -> PIVField:
    """Check shapes and apply the validity policy; returns the PIVField.

    valid: (T, ny, nx) or (ny, nx) bool, False = invalid (masked, flagged, disabled);
    interpolated: same shape, True = a vector the tool replaced or interpolated, kept only
    with ``accept_interpolated``. Non-finite u or v is always invalid. Excluded vectors
    become NaN with mask False. meta gets ``counts`` {vectors, valid, invalid, interpolated}
    (interpolated: how many replaced vectors the file holds, counted as valid only when
    accepted).
    """
    u = np.asarray(u, float)
    v = np.asarray(v, float)
    if u.ndim == 2:
        u, v = u[None], v[None]
        valid = None if valid is None else np.asarray(valid)[None]
        interpolated = None if interpolated is None else np.asarray(interpolated)[None]
    if u.shape != v.shape or u.shape[1:] != (y.size, x.size):
        raise InputError(f"{where}: u {u.shape} and v {v.shape} do not match the grid "
                         f"(ny, nx) = ({y.size}, {x.size})")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise InputError(f"{where}: non-finite (NaN or inf) grid coordinates; every vector needs its x and y")
    ok = np.isfinite(u) & np.isfinite(v)
    if valid is not None:
        valid = np.asarray(valid)
        if valid.shape != u.shape:
            raise InputError(f"{where}: validity mask {valid.shape} does not match u {u.shape}")
        ok &= valid.astype(bool)
    interp = np.zeros(u.shape, bool)
    if interpolated is not None:
        interp = np.asarray(interpolated, bool) & ok
        if not accept_interpolated:
            ok &= ~interp
    if not ok.any():
        raise InputError(f"{where}: no valid vector (all NaN, masked or flagged"
                         + ("; interpolated vectors are excluded unless accepted" if interp.any()
                            and not accept_interpolated else "") + ")")
    u = np.where(ok, u, np.nan)
    v = np.where(ok, v, np.nan)
    if times is not None:
        times = np.asarray(times, float).reshape(-1)
        if times.size != u.shape[0]:
            raise InputError(f"{where}: {times.size} times for {u.shape[0]} frames")
    meta = dict(meta)
    meta["counts"] = {"vectors": int(ok.size), "valid": int(ok.sum()), "invalid": int(ok.size - ok.sum()),
                      "interpolated": int(interp.sum())}
    meta["accept_interpolated"] = bool(accept_interpolated)
    return PIVField(x=np.asarray(x, float), y=np.asarray(y, float), u=u, v=v, mask=ok,
                    times=times, source=str(where), meta=meta)


def flip_y(field: PIVField) -> PIVField:
    """The field seen with y up, from a file with image y-down coordinates.

    y -> -y and v -> -v (rows reversed so that y stays ascending): a vortex that turns
    counter-clockwise seen with y up keeps a positive azimuthal velocity.
    """
    return field._replace(y=-field.y[::-1], u=field.u[:, ::-1], v=-field.v[:, ::-1],
                          mask=field.mask[:, ::-1], meta={**field.meta, "y_axis": "down"})


def stack_frames(fields, names, where, times=None) -> PIVField:
    """One time series from fields read separately (files or zones), which must share a grid.

    names: what to call each part in an error (its file or zone); times: (T,) [s] or None
    (then the parts' own times, when every part has them). Times must increase.
    """
    f0 = fields[0]
    for name, f in zip(names[1:], fields[1:]):
        if f.shape != f0.shape or not (np.allclose(f.x, f0.x, rtol=1e-6, atol=0)
                                       and np.allclose(f.y, f0.y, rtol=1e-6, atol=0)):
            raise InputError(f"{name}: its grid ({f.shape[1]} x {f.shape[0]}, x {f.x[0]:.6g}..{f.x[-1]:.6g} m, "
                             f"y {f.y[0]:.6g}..{f.y[-1]:.6g} m) differs from that of {names[0]} "
                             f"({f0.shape[1]} x {f0.shape[0]}, x {f0.x[0]:.6g}..{f0.x[-1]:.6g} m, "
                             f"y {f0.y[0]:.6g}..{f0.y[-1]:.6g} m); every frame must be on the same grid")
    if times is None and all(f.times is not None for f in fields):
        times = np.concatenate([f.times for f in fields])
    if times is not None:
        times = np.asarray(times, float)
        bad = np.flatnonzero(np.diff(times) <= 0)
        if bad.size:
            k = int(bad[0])
            i = np.searchsorted(np.cumsum([f.n_frames for f in fields]), k + 1, side="left")
            raise InputError(f"{names[min(i + 1, len(names) - 1)]}: frame times do not increase "
                             f"({times[k]:.6g} s then {times[k + 1]:.6g} s); frames must be in time order")
    counts = {k: sum(f.meta["counts"][k] for f in fields) for k in f0.meta["counts"]}
    return PIVField(x=f0.x, y=f0.y, u=np.concatenate([f.u for f in fields]),
                    v=np.concatenate([f.v for f in fields]), mask=np.concatenate([f.mask for f in fields]),
                    times=times, source=where, meta={**f0.meta, "counts": counts})


def _atomic_path(path):
    path = Path(path)
    return path, path.with_name(f".{path.name}.tmp{os.getpid()}")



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
