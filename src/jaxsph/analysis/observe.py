"""Observation operator: from a simulation to what a PIV measurement sees.

Two kinds of functions live here:

* **Model side, differentiable (jax.numpy)** -- colloid positions r (T, N, 2) [m] and
  velocities v (T, N, 2) [m/s] of a rollout are turned into
  - a velocity field on a PIV grid (``grid_average``: Gaussian-kernel average of particle
    velocities around each grid node, width ~ the PIV interrogation window; or
    ``bin_average``: plain per-cell averages, differentiable in the velocities only),
    then time-averaged with the kernel weights (``time_average_grid``);
  - a radial profile of V_theta, V_r or |v| about the vortex centre (``particle_profile``),
    the centre taken per frame as the colloid centre of mass (the vortex eye wanders, paper
    Fig. 10); soft (Gaussian) radial bins keep it smooth in the positions, hard bins
    (``edges``) give plain per-annulus means.
* **Data side (numpy)** -- vorticity of a PIV field, the vortex centre located from the
  data (``find_vortex_centre``: vorticity-weighted centroid refined by a least-squares
  solid-body fit u = -W (y - yc), v = W (x - xc) over the core), and the binned azimuthal
  profile of a time-averaged field with standard errors (``field_profile``).

Convention: the azimuthal velocity is V_theta = (-(y - yc) u + (x - xc) v) / |r - rc|,
positive for counter-clockwise rotation seen from +z.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.analysis.piv import PIVField, RadialProfile, time_average
from jaxsph.errors import InputError

__all__ = ["grid_average", "bin_average", "time_average_grid", "particle_profile", "PROFILE_COMPONENTS",
           "azimuthal_velocity", "vorticity", "find_vortex_centre", "field_profile"]

_TINY = 1e-30


# --------------------------------------------------------------------------- model side (jnp)

def grid_average(pos, vel, gx, gy, width):
    """Gaussian-kernel average of particle velocities on a grid, one frame.

    pos, vel: (N, 2) [m], [m/s]; gx (nx,), gy (ny,) grid axes [m]; width: kernel standard
    deviation [m]. Returns (u, v, w), each (ny, nx): the weighted mean velocity [m/s] and
    the summed kernel weight (dimensionless; ~0 where no particle is near: treat as
    unobserved). Differentiable in pos, vel and width.
    """
    dx = gx[None, :, None] - pos[None, None, :, 0]  # (1, nx, N)
    dy = gy[:, None, None] - pos[None, None, :, 1]  # (ny, 1, N)
    k = jnp.exp(-0.5 * (dx**2 + dy**2) / width**2)  # (ny, nx, N)
    w = k.sum(-1)
    return _safe_ratio((k * vel[:, 0]).sum(-1), w), _safe_ratio((k * vel[:, 1]).sum(-1), w), w


_W_MIN = 1e-12  # kernel weight below which a node counts as unobserved (no particle within ~7 widths)


def _safe_ratio(num, w):
    """num / w where w > _W_MIN, else 0, with finite gradients everywhere: a node whose weight
    underflows (float32: exp(-d^2 / 2 width^2) < 1e-38 for d > 13 widths) would otherwise
    give 0/0 in the derivative of the quotient and a NaN gradient even where it is masked."""
    ok = w > _W_MIN
    return jnp.where(ok, num / jnp.where(ok, w, 1.0), 0.0)


def bin_average(pos, vel, gx, gy):
    """Per-cell average of particle velocities (cells centred on a regular grid), one frame.

    Returns (u, v, count), each (ny, nx); cells without particles have u = v = 0 and
    count = 0. Differentiable in vel (not in pos: the bin assignment is piecewise constant).
    """
    nx, ny = gx.shape[0], gy.shape[0]
    hx = (gx[-1] - gx[0]) / max(nx - 1, 1)
    hy = (gy[-1] - gy[0]) / max(ny - 1, 1)
    ix = jnp.round((pos[:, 0] - gx[0]) / hx).astype(jnp.int32)
    iy = jnp.round((pos[:, 1] - gy[0]) / hy).astype(jnp.int32)
    inside = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
    cell = jnp.where(inside, iy * nx + ix, nx * ny)  # out-of-grid -> dump segment
    seg = lambda a: jax.ops.segment_sum(a, cell, num_segments=nx * ny + 1)[:-1].reshape(ny, nx)
    n = seg(jnp.ones_like(vel[:, 0]))
    u = seg(vel[:, 0]) / jnp.maximum(n, 1)
    v = seg(vel[:, 1]) / jnp.maximum(n, 1)
    return u, v, n


def time_average_grid(u, v, w):
    """Weight-averaged field over frames: inputs (T, ny, nx); returns (u, v, w_total)."""
    wt = w.sum(0)
    return _safe_ratio((w * u).sum(0), wt), _safe_ratio((w * v).sum(0), wt), wt


def azimuthal_velocity(pos, vel, centre):
    """(|r - c|, V_theta) for particles: pos, vel (..., 2); centre (..., 2) broadcastable."""
    d = pos - centre
    r = jnp.sqrt(jnp.sum(d**2, -1) + 1e-30)
    vt = (-d[..., 1] * vel[..., 0] + d[..., 0] * vel[..., 1]) / r
    return r, vt


PROFILE_COMPONENTS = ("v_theta", "v_r", "speed")


def particle_profile(pos, vel, r_centres=None, width=None, centre=None, *, edges=None, component="v_theta"):
    """Radial profile of a particle velocity component about a centre, pooled over frames.

    pos, vel: (T, N, 2) [m], [m/s] (or (N, 2) for one frame). centre: (2,) or (T, 2) [m];
    default: the per-frame centre of mass of the particles. component: "v_theta" (azimuthal,
    + counter-clockwise), "v_r" (radial, + outwards) or "speed" (|v|).
    Bins, one of:
      soft: r_centres (K,) [m] and width [m]: weights g_ik = exp(-(r_i - r_k)^2 / (2 width^2));
      hard: edges (K+1,) [m]: g_ik = 1 for edges[k] <= r_i < edges[k+1], else 0.
    Returns (V (K,) [m/s], weight (K,) (the particle count for hard bins), r_eff (K,) [m]):
    V_k = sum_i g_ik c_i / sum_i g_ik (0 in an empty bin) and r_eff the same mean of the
    radii. In 2-D the particle count grows with r, so soft bins have r_eff > r_k by
    ~width^2 / r_k: compare V with data at r_eff (or keep width << r). Differentiable in pos
    and vel (hard bins: in vel only).
    """
    if (edges is None) == (r_centres is None or width is None):
        raise ValueError("particle_profile: give r_centres and width (soft bins) or edges (hard bins)")
    if component not in PROFILE_COMPONENTS:
        raise ValueError(f"particle_profile: component {component!r} not in {PROFILE_COMPONENTS}")
    if pos.ndim == 2:
        pos, vel = pos[None], vel[None]
    if centre is None:
        centre = pos.mean(axis=1)  # (T, 2)
    centre = jnp.broadcast_to(centre, (pos.shape[0], 2))[:, None, :]
    r, vt = azimuthal_velocity(pos, vel, centre)
    if component == "v_theta":
        c = vt
    elif component == "v_r":
        d = pos - centre
        c = (d[..., 0] * vel[..., 0] + d[..., 1] * vel[..., 1]) / r
    else:
        c = jnp.sqrt(jnp.sum(vel**2, -1) + 1e-30)
    rf = r.reshape(-1)[:, None]
    if edges is None:
        g = jnp.exp(-0.5 * ((rf - r_centres[None, :]) / width) ** 2)
    else:
        edges = jnp.asarray(edges, r.dtype)
        g = ((rf >= edges[None, :-1]) & (rf < edges[None, 1:])).astype(r.dtype)
    wsum = g.sum(0)
    V = (g * c.reshape(-1)[:, None]).sum(0) / (wsum + _TINY)
    r_eff = (g * rf).sum(0) / (wsum + _TINY)
    return V, wsum, r_eff


# --------------------------------------------------------------------------- data side (numpy)

def vorticity(x, y, u, v):
    """omega_z = dv/dx - du/dy [1/s] of a (ny, nx) field by central differences (NaN-aware:
    a NaN neighbour gives NaN)."""
    dvdx = np.gradient(v, x, axis=1)
    dudy = np.gradient(u, y, axis=0)
    return dvdx - dudy


def find_vortex_centre(field: PIVField, *, core_radius=None, iterations=3):
    """Vortex centre (xc, yc) [m] and rotation rate W [1/s] of a PIV field.

    The time-averaged field's vorticity of the dominant sign gives a weighted centroid;
    then a least-squares solid-body fit u = -W (y - yc), v = W (x - xc) over valid vectors
    within ``core_radius`` (default: a quarter of the field's smaller extent) of the current
    centre refines (xc, yc, W); repeated ``iterations`` times.

    A field without rotation has no centre: an ``InputError`` naming the field's source
    says so when the vorticity vanishes, the fitted rotation rate is zero or not finite, or
    the fitted centre lies outside the field (then give the centre instead).
    """
    mu, mv, n, _, _ = time_average(field)
    X, Y = field.grid()
    om = vorticity(field.x, field.y, mu, mv)
    ok = np.isfinite(om)
    sign = np.sign(np.nansum(om))
    w = np.where(ok, np.clip(sign * om, 0, None), 0.0)
    hint = "give the vortex centre instead (data.centre = [x, y], or --centre X Y)"
    if not w.sum() > 0:
        raise InputError(f"{field.source}: no vortex found, the field has no vorticity; {hint}")
    xc, yc = (w * X).sum() / w.sum(), (w * Y).sum() / w.sum()
    if core_radius is None:
        core_radius = 0.25 * min(np.ptp(field.x), np.ptp(field.y))
    valid = np.isfinite(mu) & np.isfinite(mv)
    W = sign * 0.5 * np.nanmean(om)
    for _ in range(iterations):
        sel = valid & ((X - xc) ** 2 + (Y - yc) ** 2 <= core_radius**2)
        if sel.sum() < 3:
            break
        # unknowns (W, a, b) with u = -W y + a, v = W x + b; a = W yc, b = -W xc
        xs, ys = X[sel], Y[sel]
        A = np.block([[-ys[:, None], np.ones((xs.size, 1)), np.zeros((xs.size, 1))],
                      [xs[:, None], np.zeros((xs.size, 1)), np.ones((xs.size, 1))]])
        rhs = np.concatenate([mu[sel], mv[sel]])
        (W, a, b), *_ = np.linalg.lstsq(A, rhs, rcond=None)
        if W == 0:
            break
        xc, yc = -b / W, a / W
    inside = (field.x[0] <= xc <= field.x[-1]) and (field.y[0] <= yc <= field.y[-1])
    if not (np.isfinite(W) and W != 0 and inside):
        raise InputError(f"{field.source}: no vortex found (rotation rate {W:.3g} 1/s, fitted centre "
                         f"({xc:.3g}, {yc:.3g}) m outside the field x {field.x[0]:.3g}..{field.x[-1]:.3g} m, "
                         f"y {field.y[0]:.3g}..{field.y[-1]:.3g} m); {hint}")
    return float(xc), float(yc), float(W)


def field_profile(field: PIVField, edges, centre=None) -> RadialProfile:
    """Binned azimuthal profile of a PIV field about ``centre`` (default: find_vortex_centre).

    All valid vectors of all frames in a radial bin [edges[k], edges[k+1]) [m] are pooled;
    V is their mean and sigma the standard error of the mean (std / sqrt(n)). Note that
    frames are correlated in time, so this sigma is a lower bound; bins with < 2 vectors are
    dropped.
    """
    if centre is None:
        xc, yc, _ = find_vortex_centre(field)
    else:
        xc, yc = centre
    X, Y = field.grid()
    dx, dy = X - xc, Y - yc
    r = np.hypot(dx, dy)
    rr = np.broadcast_to(r, field.u.shape)
    with np.errstate(invalid="ignore", divide="ignore"):
        vt = (-dy * field.u + dx * field.v) / r
    m = field.mask & np.isfinite(vt)
    edges = np.asarray(edges, float)
    k = np.digitize(rr[m], edges) - 1
    vals = vt[m]
    rc, Vm, sm = [], [], []
    for b in range(edges.size - 1):
        sel = k == b
        if sel.sum() < 2:
            continue
        rc.append(rr[m][sel].mean())
        Vm.append(vals[sel].mean())
        sm.append(vals[sel].std(ddof=1) / np.sqrt(sel.sum()))
    return RadialProfile(r=np.array(rc), V=np.array(Vm), sigma=np.array(sm),
                         source=field.source, meta={"centre": (float(xc), float(yc))})
