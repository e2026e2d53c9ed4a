"""Rigid colloids two-way coupled to the WCSPH fluid (paper Sec. II B, eq. 11).

Each colloid i is a cluster of SPH "member" particles that move rigidly with it.

State (``Colloids``, one row per colloid, all SI):

* ``R`` (nc, D) centre, ``V`` (nc, D) velocity;
* ``orient``: 2D the angle theta (nc,) [rad]; 3D a unit quaternion (nc, 4) = (w, x, y, z),
  renormalised after every update;
* ``omega``: 2D the scalar z angular velocity (nc,) [rad/s]; 3D the vector (nc, 3);
* ``force``/``torque``: total force/torque of the last evaluation (used by the KDK kicks);
  ``f_hydro``/``t_hydro``: their hydrodynamic parts (diagnostics: drag, torque).

Constant per-body data (``Bodies``, arrays, built once by ``make_bodies``):

* ``member_of`` (nm,) colloid index of each member, ``offsets`` (nm, D) body-frame
  offsets r_j - R_i at orientation 0;
* ``mass`` (nc,), ``inertia`` (nc,): 3D sphere M = rho_c 4/3 pi a^3, I = 2/5 M a^2;
  2D disk *per unit length* (SPH masses in 2D are per unit length): M = rho_c pi a^2,
  I = 1/2 M a^2. Both are isotropic, so Euler's equations reduce to I dOmega/dt = T
  (no gyroscopic term);
* ``moment_body`` (nc, D): magnetic moment in the body frame [A m^2];
* ``free_trans``/``free_rot`` (nc,) 1.0 where the body obeys Newton-Euler, 0.0 where its
  velocity/angular velocity is prescribed (kept at its initial value; used by the
  validation cases: a disk spun at fixed Omega, a disk held in place). ``free_trans`` may
  also be (nc, D) (given as (1, D) or (nc, D)), one flag per axis: e.g. (1, 1, 0) lets a sphere translate freely along
  the wall while its height is held (``validation.rollers.wall_rolling``).

Discretisation: the members are the points of the scene's cell-centred fluid lattice
(spacing dx) that lie strictly inside the radius, |x - R| < a; the fluid particles there
are removed. The member cluster then covers the disk/sphere area/volume to O(dx) and the
Adami no-slip surface sits close to r = a (checked by the validation cases).

Coupled step (KDK, same structure as ``integrate.make_step``; dt is one SPH step):

    V_{n+1/2} = V_n + dt/2 F_n / M,  Omega_{n+1/2} = Omega_n + dt/2 T_n / I
    R_{n+1} = R_n + dt V_{n+1/2};  theta += dt Omega (2D) | q <- exp(dt Omega / 2) q (3D)
    members: r_j = R + Q(orient) d_j,  v_j = V + Omega x (r_j - R)
    fluid:   v_{n+1/2}, r_{n+1}, rho_{n+1} exactly as in integrate.make_step (members are
             solid rows of make_terms: no-slip boundaries moving with v_j)
    F, T = sum_j f_j,  sum_j (r_j - R) x (f_j - f_j[rigid rotation])   (paper eq. 11; torque
             of the motion relative to the body, below) + external (AC field m x B,
             dipole-dipole force and torque, steric, confinement, gravity M g, optional
             constant force, wall contact)
    V_{n+1} = V_{n+1/2} + dt/2 F / M, ... ; members' v updated to the new rigid velocity.

The hydrodynamic force on member j is the exact reaction of the pair forces it exerts on
its fluid neighbours (``momentum_rate`` evaluated on the member rows with only fluid
neighbours kept), so fluid + colloids conserve total linear momentum to round-off.

No-slip on a moving body: the members are Adami wall particles, but their ghost velocity is
taken relative to the body's own rigid field, v_g = v_j - (v~_j - v_rigid(r~_j)), with v~_j and
r~_j the Shepard means of the member's fluid neighbours (``make_coupled_terms``). Adami's
2 v_j - v~_j is exact for translation but reads the rigid rotation between r_j and r~_j as slip.

Torque: the Morris viscous term is the Laplacian form mu lap(v) of the viscous force density,
right for incompressible flow, but the wall traction it transmits is mu (n . grad) v, not the
Newtonian mu (grad v + grad v^T) . n. The difference depends only on the surface velocity, so it
vanishes for the velocity *relative to the body's rigid motion*, and the rigid motion itself
carries no Newtonian stress. The torque is therefore the torque of the member forces minus the
torque of the same discrete Morris term evaluated on the body's rigid rotation (pair velocity
v_i - v_j = Omega x (r_i - r_j)): exactly zero when body and fluid co-rotate rigidly (tested).
Angular momentum is not conserved by Morris viscosity (its drift is measured in
``validation.colloids``).

Pressure closure (``Static.pressure_closure``, off by default; the roller scenes' option): a
uniform pressure exerts no net force on a closed body, and the symmetric pair sum gives none
either when the body's fluid neighbourhood is complete. Next to a wall it is not: no fluid
particle fits in the rest gap under a roller (~0.1 a, below dx), the pressure's share over the
gap is missing, and every unit of fluid pressure pushes the sphere into the wall (so the
buoyancy depends on the depth, and any drift of the mean pressure pushes the roller down). With
the closure, each body's force and torque leave out the pair sum evaluated with one pressure
p_ref for all its pairs, p_ref = the mean extrapolated pressure of its members that have fluid
neighbours (the shell mean of a linear field is its centre value); the fluid's own forces are
unchanged. A uniform pressure then gives no force, and the buoyancy no longer depends on the
depth (``experiments/rollers/roller_pressure_closure.py`` measures it). The momentum it leaves out goes,
physically, to the wall through the gap fluid; fluid + colloids then conserve momentum only up
to it. A drift of the mean pressure itself is removed at its source by ``Static.conserve_volume``
(``fluid.conserve_volume``); the two options are independent.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.colloids import contact, magnetics

from jaxsph.sph import neighbors
from jaxsph.errors import ConfigError, UnstableRunError
from jaxsph.sph.boundaries import wall_extrapolation
from jaxsph.sph.fluid import ETA2_FACTOR, Pairs, components, conserve_volume, pair_pass, tait_pressure
from jaxsph.sph.integrate import Forces, fluid_forces, make_terms, scan_steps
from jaxsph.sph.kernels import get_kernel
from jaxsph.sph.state import COLLOID, Params, SimState, Static


class Colloids(NamedTuple):
    R: jax.Array
    V: jax.Array
    orient: jax.Array
    omega: jax.Array
    force: jax.Array
    torque: jax.Array
    f_hydro: jax.Array
    t_hydro: jax.Array


class Bodies(NamedTuple):
    member_of: jax.Array  # (nm,) int32
    offsets: jax.Array  # (nm, D) body-frame offsets
    mass: jax.Array  # (nc,)
    inertia: jax.Array  # (nc,)
    radius: jax.Array  # (nc,)
    moment_body: jax.Array  # (nc, D) [A m^2]
    free_trans: jax.Array  # (nc,) 1.0 free, 0.0 prescribed
    free_rot: jax.Array  # (nc,)
    volume: jax.Array  # (nc,) member volume n_members dx^d (2D: area) [m^d]


class External(NamedTuple):
    """External drive of the colloids (array leaves: differentiable).

    AC field B(t) = b0 sin(2 pi f t) axis [T]; steric repulsion on (1.0) or off (0.0);
    harmonic confinement -2 kappa (R - centre) (kappa [N/m], 0 = off); gravity: the colloids
    feel M g with the fluid's body force g (buoyancy comes from the fluid pressure).
    """

    b0: jax.Array
    freq: jax.Array
    axis: jax.Array  # (D,) unit vector
    steric: jax.Array
    kappa: jax.Array
    centre: jax.Array  # (D,)
    wall: object = None  # optional contact.Wall: frictionless contact with a bottom wall (rollers)
    force: object = None  # optional (D,) constant extra force on every colloid [N] (2D: N/m), e.g. the
    #                       buoyant weight in a periodic box (``scenes.colloid_cases.sedimentation``)
    period: object = None  # optional (D,) periodic box lengths [m] (0 along open axes) for the colloid
    #                        pair terms (dipole, steric): minimum image; None = open (all-pairs as placed)


class CoupledState(NamedTuple):
    sim: SimState
    colloids: Colloids


def make_external(dim, *, b0=0.0, freq=0.0, axis=None, steric=True, kappa=0.0, centre=None, force=None,
                  dtype=None):
    """An ``External`` with a named field axis ('x', 'y', 'z') or an explicit vector; ``force``: an
    optional constant (D,) force on every colloid."""
    dtype = dtype or jnp.zeros(()).dtype
    names = {"x": 0, "y": 1, "z": 2}
    if axis is None:
        axis = "x"
    if isinstance(axis, str):
        if axis not in names or names[axis] >= dim:
            raise ConfigError(f"colloids.field_axis = {axis!r}: allowed values are "
                              f"{', '.join(list(names)[:dim])} (or a {dim}-vector)")
        vec = np.zeros(dim)
        vec[names[axis]] = 1.0
    else:
        vec = np.asarray(axis, float)
        if vec.shape != (dim,) or not np.all(np.isfinite(vec)) or np.linalg.norm(vec) == 0:
            raise ConfigError(f"colloids.field_axis = {axis!r}: must be 'x', 'y'"
                              f"{', z' if dim == 3 else ''} or a non-zero {dim}-vector")
        vec = vec / np.linalg.norm(vec)
    if not (np.isfinite(b0) and np.isfinite(freq) and freq >= 0 and kappa >= 0):
        raise ConfigError(f"colloids field b0 = {b0!r}, freq = {freq!r}, kappa = {kappa!r}: "
                          "must be finite, freq and kappa >= 0")
    f = lambda x: jnp.asarray(x, dtype)
    if force is not None:
        force = np.asarray(force, float)
        if force.shape != (dim,) or not np.all(np.isfinite(force)):
            raise ConfigError(f"colloids.force = {force.tolist()!r}: must be a finite {dim}-vector [N]")
        force = f(force)
    return External(f(b0), f(freq), f(vec), f(1.0 if steric else 0.0), f(kappa),
                    f(np.zeros(dim) if centre is None else centre), force=force)


# ----------------------------------------------------------------------------- geometry
def rotation(orient, dim):
    """Rotation matrices (nc, D, D) from angles (2D) or unit quaternions (3D)."""
    if dim == 2:
        c, s = jnp.cos(orient), jnp.sin(orient)
        return jnp.stack([jnp.stack([c, -s], -1), jnp.stack([s, c], -1)], -2)
    w, x, y, z = (orient[:, k] for k in range(4))
    return jnp.stack([
        jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def omega_cross(omega, d):
    """Omega x d for each row: 2D omega (n,) scalar, 3D (n, 3)."""
    if d.shape[-1] == 2:
        return omega[:, None] * jnp.stack([-d[:, 1], d[:, 0]], -1)
    return jnp.cross(omega, d)


def advance_orientation(orient, omega, dt, dim):
    """theta + dt omega (2D); q <- exp(dt omega / 2) q, renormalised (3D, world-frame omega)."""
    if dim == 2:
        return orient + dt * omega
    w2 = jnp.sum(omega * omega, -1)
    ok = w2 > 0
    wn = jnp.sqrt(jnp.where(ok, w2, 1.0))
    half = 0.5 * dt * jnp.where(ok, wn, 0.0)
    # sin(half)/|omega| = dt/2 sinc(half/pi), smooth at omega = 0
    s = 0.5 * dt * jnp.sinc(half / jnp.pi)
    dq = jnp.concatenate([jnp.cos(half)[:, None], s[:, None] * omega], -1)
    a0, av = dq[:, :1], dq[:, 1:]
    b0, bv = orient[:, :1], orient[:, 1:]
    q = jnp.concatenate([a0 * b0 - jnp.sum(av * bv, -1, keepdims=True),
                         a0 * bv + b0 * av + jnp.cross(av, bv)], -1)
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def member_kinematics(col: Colloids, bodies: Bodies, box, dim):
    """World positions (wrapped into the box), arms r_j - R and rigid velocities of the members."""
    rot = rotation(col.orient, dim)[bodies.member_of]  # (nm, D, D)
    arm = jnp.einsum("nij,nj->ni", rot, bodies.offsets)
    r = jnp.mod(col.R[bodies.member_of] + arm, box)
    v = col.V[bodies.member_of] + omega_cross(col.omega[bodies.member_of], arm)
    return r, arm, v


def _cross(a, b):
    return magnetics.cross(a, b)


# ----------------------------------------------------------------------------- forces
def external_forces(col: Colloids, bodies: Bodies, ext: External, params: Params, t, dim):
    """Magnetic (AC field torque m x B, dipole-dipole force and torque), steric,
    confinement and gravity forces/torques on the colloids, plus the bottom-wall contact
    (``jaxsph.colloids.contact``) when ``ext.wall`` is set."""
    nc = col.R.shape[0]
    m = jnp.einsum("nij,nj->ni", rotation(col.orient, dim), bodies.moment_body)
    b_ext = magnetics.ac_field(t, ext.b0, ext.freq, ext.axis)
    force = bodies.mass[:, None] * params.body_force
    if nc > 1:
        force = force + magnetics.dipole_forces(col.R, m, period=ext.period)
        mom = jnp.linalg.norm(bodies.moment_body, axis=-1)
        # steric scale from the largest moment / mean radius (the paper's identical colloids)
        force = force + ext.steric * magnetics.steric_forces(col.R, jnp.max(mom), jnp.mean(bodies.radius),
                                                             period=ext.period)
        torque = magnetics.dipole_torques(col.R, m, b_ext, period=ext.period)
    else:
        torque = magnetics.magnetic_torques(m, jnp.broadcast_to(b_ext, m.shape))
    force = force - 2.0 * ext.kappa * (col.R - ext.centre)
    if ext.wall is not None:
        force = force + contact.wall_forces(col.R, bodies.radius, ext.wall)
        if ext.wall.lubrication is not None and dim == 3:
            f_l, t_l = contact.lubrication_forces(col.R, col.V, col.omega, bodies.radius, ext.wall,
                                                  params.rho0 * params.nu)
            force, torque = force + f_l, torque + t_l
        if ext.wall.friction is not None and dim == 3:
            f_f, t_f = contact.friction_forces(col.R, col.V, col.omega, bodies.radius, ext.wall,
                                               params.rho0 * params.nu)
            force, torque = force + f_f, torque + t_f
    if ext.force is not None:
        force = force + ext.force
    return force, torque


def make_coupled_terms(static: Static, bodies_nm: int):
    """(geometry, continuity, forces, hydro) where hydro(geo, f, arm, bodies, nc) -> (F, T) and
    forces(geo, v, rho, mass, params, omega_m) takes the members' angular velocities (see below)."""
    geometry, continuity, _ = make_terms(static)
    cs = static.colloid_slice
    kernel = get_kernel(static.kernel)
    nf, nw, dim = static.n_fluid, static.n_wall, static.dim
    wl = static.solid_slice
    vol0 = static.dx**dim

    def forces(geo, v, rho, mass, params, omega_m) -> Forces:
        """As integrate.make_terms' forces (Adami walls for all solid rows), except that the members'
        no-slip ghost velocity is taken relative to the body's rigid field:
        v_g = v_j - (v~_j - v_rigid(r~_j)) = 2 v_j - v~_j + Omega x (r~_j - r_j), with v~_j, r~_j the
        Shepard means of the member's fluid neighbours. Adami's 2 v_j - v~_j is exact for a
        translating wall but reads the rigid rotation between r_j and r~_j as slip."""
        geo_f, geo_w = geo
        p = tait_pressure(rho, params)
        wall = wall_extrapolation(geo_w, v[wl], v, rho, p, params, static)
        rows = slice(nw, nw + static.n_colloid)  # member rows inside the solid rows
        ghost = wall.v_ghost.at[rows].add(-omega_cross(omega_m, wall.mean_dr[rows]))
        p = p.at[wl].set(wall.p)
        rho = rho.at[wl].set(wall.rho)
        v_visc = v.at[wl].set(ghost)
        return fluid_forces(static, geo_f, v_visc, rho, p, mass.at[wl].set(rho[wl] * vol0), mass, params)

    def hydro(r, idx, f, arm, omega, bodies: Bodies, params: Params):
        """(F, T) of the bodies: the pair forces of the member rows with their fluid neighbours, the
        torque less that of the Morris term on the body's own rigid rotation (module docstring)."""
        eta2 = ETA2_FACTOR * params.h**2
        two_mu = 2.0 * params.rho0 * params.nu
        pairs = Pairs(r[cs], r, idx[cs], tuple(static.box), static.cutoff, kernel, params.h, nf)

        def fn(g, i, j):
            v_i, rho_i, p_i, om_i = i
            v_j, m_j, pr_j, mrho_j, inv_rho2_j = j[:dim], j[dim], j[dim + 1], j[dim + 2], j[dim + 3]
            pterm = m_j * ((p_i / rho_i**2)[:, None] + pr_j) * g.gs
            visc = mrho_j * (two_mu / rho_i)[:, None] * g.gs * g.r2 / (g.r2 + eta2)
            # the pair velocity difference of the rigid rotation, v_i - v_j = Omega x (r_i - r_j)
            if dim == 2:
                rot = (-om_i[:, None] * g.dr[1], om_i[:, None] * g.dr[0])
            else:
                rot = tuple(om_i[:, (a + 1) % 3, None] * g.dr[(a + 2) % 3] - om_i[:, (a + 2) % 3, None] * g.dr[(a + 1) % 3]
                            for a in range(3))
            # the pressure term with p_i = p_j = 1 Pa (for the pressure closure)
            unit = m_j * ((1.0 / rho_i**2)[:, None] + inv_rho2_j) * g.gs
            vec = lambda f: jnp.stack([jnp.sum(f(a), axis=1) for a in range(dim)], -1)
            return (vec(lambda a: visc * (v_i[:, a][:, None] - v_j[a]) - pterm * g.dr[a]),
                    vec(lambda a: visc * rot[a]), vec(lambda a: -unit * g.dr[a]), jnp.any(g.mask, axis=1))

        cols = components(f.v_visc) + (f.mass, f.p / f.rho**2, f.mass / f.rho, 1.0 / f.rho**2)
        acc, acc_rigid, per_unit_p, wet = pair_pass(
            pairs, fn, (f.v_visc[cs], f.rho[cs], f.p[cs], omega[bodies.member_of]), cols)
        fj = f.mass[cs][:, None] * acc
        nc = bodies.mass.shape[0]
        if static.pressure_closure:
            fj = fj - _uniform_pressure_response(per_unit_p, wet, f, cs, bodies, nc)
        F = jax.ops.segment_sum(fj, bodies.member_of, nc)
        T = jax.ops.segment_sum(_cross(arm, fj - f.mass[cs][:, None] * acc_rigid), bodies.member_of, nc)
        return F, T

    return geometry, continuity, forces, hydro


