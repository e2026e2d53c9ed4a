"""Scene builders with rigid colloids (see ``jaxsph.colloids.rigid``); they return ``rigid.ColloidScene``.

Nondimensional unless stated: body radius a = 1, fluid density rho0 = 1, kinematic viscosity
nu = 1 (so mu = 1). Particles sit on the cell-centred lattice of spacing dx = a / n_radius;
lattice points with |x - R| < a become colloid members.

* ``rotating_sphere`` (2D disk / 3D sphere): spun at fixed Omega (3D about z) inside a concentric
  fixed no-slip wall of radius R_o = outer_ratio * a (circular / spherical Couette; exact torque
  in ``validation.colloids.couette_torque``).
* ``shear_spin`` (2D): a torque-free disk held at the centre of a plane Couette flow between
  walls moving at -/+ U/2 (gap H = gap_ratio * a, periodic length = period_ratio * a); Stokes
  reference for that confined periodic row in ``validation.colloids.confined_shear_reference``
  (-> -gamma_dot / 2 when unconfined).
* ``stokes_drag`` (2D / 3D): a disk / sphere held fixed in a periodic square / cube, fluid driven
  past it by a body force (square array of cylinders / simple-cubic array of spheres).
* ``sedimentation`` (2D / 3D): a free body settling in a periodic box, its buoyant weight
  balanced by a uniform back-force on the fluid (zero net external force).
* ``colloid_box``: fluid and free colloids in a fully periodic box (momentum conservation,
  magnetic drive).

These scenes are stepped by ``rigid.CoupledSimulator`` and listed in
``jaxsph.scenes.COLLOID_SCENES`` (``jaxsph validate`` and ``jaxsph run`` configs name them).
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from jaxsph.colloids import rigid
from jaxsph.errors import ConfigError
from jaxsph.scenes.fluid_cases import (H_OVER_DX, _common, _int_at_least, _nonneg, _positive, lattice)
from jaxsph.sph.kernels import get_kernel
from jaxsph.sph.state import COLLOID, FLUID, WALL, Static, make_params, make_particles, make_state


def _assemble(fluid_r, fluid_v, wall_r, wall_v, member_r, member_v, rho0, dx, dim, dtype):
    parts = [np.reshape(x, (-1, dim)) for x in (fluid_r, wall_r, member_r)]
    vels = [np.reshape(x, (-1, dim)) for x in (fluid_v, wall_v, member_v)]
    n = [len(p) for p in parts]
    kind = np.concatenate([np.full(n[0], FLUID), np.full(n[1], WALL), np.full(n[2], COLLOID)])
    r, v = np.concatenate(parts), np.concatenate(vels)
    P = make_particles(r, v, np.full(len(r), rho0), np.full(len(r), rho0 * dx**dim), kind, dtype=dtype)
    return P, n


def _finish(name, dim, fluid_r, fluid_v, wall_r, wall_v, centres, radii, members, *, box, periodic, kernel,
            h, dx, rho0, nu, c0, dtype, density, moments, free_trans, free_rot, V0=None, omega0=None,
            ext=None, shifting=0.0):
    bodies = rigid.make_bodies(centres, radii, members, density=density, moments=moments, dim=dim, dx=dx,
                               free_trans=free_trans, free_rot=free_rot, dtype=dtype)
    col = rigid.make_colloids(centres, dim, V=V0, omega=omega0, dtype=dtype)
    box_j = jnp.asarray(box, dtype)
    r_m, _, v_m = rigid.member_kinematics(col, bodies, box_j, dim)
    P, (n_f, n_w, n_c) = _assemble(fluid_r, fluid_v, wall_r, wall_v, np.asarray(r_m), np.asarray(v_m), rho0,
                                   dx, dim, dtype)
    params = make_params(rho0=rho0, c0=c0, nu=nu, h=h, body_force=[0.0] * dim, dtype=dtype)
    static = Static(dim=dim, n_fluid=n_f, n_wall=n_w, n_colloid=n_c, box=tuple(float(b) for b in box),
                    periodic=tuple(periodic), kernel=kernel, dx=dx, cutoff=get_kernel(kernel).support * h,
                    shifting=shifting, name=name)
    ext = ext if ext is not None else rigid.make_external(dim, dtype=dtype)
    return rigid.ColloidScene(rigid.CoupledState(make_state(P), col), params, static, bodies, ext)


def rotating_sphere(*, dim: int = 2, n_radius: int = 6, outer_ratio: float = 3.0, omega: float = 0.1,
                    nu: float = 1.0, rho0: float = 1.0, c0: float = 0.0, kernel: str = "quintic",
                    h_factor: float = 0.0, dtype: str = "float32") -> rigid.ColloidScene:
    """Disk (2D) or sphere (3D) of radius 1 spun at fixed ``omega`` (3D: about z) inside a fixed
    concentric no-slip wall of radius ``outer_ratio``.

    c0 = 0 picks max(10 omega a, 2 nu / h) (acoustic step = viscous step).
    """
    kern, dt_ = _common(kernel, dtype, dim)
    for k, v in dict(outer_ratio=outer_ratio, nu=nu, rho0=rho0).items():
        _positive(k, v)
    _nonneg("c0", c0), _nonneg("h_factor", h_factor)
    _int_at_least("n_radius", n_radius, 1)
    if outer_ratio <= 1.5:
        raise ConfigError(f"scene.outer_ratio = {outer_ratio!r}: must be > 1.5 (outer wall radius / body radius)")
    a = 1.0
    dx = a / n_radius
    h = (h_factor or H_OVER_DX[kernel]) * dx
    cutoff = kern.support * h
    nl = int(math.ceil(cutoff / dx - 1e-9))
    ro = outer_ratio * a
    half = int(math.ceil(ro / dx)) + nl + int(math.ceil(2 * cutoff / dx))
    side = 2 * half * dx
    pts = lattice([2 * half] * dim, dx)
    c = np.full(dim, side / 2)
    rr = np.linalg.norm(pts - c, axis=-1)
    fluid_all = pts[rr < ro]
    wall = pts[(rr >= ro) & (rr < ro + nl * dx)]
    keep, centres, radii, members = rigid.carve(fluid_all, [c], a, (side,) * dim, dx, dim, (False,) * dim)
    fluid = fluid_all[keep]
    c0 = c0 or max(10 * omega * a, 2 * nu / h)
    omega0 = omega if dim == 2 else [0.0, 0.0, omega]
    return _finish("rotating_sphere", dim, fluid, np.zeros_like(fluid), wall, np.zeros_like(wall), centres, radii,
                   members, box=(side,) * dim, periodic=(False,) * dim, kernel=kernel, h=h, dx=dx, rho0=rho0,
                   nu=nu, c0=c0, dtype=dt_, density=rho0, moments=0.0, free_trans=0.0, free_rot=0.0,
                   omega0=omega0)


def shear_spin(*, n_radius: int = 4, gap_ratio: float = 10.0, period_ratio: float = 10.0, shear_rate: float = 0.01,
               nu: float = 1.0, rho0: float = 1.0, c0: float = 0.0, density_ratio: float = 1.0,
               kernel: str = "quintic", h_factor: float = 0.0, dtype: str = "float32") -> rigid.ColloidScene:
    """Torque-free disk (radius 1, held at the channel centre, free to rotate) in plane Couette flow.

    Walls y = 0 and y = H move at -U/2 and +U/2 along x, U = shear_rate H; the fluid starts
    with the linear profile, the disk at rest. c0 = 0 picks max(10 U / 2, 2 nu / h). The default
    shear rate keeps the channel Reynolds number shear_rate H^2 / nu at 1 (Stokes reference).
    """
    kern, dt_ = _common(kernel, dtype, 2)
    for k, v in dict(gap_ratio=gap_ratio, period_ratio=period_ratio, shear_rate=shear_rate, nu=nu, rho0=rho0,
                     density_ratio=density_ratio).items():
        _positive(k, v)
    _nonneg("c0", c0), _nonneg("h_factor", h_factor)
    _int_at_least("n_radius", n_radius, 1)
    a = 1.0
    dx = a / n_radius
    h = (h_factor or H_OVER_DX[kernel]) * dx
    cutoff = kern.support * h
    nl = int(math.ceil(cutoff / dx - 1e-9))
    ny = int(round(gap_ratio * n_radius))
    nx = int(round(period_ratio * n_radius))
    H, Lx = ny * dx, nx * dx
    if Lx < 2.5 * cutoff:
        raise ConfigError(f"scene.period_ratio = {period_ratio!r}: periodic length below 2.5 kernel supports")
    pad = nl * dx + 2 * cutoff
    fluid_all = lattice([nx, ny], dx, origin=[0.0, pad])
    bottom = lattice([nx, nl], dx, origin=[0.0, pad - nl * dx])
    top = lattice([nx, nl], dx, origin=[0.0, pad + H])
    U = shear_rate * H
    walls = np.concatenate([bottom, top])
    wall_v = np.zeros_like(walls)
    wall_v[: len(bottom), 0] = -U / 2
    wall_v[len(bottom):, 0] = U / 2
    c = np.array([Lx / 2, pad + H / 2])
    box = (Lx, H + 2 * pad)
    keep, centres, radii, members = rigid.carve(fluid_all, [c], a, box, dx, 2, (True, False))
    fluid = fluid_all[keep]
    fv = np.zeros_like(fluid)
    fv[:, 0] = shear_rate * (fluid[:, 1] - c[1])
    c0 = c0 or max(10 * U / 2, 2 * nu / h)
    return _finish("shear_spin", 2, fluid, fv, walls, wall_v, centres, radii, members, box=box,
                   periodic=(True, False), kernel=kernel, h=h, dx=dx, rho0=rho0, nu=nu, c0=c0, dtype=dt_,
                   density=density_ratio * rho0, moments=0.0, free_trans=0.0, free_rot=1.0)


def colloid_box(*, dim: int = 2, n: int = 40, L: float = 1.0, radius: float = 0.1, centres: tuple = (),
                velocities: tuple = (), U: float = 1.0, re: float = 20.0, rho0: float = 1.0, c0: float = 0.0,
                density_ratio: float = 1.0, moment: float = 0.0, moment_axis: str = "x", b0: float = 0.0,
                freq: float = 0.0, field_axis: str = "y", steric: bool = True, kernel: str = "quintic",
                h_factor: float = 0.0, seed: int = 0, dtype: str = "float32") -> rigid.ColloidScene:
    """Free colloids in a fully periodic box of n^dim lattice sites, fluid stirred by a random
    divergence-free field of amplitude ~U (nu = U L / re).

    centres: ((x, y[, z]), ...) in units of L (default: two colloids on the diagonal);
    velocities: initial colloid velocities (default: opposite, 0.3 U); moment [A m^2] >= 0
    along ``moment_axis`` in the body frame; AC field b0 sin(2 pi freq t) along ``field_axis``.
    """
    kern, dt_ = _common(kernel, dtype, dim)
    for k, v in dict(L=L, radius=radius, U=U, re=re, rho0=rho0, density_ratio=density_ratio).items():
        _positive(k, v)
    _nonneg("c0", c0), _nonneg("h_factor", h_factor), _nonneg("freq", freq)
    if not (isinstance(moment, (int, float)) and math.isfinite(moment) and moment >= 0):
        raise ConfigError(f"scene.moment = {moment!r}: must be a finite number >= 0 [A m^2]")
    _int_at_least("n", n, 8)
    dx = L / n
    h = (h_factor or H_OVER_DX[kernel]) * dx
    pts = lattice([n] * dim, dx)
    if not centres:
        centres = [[0.3] * dim, [0.7] * dim]
    centres = np.asarray(centres, float) * L
    if centres.ndim != 2 or centres.shape[1] != dim:
        raise ConfigError(f"scene.centres = {centres.tolist()!r}: expected a list of {dim}-vectors")
    if not velocities:
        velocities = np.zeros_like(centres)
        velocities[:, 0] = 0.3 * U * np.where(np.arange(len(centres)) % 2 == 0, 1.0, -1.0)
    velocities = np.broadcast_to(np.asarray(velocities, float), centres.shape)
    box = (L,) * dim
    keep, centres, radii, members = rigid.carve(pts, centres, radius, box, dx, dim, (True,) * dim)
    fluid = pts[keep]
    rng = np.random.default_rng(seed)
    v = np.zeros_like(fluid)
    k0 = 2 * np.pi / L
    for _ in range(4):
        kvec = rng.integers(-2, 3, size=dim).astype(float)
        if not kvec.any():
            kvec[0] = 1.0
        amp = rng.normal(size=dim)
        amp -= amp @ kvec / (kvec @ kvec) * kvec
        v += np.outer(np.sin(k0 * fluid @ kvec + rng.uniform(0, 2 * np.pi)), amp)
    v *= U / np.sqrt((v**2).sum(-1)).max()
    names = {"x": 0, "y": 1, "z": 2}
    if moment_axis not in names or names[moment_axis] >= dim:
        raise ConfigError(f"scene.moment_axis = {moment_axis!r}: allowed values are {', '.join(list(names)[:dim])}")
    mvec = np.zeros(dim)
    mvec[names[moment_axis]] = moment
    ext = rigid.make_external(dim, b0=b0, freq=freq, axis=field_axis, steric=steric, dtype=dt_)
    ext = ext._replace(period=jnp.asarray(box, dt_))  # the pair terms see the nearest periodic copy
    c0 = c0 or 10.0 * U
    omega0 = None
    return _finish("colloid_box", dim, fluid, v, np.zeros((0, dim)), np.zeros((0, dim)), centres, radii, members,
                   box=box, periodic=(True,) * dim, kernel=kernel, h=h, dx=dx, rho0=rho0, nu=U * L / re, c0=c0,
                   dtype=dt_, density=density_ratio * rho0, moments=mvec, free_trans=1.0, free_rot=1.0,
                   V0=velocities, omega0=omega0, ext=ext)


def nominal_fraction(a, L, dim):
    """Solid fraction of one disk (2D, pi a^2 / L^2) or sphere (3D, 4/3 pi a^3 / L^3) in a cell of side L."""
    return math.pi * a**2 / L**2 if dim == 2 else 4.0 / 3.0 * math.pi * a**3 / L**3


def _array_speed_estimate(force, a, L, dim, mu):
    """Superficial speed of a periodic array carrying ``force`` per cell G tau (dilute Hasimoto series
    to O(c); only a starting guess: the validation uses the full series)."""
    c = nominal_fraction(a, L, dim)
    if dim == 2:
        return force / (4 * math.pi * mu) * (-0.5 * math.log(c) - 0.738 + c)
    return force / (6 * math.pi * mu * a) * (1 - 1.7601 * c ** (1 / 3) + c)


def _body_in_periodic_box(kern, kernel, dim, n_radius, box_ratio, h_factor, c0):
    """Lattice of a periodic square/cube of side box_ratio * a (a = 1) with one body carved at its
    centre: (a, dx, h, L, fluid positions, centres, radii, members)."""
    _nonneg("c0", c0), _nonneg("h_factor", h_factor)
    _int_at_least("n_radius", n_radius, 1)
    a = 1.0
    dx = a / n_radius
    h = (h_factor or H_OVER_DX[kernel]) * dx
    n = int(round(box_ratio * n_radius))
    L = n * dx
    if L < 2.5 * kern.support * h or L <= 2.2 * a:
        raise ConfigError(f"scene.box_ratio = {box_ratio!r}: box too small for the body and the kernel")
    pts = lattice([n] * dim, dx)
    keep, centres, radii, members = rigid.carve(pts, [[L / 2] * dim], a, (L,) * dim, dx, dim, (True,) * dim)
    return a, dx, h, L, pts[keep], centres, radii, members


def stokes_drag(*, dim: int = 2, n_radius: int = 4, box_ratio: float = 10.0, g: float = 1e-3, nu: float = 1.0,
                rho0: float = 1.0, c0: float = 0.0, kernel: str = "quintic", h_factor: float = 0.0,
                dtype: str = "float32") -> rigid.ColloidScene:
    """A disk (2D) or sphere (3D) of radius 1 held fixed at the centre of a periodic square/cube of
    side box_ratio * a, the fluid driven past it by a body force g along x (a periodic square array
    of cylinders / simple-cubic array of spheres: Hasimoto 1959, Sangani & Acrivos 1982). The fluid
    starts as a uniform stream with the dilute-Hasimoto superficial speed; c0 = 0 picks
    max(10 U_est, 2 nu / h).
    """
    kern, dt_ = _common(kernel, dtype, dim)
    for k, v in dict(box_ratio=box_ratio, g=g, nu=nu, rho0=rho0).items():
        _positive(k, v)
    a, dx, h, L, fluid, centres, radii, members = _body_in_periodic_box(kern, kernel, dim, n_radius, box_ratio,
                                                                         h_factor, c0)
    # start from the uniform stream with the estimated superficial speed: the mean flow relaxes on
    # the drag time rho L^d / (drag per unit speed) (~8 a^2/nu for the 2D 10 a box), the slowest scale
    u_est = _array_speed_estimate(rho0 * g * L**dim, a, L, dim, rho0 * nu)
    c0 = c0 or max(10 * u_est, 2 * nu / h)
    fv = np.zeros_like(fluid)
    fv[:, 0] = u_est * L**dim / (L**dim - len(members[0][0]) * dx**dim)
    zero = np.zeros((0, dim))
    sc = _finish("stokes_drag", dim, fluid, fv, zero, zero, centres, radii, members, box=(L,) * dim,
                 periodic=(True,) * dim, kernel=kernel, h=h, dx=dx, rho0=rho0, nu=nu, c0=c0, dtype=dt_,
                 density=rho0, moments=0.0, free_trans=0.0, free_rot=0.0)
    return sc._replace(params=sc.params._replace(body_force=jnp.asarray([g] + [0.0] * (dim - 1), dt_)))


def sedimentation(*, dim: int = 2, n_radius: int = 4, box_ratio: float = 10.0, density_ratio: float = 2.0,
                  g: float = 1e-2, nu: float = 1.0, rho0: float = 1.0, c0: float = 0.0, kernel: str = "quintic",
                  h_factor: float = 0.0, dtype: str = "float32") -> rigid.ColloidScene:
    """A free disk (2D) or sphere (3D) of radius 1 and density density_ratio * rho0 settling under
    gravity g (along -y) in a fully periodic square/cube of side box_ratio * a.

    In a periodic box nothing carries a hydrostatic pressure gradient, so the buoyant weight
    F_b = (rho_c - rho0) V g (V = pi a^2 | 4/3 pi a^3) is applied to the body as an external force,
    and the opposite force -F_b is spread uniformly over the fluid (body force -F_b / M_fluid per
    unit mass): the net external force vanishes and the total momentum stays zero. The body and the
    fluid start at the dilute-Hasimoto estimate of the terminal state (zero total momentum).
    c0 = 0 picks max(10 U_est, 2 nu / h). The default g keeps the particle Reynolds number ~1e-3
    while the per-step displacement stays well above float32 resolution (with g = 1e-3 the
    6 a box gave +2.5 % instead of +0.2 %).
    """
    kern, dt_ = _common(kernel, dtype, dim)
    for k, v in dict(box_ratio=box_ratio, density_ratio=density_ratio, g=g, nu=nu, rho0=rho0).items():
        _positive(k, v)
    if density_ratio == 1.0:
        raise ConfigError("sedimentation: density_ratio = 1 is neutrally buoyant (no settling to measure); "
                          "use a value > 0 other than 1")
    a, dx, h, L, fluid, centres, radii, members = _body_in_periodic_box(kern, kernel, dim, n_radius, box_ratio,
                                                                         h_factor, c0)
    vol = nominal_fraction(a, 1.0, dim)  # pi a^2 | 4/3 pi a^3
    f_b = (density_ratio - 1.0) * rho0 * vol * g
    m_body = density_ratio * rho0 * vol
    m_fluid = rho0 * len(fluid) * dx**dim
    g_fluid = f_b / m_fluid  # the fluid carries +F_b along +y (the body's buoyant weight acts along -y)
    # terminal state estimate: relative (particle-frame) superficial speed from the dilute series,
    # split so that the total momentum is zero
    u_rel = _array_speed_estimate(f_b * L**dim / (L**dim - len(members[0][0]) * dx**dim), a, L, dim, rho0 * nu)
    vf = len(fluid) * dx**dim
    # u_rel = U_s - (V_f / tau) V_c (superficial fluid speed relative to the body), m_body V_c + rho0 tau U_s = 0
    tau = L**dim
    v_c = -u_rel / (vf / tau + m_body / (rho0 * tau))
    u_s = -m_body * v_c / (rho0 * tau)
    c0 = c0 or max(10 * u_rel, 2 * nu / h)
    fv = np.zeros_like(fluid)
    fv[:, 1] = u_s * tau / vf
    V0 = np.zeros((1, dim))
    V0[0, 1] = v_c
    gvec = np.zeros(dim)
    gvec[1] = g_fluid
    force = np.zeros(dim)
    force[1] = -f_b - m_body * g_fluid  # the body also gets M g_fluid from the gravity term
    ext = rigid.make_external(dim, force=force, dtype=dt_)
    zero = np.zeros((0, dim))
    sc = _finish("sedimentation", dim, fluid, fv, zero, zero, centres, radii, members, box=(L,) * dim,
                 periodic=(True,) * dim, kernel=kernel, h=h, dx=dx, rho0=rho0, nu=nu, c0=c0, dtype=dt_,
                 density=density_ratio * rho0, moments=0.0, free_trans=1.0, free_rot=1.0, V0=V0, ext=ext)
    return sc._replace(params=sc.params._replace(body_force=jnp.asarray(gvec, dt_)))
