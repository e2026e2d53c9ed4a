"""MATLAB ``.mat`` PIV files: PIVlab exports and sessions, MatPIV output.

Version-5 files are read with scipy.io.loadmat, version 7.3 (HDF5) with h5py; cell arrays
keep their MATLAB shape. What the file is follows from its variables:

* ``resultslist``: a PIVlab session (``jaxsph.analysis.piv.pivlab``);
* ``u_original`` / ``u_filtered`` / ``u_smoothed``: a PIVlab .mat export, all frames (cells)
  or the current frame (matrices);
* ``u`` and ``v``: MatPIV (``[x,y,u,v,snr,pkh] = matpiv(...)`` saved with ``save``):
  matrices x, y, u, v (3-D u, v: MATLAB order (ny, nx, T)); vectors MatPIV's filters
  removed are NaN; the signal-to-noise ratio ``snr`` and correlation peak height ``pkh``,
  when saved, are applied again with ``snr_min`` / ``pkh_min`` (MatPIV's snrfilt /
  peakfilt thresholds). MatPIV files carry no units: length_unit and velocity_unit must be
  given.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxsph.analysis.piv.field import Calibration, PIVField, _finish, _regular_axes_from_mesh, length_factor, \
    velocity_factor
from jaxsph.analysis.piv.pivlab import _frames, pivlab_mat_field, pivlab_session_field
from jaxsph.errors import InputError

__all__ = ["read_mat", "load_mat"]


def _h5_matlab_value(f, obj):
    """One MATLAB v7.3 (HDF5) dataset as numpy / str / object array (cells), MATLAB shape."""
    import h5py

    cls = obj.attrs.get("MATLAB_class", b"")
    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
    if isinstance(obj, h5py.Group):
        return {k: _h5_matlab_value(f, obj[k]) for k in obj}
    if obj.attrs.get("MATLAB_empty", 0):
        return np.empty((0, 0), object) if cls == "cell" else np.zeros((0, 0))
    data = obj[()]
    if cls == "cell" or data.dtype == h5py.ref_dtype:
        refs = np.asarray(data).T  # stored transposed (column-major)
        out = np.empty(refs.shape, object)
        for idx in np.ndindex(refs.shape):
            out[idx] = _h5_matlab_value(f, f[refs[idx]])
        return out
    if cls == "char":
        return "".join(chr(c) for c in np.asarray(data).T.reshape(-1, order="F"))
    return np.asarray(data).T


def load_mat(path):
    """All variables of a .mat file as {name: ndarray | str | object array (cells)}, and the
    MATLAB file version ("5" or "7.3")."""
    import h5py
    import scipy.io

    where = str(path)
    if not Path(path).is_file():
        raise InputError(f"{where}: file not found")
    if h5py.is_hdf5(path):
        try:
            with h5py.File(path, "r") as f:
                return {k: _h5_matlab_value(f, f[k]) for k in f if not k.startswith("#")}, "7.3"
        except (OSError, KeyError, ValueError, TypeError) as exc:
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
        if isinstance(val, np.ndarray) and val.dtype.kind == "U":
            out[k] = "".join(val.reshape(-1).tolist())
        else:
            out[k] = np.asarray(val)
    return out, "5"


def read_mat(path, *, stage="auto", frames=None, length_unit=None, velocity_unit=None,
             m_per_px=None, dt_frame=None, fps=None, accept_interpolated=False, snr_min=None,
             pkh_min=None) -> PIVField:
    """Read a PIVlab export or session, or a MatPIV file (v5 or v7.3); y as in the file.

    stage (PIVlab): "auto" (smoothed if present, else filtered, else original), "original",
    "filtered" or "smoothed". frames: optional list of 0-based frame indices (PIVlab).
    Vector type 0 (masked) is invalid, 2 (filtered: interpolated) excluded unless
    ``accept_interpolated``. snr_min / pkh_min (MatPIV): vectors with snr < snr_min or
    pkh < pkh_min are invalid.
    """
    where = str(path)
    cal = Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps)
    vars_, version = load_mat(path)
    meta = {"format": f"mat-v{version}"}
    if "resultslist" in vars_:
        return pivlab_session_field(where, vars_, stage=stage, frames=frames, cal=cal,
                                    accept_interpolated=accept_interpolated,
                                    meta={**meta, "format": "pivlab-session"})
    for need in ("x", "y"):
        if need not in vars_:
            raise InputError(f"{where}: variable {need!r} missing; have {', '.join(sorted(vars_)) or 'none'}; "
                             f"expected PIVlab (x, y, u_original, ...), a PIVlab session (resultslist) or "
                             f"MatPIV (x, y, u, v)")
    if any(k in vars_ for k in ("u_original", "u_filtered", "u_smoothed")):
        return pivlab_mat_field(where, vars_, stage=stage, frames=frames, length_unit=length_unit,
                                velocity_unit=velocity_unit, cal=cal, accept_interpolated=accept_interpolated,
                                meta={**meta, "format": "pivlab-mat"})
    for need in ("u", "v"):
        if need not in vars_:
            raise InputError(f"{where}: no velocity variable ({need!r} missing; have {', '.join(sorted(vars_))}); "
                             f"expected MatPIV (x, y, u, v) or PIVlab (u_original, ...)")
    return _matpiv(where, vars_, length_unit, velocity_unit, cal, snr_min, pkh_min, meta)


def _matpiv(where, vars_, length_unit, velocity_unit, cal, snr_min, pkh_min, meta):
    if length_unit is None or velocity_unit is None:
        raise InputError(f"{where}: MatPIV file does not state units; pass length_unit= and velocity_unit= "
                         f"(e.g. 'px' and 'px/frame', or 'm' and 'm/s' after MatPIV's world coordinates)")
    lf, vf = length_factor(length_unit, cal, where), velocity_factor(velocity_unit, cal, where)
    for name in ("x", "y", "u", "v"):
        a = vars_[name]
        if not (isinstance(a, np.ndarray) and a.dtype.kind in "fiu" and a.ndim in (2, 3) and a.size):
            raise InputError(f"{where}: variable {name!r} is not a numeric matrix (got {np.shape(a)})")
    x, y = vars_["x"].astype(float), vars_["y"].astype(float)
    if x.ndim != 2:
        raise InputError(f"{where}: x has shape {x.shape}; expected a 2-D grid")
    us, vs = _frames(vars_["u"]), _frames(vars_["v"])
    gx, gy, flip = _regular_axes_from_mesh(x, y, where)
    U, V, M = [], [], []
    filters = [(name, vars_.get(name), lim) for name, lim in (("snr", snr_min), ("pkh", pkh_min))]
    for k, (uk, vk) in enumerate(zip(us, vs)):
        if uk is None or vk is None or uk.shape != x.shape or vk.shape != x.shape:
            raise InputError(f"{where}: frame {k}: u {np.shape(uk)} / v {np.shape(vk)} do not match x {x.shape}")
        ok = np.ones(x.shape, bool)
        for name, val, lim in filters:
            if lim is None:
                continue
            if val is None:
                raise InputError(f"{where}: {name}_min given but the file holds no {name!r} variable")
            fr = _frames(val)
            if len(fr) != len(us) or fr[k] is None or fr[k].shape != x.shape:
                raise InputError(f"{where}: {name!r} {np.shape(val)} does not match u {np.shape(vars_['u'])}")
            ok &= fr[k] >= lim
        if flip:
            uk, vk, ok = uk[::-1], vk[::-1], ok[::-1]
        U.append(uk * vf)
        V.append(vk * vf)
        M.append(ok)
    meta = dict(meta, format="matpiv", tool="MatPIV", length_unit=length_unit, velocity_unit=velocity_unit)
    return _finish(gx * lf, gy * lf, np.stack(U), np.stack(V), np.stack(M), None, where, meta)