def _uniform_pressure_response(per_unit_p, wet, f, cs, bodies: Bodies, nc):
    """(nm, D) force on each member from a pressure equal to its body's reference pressure
    everywhere (module docstring, "Pressure closure"): the same symmetric pair sum as
    ``momentum_rate``'s pressure term with p_i = p_j = p_ref of the body (per_unit_p: that sum per
    unit pressure [m/s^2 / Pa]; wet: the members with fluid neighbours). p_ref is the mean
    extrapolated pressure of the body's members that have fluid neighbours (the shell mean of a
    linear field is its value at the centre)."""
    wet = wet.astype(f.p.dtype)
    n_wet = jax.ops.segment_sum(wet, bodies.member_of, nc)
    p_ref = jax.ops.segment_sum(wet * f.p[cs], bodies.member_of, nc) / jnp.maximum(n_wet, 1.0)
    return f.mass[cs][:, None] * per_unit_p * p_ref[bodies.member_of][:, None]


def _set_members(P, static, r_m, v_m):
    cs = static.colloid_slice
    return P._replace(r=P.r.at[cs].set(r_m), v=P.v.at[cs].set(v_m))


def _trans_gain(bodies: Bodies, h):
    """h free_trans / M as an (nc, 1) or (nc, D) factor (per-axis flags: ``Bodies``)."""
    ft = bodies.free_trans
    ft = ft[:, None] if ft.ndim == 1 else ft
    return h * ft / bodies.mass[:, None]


