"""Plain-text / CSV PIV frames and radial profiles.

* ``read_text``: one frame of OpenPIV ``tools.save`` output (``# x y u v flags mask``, tab
  separated; older files ``x y u v mask``; flags > 0 and mask != 0 mark invalid vectors) or
  a PIVlab ASCII export (optional info lines, then ``x [m],y [m],u [m/s],v [m/s],...``;
  masked vectors are NaN). The delimiter (comma, semicolon, tab, whitespace) is detected;
  columns are found by header name or given as ``columns={"x": 0, "u": "Vx", ...}``; units
  in square brackets in the header (``x [mm]``) are used unless given as arguments.
* ``read_profile`` / ``write_profile``: columns r, V (also v_theta, vtheta, v), optional
  sigma (also err, std).
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np

from jaxsph.analysis.piv.field import (Calibration, PIVField, RadialProfile, _atomic_path, _finish, _grid_points,
                                       _norm_unit, length_factor, velocity_factor)
from jaxsph.errors import InputError

__all__ = ["read_text", "read_profile", "write_profile"]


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
    length_unit / velocity_unit: override or supply the units (allowed: ``piv.field``);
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
