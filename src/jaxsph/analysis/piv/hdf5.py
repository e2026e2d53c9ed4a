"""jaxsph PIV HDF5 layout, version 1 (SI units when written here)::

    /            attrs: format = "jaxsph-piv", version = 1, source (str, optional)
    /x           (nx,)       float64, attr units (a length unit, "m")
    /y           (ny,)       float64, attr units
    /t           (T,)        float64, attr units (a time unit, "s"), optional
    /u, /v       (T, ny, nx) float64, attr units (a velocity unit, "m/s")
    /valid       (T, ny, nx) uint8, 1 = valid, optional (default: finite u and v)

x and y are cell-centre coordinates of a regular grid; y varies along axis 1.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from jaxsph.analysis.piv.field import (Calibration, PIVField, _atomic_path, _finish, length_factor, time_factor,
                                       velocity_factor)
from jaxsph.errors import InputError

__all__ = ["read_hdf5", "write_hdf5", "HDF5_FORMAT", "HDF5_VERSION"]

HDF5_FORMAT = "jaxsph-piv"
HDF5_VERSION = 1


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
    """Read a jaxsph PIV HDF5 file (layout above); px / frame units need the calibration."""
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