def make_coupled_step(static: Static, bodies: Bodies):
    """step(cstate, nbrs, params, ext, dt) -> (cstate, nbrs): one coupled KDK step (pure)."""
    if static.n_colloid != bodies.member_of.shape[0]:
        raise ConfigError(f"static.n_colloid = {static.n_colloid} but the bodies have "
                          f"{bodies.member_of.shape[0]} members")
    geometry, continuity, forces, hydro = make_coupled_terms(static, static.n_colloid)
    nf, dim = static.n_fluid, static.dim

    def step(cs: CoupledState, nbrs, params: Params, ext: External, dt):
        state, col = cs
        P = state.particles
        box = jnp.asarray(static.box, P.r.dtype)
        # (a) colloid half kick + drift
        kick_v = _trans_gain(bodies, 0.5 * dt)
        V = col.V + kick_v * col.force
        inv_i = 0.5 * dt * bodies.free_rot / bodies.inertia
        om = col.omega + (inv_i if dim == 2 else inv_i[:, None]) * col.torque
        R = jnp.mod(col.R + dt * V, box)
        orient = advance_orientation(col.orient, om, dt, dim)
        col = col._replace(R=R, V=V, orient=orient, omega=om)
        # (b) members rigidly
        r_m, arm, v_m = member_kinematics(col, bodies, box, dim)
        # (c) fluid step (as integrate.make_step); solids keep their prescribed velocity
        is_fluid = (jnp.arange(P.r.shape[0]) < nf)[:, None]
        v_half = jnp.where(is_fluid, P.v + 0.5 * dt * P.acc, P.v)
        r_new = jnp.where(is_fluid, jnp.mod(P.r + dt * v_half, box), jnp.mod(P.r + dt * P.v, box))
        P = _set_members(P._replace(r=r_new, v=v_half), static, r_m, v_m)
        nbrs = neighbors.update(nbrs, P.r)
        geo = geometry(P.r, nbrs.idx, params)
        rho = P.rho.at[:nf].add(dt * continuity(geo, P.v, P.rho, P.mass, params))
        if static.conserve_volume:
            rho = rho.at[:nf].set(conserve_volume(P.rho[:nf], rho[:nf], P.mass[:nf]))
        f = forces(geo, P.v, rho, P.mass, params, col.omega[bodies.member_of])
        # (d) force / torque reduction + external
        F_h, T_h = hydro(P.r, nbrs.idx, f, arm, col.omega, bodies, params)
        F_e, T_e = external_forces(col, bodies, ext, params, state.t + dt, dim)
        F, T = F_h + F_e, T_h + T_e
        # (e) second half kick
        V = col.V + kick_v * F
        om = col.omega + (inv_i if dim == 2 else inv_i[:, None]) * T
        col = col._replace(V=V, omega=om, force=F, torque=T, f_hydro=F_h, t_hydro=T_h)
        v_new = jnp.where(is_fluid, P.v + 0.5 * dt * f.acc, P.v)
        _, _, v_m = member_kinematics(col, bodies, box, dim)
        r_fin = P.r
        if f.shift is not None:
            r_fin = jnp.mod(r_fin.at[:nf].add(f.shift), box)
        P = P._replace(r=r_fin, v=v_new.at[static.colloid_slice].set(v_m), rho=f.rho, acc=f.acc)
        return CoupledState(SimState(P, state.t + dt, state.step + 1), col), nbrs

    return step


