"""Radial profiles of a PIV field about a vortex centre, with the spread over frames.

``centre_from_file(field, (x, y), m_per_px)``: a centre given in the file's own coordinates
and length unit -> the read field's (SI, y up). ``field_profiles(field, edges, centre)``:
the azimuthal V_theta(r) and radial V_r(r) velocity in annuli [edges[k], edges[k+1]) [m]:
per frame the mean over the annulus's valid vectors, then the mean over frames; sigma is
the standard error over frames (std / sqrt(frames), ddof 1) with two or more frames, the
standard error of the annulus's vectors with one. r is the mean radius of the valid
vectors. Annuli with no valid vector, or with one vector and one frame, are left out.
"""

from __future__ import annotations

import numpy as np

from jaxsph.analysis.piv.field import Calibration, PIVField, RadialProfile, length_factor
from jaxsph.errors import InputError

__all__ = ["centre_from_file", "field_profiles"]


def centre_from_file(field: PIVField, centre, m_per_px=None):
    """(xc, yc) [m] in the read field's coordinates of a centre given as (x, y) in the file's
    own coordinates and length unit (pixels need m_per_px [m/px]); for a file read with
    y down, y is the file's, pointing down. Outside the field: an InputError."""
    lf = length_factor(field.meta["length_unit"], Calibration(m_per_px=m_per_px), field.source)
    xc, yc = float(centre[0]) * lf, float(centre[1]) * lf
    if field.meta.get("y_axis") == "down":
        yc = -yc
    if not (field.x[0] <= xc <= field.x[-1] and field.y[0] <= yc <= field.y[-1]):
        raise InputError(f"{field.source}: centre ({centre[0]:g}, {centre[1]:g}) {field.meta['length_unit']} "
                         f"lies outside the field (x {field.x[0] / lf:g}..{field.x[-1] / lf:g}, y "
                         f"{abs(field.y[0]) / lf:g}..{abs(field.y[-1]) / lf:g} {field.meta['length_unit']})")
    return xc, yc


def field_profiles(field: PIVField, edges, centre):
    """(V_theta profile, V_r profile) about centre (xc, yc) [m], each a RadialProfile [m, m/s]."""
    edges = np.asarray(edges, float)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0):
        raise InputError(f"{field.source}: radial bin edges must increase, got {edges}")
    xc, yc = centre
    X, Y = field.grid()
    dx, dy = X - xc, Y - yc
    r = np.hypot(dx, dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        vt = (-dy * field.u + dx * field.v) / r
        vr = (dx * field.u + dy * field.v) / r
    m = field.mask & (r > 0)
    k = np.digitize(r, edges) - 1  # (ny, nx) bin index
    T = field.n_frames
    out = {"v_theta": ([], [], []), "v_r": ([], [], [])}
    rs = []
    for b in range(edges.size - 1):
        inbin = (k == b)[None] & m  # (T, ny, nx)
        n = inbin.sum(axis=(1, 2))
        if n.sum() == 0 or (T == 1 and n.sum() < 2):
            continue
        rs.append(np.broadcast_to(r, inbin.shape)[inbin].mean())
        for name, c in (("v_theta", vt), ("v_r", vr)):
            per = np.array([c[t][inbin[t]].mean() for t in range(T) if n[t] > 0])
            if per.size >= 2:
                mean, sem = per.mean(), per.std(ddof=1) / np.sqrt(per.size)
            else:
                vals = c[inbin]
                mean, sem = vals.mean(), vals.std(ddof=1) / np.sqrt(vals.size) if vals.size >= 2 else np.nan
            out[name][0].append(mean)
            out[name][1].append(sem)
    if not rs:
        raise InputError(f"{field.source}: no valid vector within r = {edges[0]:.3g}..{edges[-1]:.3g} m of the "
                         f"centre ({xc:.3g}, {yc:.3g}) m; no profile")
    meta = {"centre": (float(xc), float(yc)), "frames": T}
    profs = []
    for name in ("v_theta", "v_r"):
        V, s = np.array(out[name][0]), np.array(out[name][1])
        profs.append(RadialProfile(r=np.array(rs), V=V, sigma=s if np.all(np.isfinite(s)) else None,
                                   source=field.source, meta={**meta, "component": name}))
    return profs[0], profs[1]
