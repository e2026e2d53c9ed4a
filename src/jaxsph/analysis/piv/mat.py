"""MATLAB ``.mat`` PIV files: PIVlab "all frames" export and MatPIV.

PIVlab: cell arrays x, y, u_original / u_filtered / u_smoothed (the same for v),
typevector_* (0 masked, 1 regular, 2 filtered/replaced) and a ``units`` string such as
``'[m] respectively [m/s]'``. MatPIV: matrices x, y, u, v; 3-D u, v are MATLAB-order
(ny, nx, T). Version-5 files are read with scipy.io.loadmat, version 7.3 (HDF5) with h5py.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from jaxsph.analysis.piv.field import (Calibration, PIVField, _finish, _regular_axes_from_mesh, length_factor,
                                       velocity_factor)
from jaxsph.errors import InputError

__all__ = ["read_mat"]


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