def make_coupled_prime(static: Static, bodies: Bodies):
    """prime(cstate, nbrs, params, ext) -> cstate with a_n, F_n, T_n of the current state."""
    geometry, _, forces, hydro = make_coupled_terms(static, static.n_colloid)

    def prime(cs: CoupledState, nbrs, params, ext):
        state, col = cs
        P = state.particles
        box = jnp.asarray(static.box, P.r.dtype)
        r_m, arm, v_m = member_kinematics(col, bodies, box, static.dim)
        P = _set_members(P, static, r_m, v_m)
        geo = geometry(P.r, nbrs.idx, params)
        f = forces(geo, P.v, P.rho, P.mass, params, col.omega[bodies.member_of])
        F_h, T_h = hydro(P.r, nbrs.idx, f, arm, col.omega, bodies, params)
        F_e, T_e = external_forces(col, bodies, ext, params, state.t, static.dim)
        col = col._replace(force=F_h + F_e, torque=T_h + T_e, f_hydro=F_h, t_hydro=T_h)
        return CoupledState(state._replace(particles=P._replace(acc=f.acc, rho=f.rho)), col)

    return prime


def make_coupled_rollout(static: Static, bodies: Bodies, n_steps: int, *, remat: bool | int = False):
    """rollout(cstate, nbrs, params, ext, dt) -> (cstate, nbrs, overflow); primes first (idempotent).
    ``remat``: what reverse mode stores (``integrate.scan_steps``)."""
    step = make_coupled_step(static, bodies)
    prime = make_coupled_prime(static, bodies)

    def rollout(cs, nbrs, params, ext, dt):
        cs = prime(cs, nbrs, params, ext)
        cs, nbrs = scan_steps(lambda c: step(*c, params, ext, dt), (cs, nbrs), n_steps, remat)
        return cs, nbrs, nbrs.did_buffer_overflow

    return rollout


