"""Tecplot ASCII ``.dat`` vector files (DaVis, PIVlab and OpenPIV write them), one or more zones.

    TITLE = "..."
    VARIABLES = "x [mm]", "y [mm]", "Vx [m/s]", "Vy [m/s]", "isValid"
    ZONE T="Frame 1", I=64, J=48, F=POINT, SOLUTIONTIME=0.0
    <I*J rows, one value per variable>
    ZONE T="Frame 2", I=64, J=48, DATAPACKING=POINT, SOLUTIONTIME=0.01
    ...

Each zone is one frame (all on the same grid); ``SOLUTIONTIME`` gives the frame times when
every zone has one. Packing POINT (rows of all variables) or BLOCK (all values of one
variable, then the next). Variables: x, y, u/Vx, v/Vy, optional isValid (0 = invalid),
flags / mask (OpenPIV), vector type (PIVlab); units in brackets or as arguments.
"""

from __future__ import annotations

import re

import numpy as np

from jaxsph.analysis.piv.field import Calibration, PIVField, stack_frames
from jaxsph.analysis.piv.text import _HEADER_TOKEN, Table, _resolve_columns, read_lines, table_field, \
    validity_columns
from jaxsph.errors import InputError

__all__ = ["read_tecplot", "is_tecplot"]

_KEYWORDS = ("title", "variables", "zone", "datasetauxdata", "auxdata", "text", "geometry")
_ZONE_ATTR = re.compile(r'(\w+)\s*=\s*("[^"]*"|[^,\s]+)')


def is_tecplot(lines) -> bool:
    """Whether the first lines look like a Tecplot ASCII file."""
    for ln in lines[:5]:
        m = re.match(r"\s*([A-Za-z]+)\s*(=|\s)", ln)
        if m and m.group(1).lower() in ("title", "variables", "zone"):
            return True
    return False


def _number(tok, where):
    try:
        return float(tok)
    except ValueError:
        raise InputError(f"{where}: {tok!r} is not a number in a Tecplot data block") from None


def read_tecplot(path, *, length_unit=None, velocity_unit=None, m_per_px=None, dt_frame=None, fps=None,
                 accept_interpolated=False) -> PIVField:
    """Read all zones of a Tecplot ASCII file as frames, SI units, y as in the file."""
    where = str(path)
    lines = read_lines(path)
    variables, zones, cur = None, [], None
    in_vars = False
    for ln in lines:
        body = ln.strip()
        if body.startswith("#"):
            continue
        m = re.match(r"[A-Za-z]+", body)
        head = m.group(0).lower() if m else ""
        if head in _KEYWORDS:
            in_vars = head == "variables"
            if head == "variables":
                variables = re.findall(r'"([^"]*)"', body) or body.split("=", 1)[1].replace(",", " ").split()
            elif head == "zone":
                attrs = {k.upper(): v.strip('"') for k, v in _ZONE_ATTR.findall(body[4:])}
                cur = {"attrs": attrs, "values": []}
                zones.append(cur)
            continue
        if in_vars and body.startswith('"'):  # variable names continued on the next lines
            variables += re.findall(r'"([^"]*)"', body)
            continue
        in_vars = False
        if cur is None:
            raise InputError(f"{where}: data before the first ZONE line; not a Tecplot file?")
        cur["values"].extend(_number(t, where) for t in body.replace(",", " ").split())
    if not variables:
        raise InputError(f"{where}: no VARIABLES line; expected a Tecplot ASCII file")
    if not zones:
        raise InputError(f"{where}: no ZONE; expected at least one zone of vectors")
    names, units = [], []
    for v in variables:
        m = _HEADER_TOKEN.match(v)
        names.append(" ".join((m.group(1) if m else v).split()).lower())
        units.append(m.group(2).strip() if m and m.group(2) else None)
    nvar = len(names)
    cal = Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps)
    frames, times = [], []
    for k, z in enumerate(zones):
        a = z["attrs"]
        zw = f"{where} (zone {k + 1})"
        try:
            ni, nj = int(a.get("I", 0)), int(a.get("J", 1))
        except ValueError:
            raise InputError(f"{zw}: I / J are not integers ({a.get('I')!r}, {a.get('J')!r})") from None
        if ni <= 0:
            raise InputError(f"{zw}: ZONE without I = <points>; only ordered (I, J) zones are read")
        pack = (a.get("DATAPACKING") or a.get("F") or "POINT").upper()
        if pack not in ("POINT", "BLOCK"):
            raise InputError(f"{zw}: packing {pack!r}; allowed: POINT, BLOCK")
        vals = np.asarray(z["values"], float)
        need = ni * nj * nvar
        if vals.size != need:
            raise InputError(f"{zw}: {vals.size} values, I x J x variables = {ni} x {nj} x {nvar} = {need} "
                             f"expected (truncated file?)")
        data = vals.reshape(ni * nj, nvar) if pack == "POINT" else vals.reshape(nvar, ni * nj).T
        t = Table(names, units, data, [], None, False)
        col = _resolve_columns(names, nvar, None, ["x", "y", "u", "v"], ["flags", "mask", "valid", "typevector"],
                               zw, {})
        valid, interp = validity_columns(data, col, zw)
        frames.append(table_field(t, col, zw, length_unit=length_unit, velocity_unit=velocity_unit, cal=cal,
                                  valid=valid, interpolated=interp, accept_interpolated=accept_interpolated))
        st = a.get("SOLUTIONTIME")
        times.append(None if st is None else _number(st, zw))
    t = np.array(times) if all(tt is not None for tt in times) else None
    names_ = [f"{where} (zone {k + 1})" for k in range(len(frames))]
    field = stack_frames(frames, names_, where, times=t)
    return field._replace(meta={**field.meta, "format": "tecplot", "tool": "Tecplot", "zones": len(frames)})
