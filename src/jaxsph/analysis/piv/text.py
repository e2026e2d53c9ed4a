"""Plain-text / CSV PIV frames and radial profiles.

* ``parse_table`` / ``read_lines``: the table parser the text formats share (comment and
  info lines, an optional header with units in brackets, ``x [mm]``; the delimiter --
  semicolon, tab, comma or whitespace -- detected; decimal commas; CRLF).
* ``read_text``: one frame of a generic table; columns found by header name or given as
  ``columns={"x": 0, "u": "Vx", ...}``. The tools' own layouts: ``openpiv``, ``pivlab``,
  ``davis``, ``tecplot``.
* ``read_profile`` / ``write_profile``: columns r, V (also v_theta, vtheta, v), optional
  sigma (also err, std).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import NamedTuple, Optional

import numpy as np

from jaxsph.analysis.piv.field import (Calibration, PIVField, RadialProfile, _atomic_path, _finish, _grid_points,
                                       _norm_unit, length_factor, velocity_factor)
from jaxsph.errors import InputError

__all__ = ["read_text", "read_profile", "write_profile", "parse_table", "read_lines", "Table",
           "table_field", "validity_columns"]


_ROLE_NAMES = {
    "x": ("x",), "y": ("y",), "u": ("u", "vx", "ux", "u_x", "velocity u"),
    "v": ("v", "vy", "uy", "u_y", "velocity v"),
    "flags": ("flags", "flag"), "mask": ("mask",), "valid": ("valid", "isvalid"),
    "typevector": ("vector type", "typevector"),
    "r": ("r", "radius", "distance"), "V": ("v", "v_theta", "vtheta", "vphi", "u_theta", "speed"),
    "sigma": ("sigma", "err", "error", "std", "sd", "stderr", "dv"),
}
_HEADER_TOKEN = re.compile(r"^\s*([^\[\(]*?)\s*(?:[\[\(]\s*([^\]\)]*)\s*[\]\)])?\s*$")
_DECIMAL_COMMA = re.compile(r"^[+-]?\d*,\d+(?:[eE][+-]?\d+)?$")


class Table(NamedTuple):
    """A parsed text table: header names (lower case) and units (or None), the numbers
    (rows, columns), the lines before the header (info / comment lines), the delimiter
    (None: whitespace) and whether decimal commas were read."""

    names: Optional[list]
    units: Optional[list]
    data: np.ndarray
    info: list
    delimiter: Optional[str]
    decimal_comma: bool


def _detect_delimiter(line: str):
    for d in (";", "\t", ","):
        if d in line:
            return d
    return None  # whitespace


def _split(line: str, delim):
    parts = line.split(delim) if delim else line.split()
    return [p.strip().strip('"').strip("'").strip() for p in parts]


def _is_number(tok: str) -> bool:
    try:
        float(tok)
        return True
    except ValueError:
        return tok.lower() in ("nan", "inf", "-inf")


def read_lines(path) -> list:
    """The non-blank lines of a text file (CRLF or LF), or a one-line InputError."""
    where = str(path)
    try:
        raw = Path(path).read_bytes()
    except FileNotFoundError:
        raise InputError(f"{where}: file not found") from None
    except IsADirectoryError:
        raise InputError(f"{where}: is a directory; expected a PIV export file") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        # Windows tools write latin-1 ("µm"); bytes 0x80-0x9f or NUL mean binary data
        if b"\x00" in raw or any(0x80 <= b <= 0x9F for b in raw):
            raise InputError(f"{where}: not a text file (undecodable bytes); expected a CSV/text table") from None
        text = raw.decode("latin-1")
    if "\x00" in text:
        raise InputError(f"{where}: not a text file (NUL bytes); expected a CSV/text table")
    return [ln for ln in text.splitlines() if ln.strip()]


def parse_table(lines, where, delimiter=None) -> Table:
    """Parse text lines into a ``Table``: comment (#, %) and info lines, an optional header
    whose token count matches the data, then numeric rows (NaN allowed). Semicolon- or
    tab-separated numbers may use decimal commas."""
    first_data = None
    decimal_comma = False
    for i, ln in enumerate(lines):
        body = ln.strip()
        if body.startswith("#") or body.startswith("%"):
            continue
        d = delimiter if delimiter is not None else _detect_delimiter(body)
        toks = _split(body, d)
        if d != "," and any(_DECIMAL_COMMA.match(t) for t in toks):
            decimal_comma = True
            toks = [t.replace(",", ".") for t in toks]
        if toks and all(_is_number(t) for t in toks):
            first_data = i
            break
        decimal_comma = False
    if first_data is None:
        raise InputError(f"{where}: no numeric rows; expected a table of numbers")
    delim = delimiter if delimiter is not None else _detect_delimiter(lines[first_data].strip())
    ncol = len(_split(lines[first_data].strip(), delim))
    names = units = None
    info = lines[:first_data]
    if info:
        head = info[-1].strip().lstrip("#%").strip()
        toks = _split(head, delim)
        if len(toks) == ncol and not all(_is_number(t) for t in toks):
            names, units = [], []
            for t in toks:
                m = _HEADER_TOKEN.match(t)
                names.append(" ".join((m.group(1) if m else t).split()).lower())
                units.append(m.group(2).strip() if m and m.group(2) else None)
            info = info[:-1]
    rows = []
    for k, ln in enumerate(lines[first_data:], start=first_data):
        toks = _split(ln.strip(), delim)
        if decimal_comma:
            toks = [t.replace(",", ".") for t in toks]
        if not all(_is_number(t) for t in toks):
            raise InputError(f"{where}: data row {k - first_data + 1} is not numeric: {ln.strip()[:60]!r}")
        if len(toks) != ncol:
            raise InputError(f"{where}: data row {k - first_data + 1} has {len(toks)} columns, the first "
                             f"row {ncol} (rows have different numbers of columns: truncated or corrupt file?)")
        rows.append([float(t) for t in toks])
    return Table(names, units, np.asarray(rows, float), info, delim, decimal_comma)


def _read_table(path, delimiter=None) -> Table:
    return parse_table(read_lines(path), str(path), delimiter)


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


def table_field(table: Table, col: dict, where, *, length_unit, velocity_unit, cal: Calibration,
                valid=None, interpolated=None, accept_interpolated=False, meta=None) -> PIVField:
    """A PIVField from a table's x, y, u, v columns (indices in ``col``), in SI units.

    length_unit / velocity_unit: the units of the columns (checked against the header's);
    valid / interpolated: per-row bool arrays or None.
    """
    lu = _pick_unit(length_unit, table.units, [col["x"], col["y"]], where, "length")
    vu = _pick_unit(velocity_unit, table.units, [col["u"], col["v"]], where, "velocity")
    lf, vf = length_factor(lu, cal, where), velocity_factor(vu, cal, where)
    d = table.data
    x, y = d[:, col["x"]] * lf, d[:, col["y"]] * lf
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        bad = int(np.flatnonzero(~(np.isfinite(x) & np.isfinite(y)))[0]) + 1
        raise InputError(f"{where}: non-finite (NaN or inf) x or y in data row {bad}; every vector needs "
                         f"its grid coordinates")
    n = d.shape[0]
    cols = {"u": d[:, col["u"]] * vf, "v": d[:, col["v"]] * vf,
            "valid": np.ones(n, bool) if valid is None else np.asarray(valid, bool),
            "interp": np.zeros(n, bool) if interpolated is None else np.asarray(interpolated, bool)}
    gx, gy, g = _grid_points(x, y, cols, where)
    meta = dict(meta or {}, length_unit=lu, velocity_unit=vu)
    return _finish(gx, gy, g["u"], g["v"], g["valid"], None, where, meta, interpolated=g["interp"],
                   accept_interpolated=accept_interpolated)


def read_text(path, *, columns=None, delimiter=None, length_unit=None, velocity_unit=None,
              m_per_px=None, dt_frame=None, fps=None, accept_interpolated=False) -> PIVField:
    """Read one PIV frame from a generic text or CSV table with a header (or ``columns``).

    columns: optional {role: header name or 0-based index}, roles x, y, u, v and the
    validity columns flags (OpenPIV convention: 0 valid, 1 invalid, 2 interpolated), mask
    (nonzero: masked), valid (0: invalid) and typevector (PIVlab convention: 0 masked,
    1 valid, 2 interpolated). Headerless files need 4 columns x y u v or ``columns``.
    length_unit / velocity_unit: supply the units or check the header's (allowed:
    ``piv.field``); px-based units need m_per_px [m/px] and dt_frame [s] or fps [1/s].
    Interpolated vectors are excluded unless ``accept_interpolated``.
    """
    where = str(path)
    cal = Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps)
    t = _read_table(path, delimiter)
    col = _resolve_columns(t.names, t.data.shape[1], columns, ["x", "y", "u", "v"],
                           ["flags", "mask", "valid", "typevector"], where, {4: ("x", "y", "u", "v")})
    valid, interp = validity_columns(t.data, col, where)
    return table_field(t, col, where, length_unit=length_unit, velocity_unit=velocity_unit, cal=cal,
                       valid=valid, interpolated=interp, accept_interpolated=accept_interpolated,
                       meta={"format": "text"})


def validity_columns(data, col, where):
    """(valid, interpolated) per row from the flags / mask / valid / typevector columns."""
    n = data.shape[0]
    valid, interp = np.ones(n, bool), np.zeros(n, bool)
    if "flags" in col:  # OpenPIV: 0 valid, 1 invalid, 2 interpolated
        f = data[:, col["flags"]]
        _check_codes(f, (0, 1, 2), where, "flags (0 valid, 1 invalid, 2 interpolated)")
        valid &= f != 1
        interp |= f == 2
    if "mask" in col:
        valid &= data[:, col["mask"]] == 0
    if "valid" in col:
        valid &= data[:, col["valid"]] != 0
    if "typevector" in col:  # PIVlab: 0 masked, 1 valid, 2 interpolated
        tv = data[:, col["typevector"]]
        _check_codes(tv, (0, 1, 2), where, "vector type (0 masked, 1 valid, 2 interpolated)")
        valid &= tv != 0
        interp |= tv == 2
    return valid, interp


def _check_codes(vals, allowed, where, what):
    bad = ~np.isin(vals, allowed)
    if bad.any():
        raise InputError(f"{where}: column {what} holds {vals[bad][0]:g}; allowed: "
                         f"{', '.join(map(str, allowed))}")


def read_profile(path, *, columns=None, delimiter=None, length_unit=None,
                 velocity_unit=None) -> RadialProfile:
    """Read a radial velocity profile (r, V, optional sigma) from CSV/text.

    Header names r, V (or v_theta), sigma (or err/std); units in brackets in the header or
    as arguments (length_unit for r, velocity_unit for V and sigma). sigma must be > 0.
    Rows with NaN V are dropped (kept out of fits); a profile with no finite V is an error.
    """
    where = str(path)
    cal = Calibration()
    t = _read_table(path, delimiter)
    names, hunits, data = t.names, t.units, t.data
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