class CoupledSimulator:
    """Host driver: jitted chunks of coupled steps; neighbour overflow -> reallocate, redo.

    ``record`` (optional) maps a CoupledState to a small pytree stored every step of a chunk
    (e.g. the hydrodynamic torque), returned stacked by ``advance``.
    """

    def __init__(self, static, bodies, params, ext, dt, *, record=None,
                 max_reallocations=neighbors.MAX_REALLOCATIONS):
        self.static, self.bodies, self.params, self.ext, self.dt = static, bodies, params, ext, dt
        self.neighbor_fn = neighbors.make_neighbor_fn(static, neighbors.default_settings(static))
        self.extra_capacity = 0
        self.max_reallocations = max_reallocations
        step = make_coupled_step(static, bodies)
        record = record or (lambda cs: ())

        def chunk(cs, nbrs, params, ext, dt, n_steps):
            def body(carry, _):
                c, nb = step(*carry, params, ext, dt)
                return (c, nb), record(c)

            (cs, nbrs), rec = jax.lax.scan(body, (cs, nbrs), None, length=n_steps)
            return cs, nbrs, rec

        self._chunk = jax.jit(chunk, static_argnames=("n_steps",))
        self._prime = jax.jit(make_coupled_prime(static, bodies))

    def allocate(self, cs: CoupledState):
        return neighbors.allocate(self.neighbor_fn, cs.sim.particles.r, self.extra_capacity)

    def advance(self, cs: CoupledState, nbrs, n_steps: int):
        fresh = int(cs.sim.step) == 0
        for _ in range(self.max_reallocations + 1):
            start = self._prime(cs, nbrs, self.params, self.ext) if fresh else cs
            out, nb, rec = self._chunk(start, nbrs, self.params, self.ext, self.dt, n_steps)
            if not bool(nb.did_buffer_overflow):
                if not bool(jnp.all(jnp.isfinite(out.sim.particles.v))):
                    raise UnstableRunError(f"coupled run went non-finite in the chunk starting at "
                                           f"step {int(cs.sim.step)}", int(cs.sim.step))
                return out, nb, rec
            self.extra_capacity = neighbors.grown_extra_capacity(nbrs.idx.shape[1], self.extra_capacity)
            nbrs = self.allocate(cs)
        raise UnstableRunError("neighbour list still overflows after reallocations", int(cs.sim.step))


