"""OpenPIV ``tools.save`` text output.

Columns ``x y u v flags mask`` (tab separated, header line ``# x	y	u	v	flags	mask``,
``%.4e`` numbers), or the older five columns ``x y u v mask``. flags: 0 valid, 1 invalid,
2 interpolated (the vector was replaced); mask: nonzero inside a masked image region, whose
vectors OpenPIV writes as 0 (in the older form the fifth column is the validation mask,
nonzero = invalid). Units are not in the file: px and px/frame unless given (after
OpenPIV's scaling: m and m/s). OpenPIV's own processing turns image coordinates to y up
(``tools.transform_coordinates``) before saving.
"""

from __future__ import annotations

from jaxsph.analysis.piv.field import Calibration, PIVField
from jaxsph.analysis.piv.text import _read_table, _resolve_columns, table_field, validity_columns
from jaxsph.errors import InputError

__all__ = ["read_openpiv"]


def read_openpiv(path, *, length_unit=None, velocity_unit=None, m_per_px=None, dt_frame=None, fps=None,
                 accept_interpolated=False) -> PIVField:
    """Read one OpenPIV frame (6 or 5 columns, with or without the header line).

    length_unit / velocity_unit: default px and px/frame (px need m_per_px [m/px], px/frame
    also dt_frame [s] or fps [1/s]). Flagged (1) and masked vectors are invalid;
    interpolated ones (flag 2) are excluded unless ``accept_interpolated``.
    """
    where = str(path)
    t = _read_table(path)
    ncol = t.data.shape[1]
    layouts = {6: ("x", "y", "u", "v", "flags", "mask"), 5: ("x", "y", "u", "v", "mask")}
    if ncol not in layouts:
        raise InputError(f"{where}: {ncol} columns; OpenPIV writes 6 (x y u v flags mask) or, in older "
                         f"versions, 5 (x y u v mask)")
    if t.names is not None and tuple(t.names) != layouts[ncol]:
        raise InputError(f"{where}: header {' '.join(t.names)!r} is not OpenPIV's "
                         f"{' '.join(layouts[ncol])!r}")
    col = _resolve_columns(None, ncol, None, ["x", "y", "u", "v"], ["flags", "mask"], where,
                           {n: lay for n, lay in layouts.items()})
    valid, interp = validity_columns(t.data, col, where)
    return table_field(t, col, where, length_unit=length_unit or "px",
                       velocity_unit=velocity_unit or "px/frame",
                       cal=Calibration(m_per_px=m_per_px, dt_frame=dt_frame, fps=fps),
                       valid=valid, interpolated=interp, accept_interpolated=accept_interpolated,
                       meta={"format": "openpiv", "tool": "OpenPIV"})
