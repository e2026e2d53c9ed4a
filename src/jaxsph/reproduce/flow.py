"""The fluid field of the reduced vortex (fig6, fig8a, fig9b/c): the rollers' wall Stokes flow.

The reduced model has no fluid; ``vortex_flow`` evaluates the flow its rollers would drive as
point forces 6 pi mu a v and torques 8 pi mu a^3 Omega above the no-slip wall (Blake's images,
``jaxsph.colloids.wall_flow``), a Stokes far-field picture, not the full model's SPH field.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.analysis import observables as obs
from jaxsph.colloids import wall_flow as WF
from jaxsph.reproduce.settings import FLOW_HEIGHT, FLOW_PROFILE_FRAMES, second_half


def roller_stats(run):
    """(phi_R(t) (T,), its mean and the mean of |phi_R| over the second half) of a reduced roller run."""
    tr = run.traj
    phi = np.asarray(obs.rotational_order(tr.r, tr.v))
    h = second_half(phi.size)
    return phi, float(np.mean(phi[h])), float(np.mean(np.abs(phi[h])))


def vortex_flow(run, n_grid=41, n_z=24, z_top=12.0, n_angles=16):
    """Fluid velocity of the reduced vortex run by ``wall_flow.roller_flow`` (SI units), oriented so the
    vortex turns anticlockwise (positive azimuthal speed):

    * ``plane``: the last frame, a n_grid x n_grid map at FLOW_HEIGHT a over the cloud (centred on its
      centre of mass, half-width 1.25 x the farthest roller);
    * ``section``: the last frame, the vertical plane through the centre of mass along x, z from a / 4
      to z_top a (NaN inside the rollers it cuts);
    * ``profile``: the fluid's azimuthal speed at FLOW_HEIGHT a on rings about each frame's centre of
      mass (fig8a's 0.1 mm bins to 2.5 mm), averaged over FLOW_PROFILE_FRAMES frames of the second
      half, with the ring mean of the vertical speed.
    """
    tr = run.traj
    a, alpha_s = run.radius, run.alpha_s
    _, mean_phi, _ = roller_stats(run)
    sign = 1.0 if mean_phi >= 0 else -1.0
    flip = np.array([1.0, sign])  # mirror y for a clockwise vortex: it then turns anticlockwise

    flow = jax.jit(WF.roller_flow)  # compiles once per point-set shape (map, section, rings)

    def field(points, r, v):
        return np.asarray(flow(jnp.asarray(points), jnp.asarray(r), jnp.asarray(v), a, alpha_s))

    r, v = tr.r[-1] * flip, tr.v[-1] * flip  # v: mean over the last period
    com = r.mean(axis=0)
    half = 1.25 * max(float(np.max(np.linalg.norm(r - com, axis=1))), 5 * a)
    xs = np.linspace(-half, half, n_grid)
    gx, gy = np.meshgrid(xs, xs)
    plane = np.stack([gx.ravel() + com[0], gy.ravel() + com[1], np.full(gx.size, FLOW_HEIGHT * a)], axis=1)
    u_plane = field(plane, r, v).reshape(n_grid, n_grid, 3)
    zs = np.linspace(0.25 * a, z_top * a, n_z)
    sx, sz = np.meshgrid(xs, zs)
    sec = np.stack([sx.ravel() + com[0], np.full(sx.size, com[1]), sz.ravel()], axis=1)
    u_sec = field(sec, r, v).reshape(n_z, n_grid, 3)
    # fluid rotational order over the cloud: mean of v_theta / |u_h| on the map inside the radius
    # that holds 90 % of the rollers
    vt, rho = (np.asarray(x) for x in WF.azimuthal_component(jnp.asarray(plane), jnp.asarray(u_plane.reshape(-1, 3)),
                                                              jnp.asarray(com)))
    r90 = float(np.quantile(np.linalg.norm(r - com, axis=1), 0.9))
    uh = np.linalg.norm(u_plane.reshape(-1, 3)[:, :2], axis=1)
    inside = (rho <= r90) & (uh > 0)
    order = float(np.mean(vt[inside] / uh[inside])) if inside.any() else float("nan")  # nan: no map point there
    # profile over frames of the second half
    edges = np.linspace(0.0, 2.5e-3, 26)
    radii = 0.5 * (edges[1:] + edges[:-1])
    ang = 2 * np.pi * (np.arange(n_angles) + 0.5) / n_angles
    ring = np.stack([np.outer(radii, np.cos(ang)).ravel(), np.outer(radii, np.sin(ang)).ravel()], axis=1)
    k = tr.t.size
    frames = np.unique(np.linspace(k // 2, k - 1, FLOW_PROFILE_FRAMES).astype(int))
    vt_sum, w_sum = np.zeros(radii.size), np.zeros(radii.size)
    for i in frames:
        ri, vi = tr.r[i] * flip, tr.v[i] * flip
        ci = ri.mean(axis=0)
        pts = np.concatenate([ring + ci, np.full((ring.shape[0], 1), FLOW_HEIGHT * a)], axis=1)
        ui = field(pts, ri, vi)
        vti, _ = WF.azimuthal_component(jnp.asarray(pts), jnp.asarray(ui), jnp.asarray(ci))
        vt_sum += np.asarray(vti).reshape(radii.size, n_angles).mean(axis=1)
        w_sum += ui[:, 2].reshape(radii.size, n_angles).mean(axis=1)
    vt_prof, w_prof = vt_sum / frames.size, w_sum / frames.size
    peak = int(np.argmax(vt_prof))
    return dict(xs=xs, zs=zs, com=com, plane=u_plane, section=u_sec, radius=a, alpha_s=alpha_s, mean_phi=mean_phi,
                order=order, r90=r90, radii=radii, vt_profile=vt_prof, w_ring_profile=w_prof, frames=int(frames.size),
                v_peak=float(vt_prof[peak]), r_peak=float(radii[peak]),
                plane_speed_max=float(np.nanmax(np.linalg.norm(u_plane[..., :2], axis=-1))),
                w_up=float(np.nanmax(u_sec[..., 2])), w_down=float(np.nanmin(u_sec[..., 2])))


def flow_note(fl) -> str:
    """The report note on how the vortex's fluid field was computed and what it is not."""
    return (f"Fluid field: the reduced vortex's rollers (second half; maps: the last frame) as point forces and torques "
            f"above the no-slip wall (jaxsph.colloids.wall_flow; the rolling rate from v = alpha_s a Omega x z with alpha_s = "
            f"{fl['alpha_s']:g}), evaluated {FLOW_HEIGHT:g} a above the wall, above the rollers' tops. A Stokes "
            "(inertia-free) far-field picture: near a roller (a few radii) it is not the flow around a sphere, and an "
            "azimuthal forcing drives no axisymmetric overturning without inertia, so its vertical flow is the rollers' "
            "own local up- and down-flows. The full SPH model's 220-roller vortex (scenes.roller_cases.roller_ensemble) "
            "would give the real field; on a 2-core CPU it runs ~7 min per field period (40,768 particles) and was not run.")