# ----------------------------------------------------------------------------- building
def carve(fluid_r, centres, radii, box, dx, dim, periodic):
    """Split lattice points into fluid and members; checks the colloid layout.

    Returns (keep_mask, member_index_lists). Raises ConfigError for overlapping colloids,
    colloids outside the fluid domain, or radii holding no lattice point.
    """
    centres = np.asarray(centres, float).reshape(-1, dim)
    radii = np.broadcast_to(np.asarray(radii, float), (len(centres),)).copy()
    box = np.asarray(box, float)
    if np.any(~np.isfinite(radii)) or np.any(radii <= 0):
        raise ConfigError(f"colloids.radius = {radii.tolist()!r}: must be positive")
    lo, hi = fluid_r.min(0) - 0.5 * dx, fluid_r.max(0) + 0.5 * dx
    for i, (c, a) in enumerate(zip(centres, radii)):
        for d in range(dim):
            inside = (c[d] - a >= lo[d] - 1e-12 and c[d] + a <= hi[d] + 1e-12) if not periodic[d] else \
                (lo[d] <= c[d] <= hi[d])
            if not inside:
                raise ConfigError(f"colloids.centres[{i}] = {c.tolist()}: colloid of radius {a:g} "
                                  f"is not inside the fluid domain along axis {d} ([{lo[d]:g}, {hi[d]:g}])")
    for i in range(len(centres)):
        for j in range(i + 1, len(centres)):
            dr = centres[j] - centres[i]
            dr = np.where(periodic, dr - box * np.round(dr / box), dr)
            if np.linalg.norm(dr) < radii[i] + radii[j]:
                raise ConfigError(f"colloids.centres[{i}] and [{j}] overlap: distance "
                                  f"{np.linalg.norm(dr):.4g} < sum of radii {radii[i] + radii[j]:.4g}")
    keep = np.ones(len(fluid_r), bool)
    members = []
    for i, (c, a) in enumerate(zip(centres, radii)):
        dr = fluid_r - c
        dr = np.where(periodic, dr - box * np.round(dr / box), dr)
        inside = np.sum(dr * dr, -1) < a * a
        if not inside.any():
            raise ConfigError(f"colloids.radius = {a:g}: too small to hold any member particle at "
                              f"spacing dx = {dx:g} (need radius > {0.5 * dx * np.sqrt(dim):.3g}, "
                              f"and >= 4 dx for accuracy)")
        members.append((np.nonzero(inside)[0], dr[inside]))
        keep &= ~inside
    return keep, centres, radii, members


def make_bodies(centres, radii, members, *, density, moments, dim, dx, free_trans=True, free_rot=True,
                dtype=None):
    """Bodies from the carve() output. density [kg/m^3]; moments (nc, D) body frame [A m^2]."""
    dtype = dtype or jnp.zeros(()).dtype
    nc = len(centres)
    moments = np.broadcast_to(np.asarray(moments, float), (nc, dim))
    if density <= 0 or not np.isfinite(density):
        raise ConfigError(f"colloids.density = {density!r}: must be positive")
    if dim == 2:
        mass = density * np.pi * radii**2  # per unit length
        inertia = 0.5 * mass * radii**2
    else:
        mass = density * 4.0 / 3.0 * np.pi * radii**3
        inertia = 0.4 * mass * radii**2
    member_of = np.concatenate([np.full(len(idx), i) for i, (idx, _) in enumerate(members)])
    offsets = np.concatenate([off for _, off in members])
    flag = lambda x: jnp.asarray(np.broadcast_to(np.asarray(x, float), (nc,)), dtype)
    ft = np.asarray(free_trans, float)
    if ft.ndim == 2 and ft.shape[0] in (1, nc) and ft.shape[1] == dim:
        flag_t = jnp.asarray(np.broadcast_to(ft, (nc, dim)), dtype)  # one flag per axis
    elif ft.ndim <= 1 and ft.size in (1, nc):
        flag_t = flag(ft)
    else:
        raise ConfigError(f"colloids.free_trans shape {ft.shape}: allowed a scalar, ({nc},) per body, "
                          f"or (1, {dim}) / ({nc}, {dim}) per axis")
    f = lambda x: jnp.asarray(x, dtype)
    return Bodies(jnp.asarray(member_of, jnp.int32), f(offsets), f(mass), f(inertia), f(radii), f(moments),
                  flag_t, flag(free_rot), f([len(idx) * dx**dim for idx, _ in members]))


def make_colloids(centres, dim, *, V=None, omega=None, dtype=None):
    dtype = dtype or jnp.zeros(()).dtype
    nc = len(centres)
    f = lambda x: jnp.asarray(x, dtype)
    orient = np.zeros(nc) if dim == 2 else np.tile([1.0, 0, 0, 0], (nc, 1))
    om_shape = (nc,) if dim == 2 else (nc, 3)
    V = np.zeros((nc, dim)) if V is None else np.broadcast_to(np.asarray(V, float), (nc, dim))
    omega = np.zeros(om_shape) if omega is None else np.broadcast_to(np.asarray(omega, float), om_shape)
    zf, zt = np.zeros((nc, dim)), np.zeros(om_shape)
    return Colloids(f(centres), f(V), f(orient), f(omega), f(zf), f(zt), f(zf), f(zt))


def total_momentum(cs: CoupledState, static: Static, bodies: Bodies):
    """Fluid momentum + colloid momentum M V (walls excluded), (D,)."""
    P = cs.sim.particles
    fl = static.fluid_slice
    return jnp.sum(P.mass[fl][:, None] * P.v[fl], 0) + jnp.sum(bodies.mass[:, None] * cs.colloids.V, 0)


def total_angular_momentum(cs: CoupledState, static: Static, bodies: Bodies, origin=None):
    """Fluid sum m (r - o) x v + colloids M (R - o) x V + I Omega about ``origin`` (default: the box
    centre), lever arms minimum-imaged; 2D the z component, 3D a 3-vector. Not conserved exactly:
    Morris viscous pair forces lie along v_ij, not r_ij (see ``validation.colloids``)."""
    P = cs.sim.particles
    fl = static.fluid_slice
    box = jnp.asarray(static.box, P.r.dtype)
    o = 0.5 * box if origin is None else jnp.asarray(origin, P.r.dtype)
    per = jnp.asarray(static.periodic)

    def arm(r):
        d = r - o
        return jnp.where(per, d - box * jnp.round(d / box), d)

    col = cs.colloids
    lf = jnp.sum(P.mass[fl][:, None] * _as3(_cross(arm(P.r[fl]), P.v[fl])), 0)
    lc = jnp.sum(bodies.mass[:, None] * _as3(_cross(arm(col.R), col.V)), 0)
    spin = bodies.inertia[:, None] * _as3(col.omega)
    total = lf + lc + jnp.sum(spin, 0)
    return total[0] if static.dim == 2 else total


def _as3(x):
    return x[:, None] if x.ndim == 1 else x


__all__ = ["Bodies", "Colloids", "CoupledSimulator", "CoupledState", "External", "COLLOID", "carve",
           "make_bodies", "make_colloids", "make_coupled_prime", "make_coupled_rollout", "make_coupled_step",
           "make_external", "member_kinematics", "total_angular_momentum", "total_momentum"]


class ColloidScene(NamedTuple):
    """What the colloid scene builders return (``state`` holds fluid and colloids)."""

    state: CoupledState
    params: Params
    static: Static
    bodies: Bodies
    ext: External
