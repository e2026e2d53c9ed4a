"""3D roller scenes of the full model: magnetic spheres on a flat no-slip bottom wall, driven
by a vertical AC field B0 sin(2 pi f t) z (run by ``rigid.CoupledSimulator``; validated in
``jaxsph.validation.rollers``).

Geometry: fluid between Adami no-slip walls at z = 0 (bottom) and z = H (lid), periodic in
x and y; gravity -g z on fluid and colloids (buoyancy comes from the fluid pressure; the
fluid density starts hydrostatic through the Tait equation). The colloids touch the bottom
through the ``contact`` normal force f_c (a/s)^25, f_c = contact_ratio x the buoyant
weight W, so they rest at s_eq = a contact_ratio^(1/25) (1.096 a for the default 10), plus
the hydrodynamics of the unresolved gap (``contact``): by default the leading-log lubrication
film up to h_res = a; ``WallModel(lubrication='stokes')`` is the exact-resistance-difference
alternative (the wall, contact and closure settings: ``scenes.wall_model.WallModel``).

Nondimensional units: radius a = 1, fluid density rho0 = 1, kinematic viscosity nu = 1
(mu = 1), B0 = 1 (the moment m then carries the torque scale; mu0 enters only the
dipole-dipole and steric terms, in SI value).

Drive of a lone roller (``drive_parameters``): a moment in a uniaxial AC field is a damped
parametric pendulum; it turns over once per period only for Lambda = m B0 / (I w^2) <~ 4 and
w tau ~ 0.75-3 (nominal, bulk drag), otherwise it rocks. With the bulk rotational drag
alpha_r = 8 pi mu a^3, I = 2/5 M a^2 and M = rho_c 4/3 pi a^3:

    tau = I / alpha_r = rho_c a^2 / (15 mu),    w = omega_tau / tau,    m = Lambda I w^2 / B0.

Defaults: rho_c / rho0 = 8.9 (nickel in water), Lambda = 2, omega_tau = 3: tau = 0.593,
w = 5.06 (f = 0.805), m = 762, rotational Reynolds number w a^2 / nu = 5.1. The near-wall drag
and the gap film raise alpha_r, so the effective w tau is below the nominal one. For the
paper's 60 um nickel spheres in water (tau = 2.14 ms) w tau = 3 is 224 Hz; its 20-60 Hz are
w tau = 0.27-0.81. The moment starts tilted by ``tilt`` from z towards azimuth ``heading``,
so the roller should roll along +-(cos heading, sin heading). c0 = c_ratio x w a (10 by
default: Mach 0.1 at the surface speed) unless given.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from jaxsph.colloids import contact, rigid
from jaxsph.errors import ConfigError
from jaxsph.units import MU0
from jaxsph.sph.kernels import get_kernel
from jaxsph.scenes.fluid_cases import H_OVER_DX, _choice, _common, _int_at_least, _nonneg, _positive, lattice
from jaxsph.scenes.wall_model import WallModel
from jaxsph.sph.state import COLLOID, FLUID, WALL, Scene, Static, make_params, make_particles, make_state


class RollerDrive(dict):
    """Derived drive parameters of a roller scene (plain dict: tau, omega, freq, moment, weight...)."""


def drive_parameters(*, density_ratio, lam, omega_tau, b0, rho0=1.0, nu=1.0, a=1.0):
    """tau, omega, f and moment from (Lambda, w tau) with the bulk drag 8 pi mu a^3 (module doc)."""
    mu = rho0 * nu
    mass = density_ratio * rho0 * 4.0 / 3.0 * math.pi * a**3
    inertia = 0.4 * mass * a**2
    tau = inertia / (8.0 * math.pi * mu * a**3)
    omega = omega_tau / tau
    moment = lam * inertia * omega**2 / b0
    return RollerDrive(tau=tau, omega=omega, freq=omega / (2 * math.pi), moment=moment, mass=mass,
                       inertia=inertia, lam=lam, omega_tau=omega_tau)


def _slab(nx, ny, nz, dx, kernel, h_factor):
    """Lattices of the fluid slab (z in [0, nz dx]) and the two wall blocks, search box, h."""
    kern = get_kernel(kernel)
    h = (h_factor or H_OVER_DX[kernel]) * dx
    cutoff = kern.support * h
    nl = int(math.ceil(cutoff / dx - 1e-9))
    Lx, Ly, H = nx * dx, ny * dx, nz * dx
    if min(Lx, Ly) < 2.5 * cutoff:
        raise ConfigError(f"scene box {Lx:g} x {Ly:g}: periodic lengths must exceed 2.5 kernel supports "
                          f"({2.5 * cutoff:g})")
    pad = nl * dx + 2.0 * cutoff  # search box: z = 0 of the fluid sits at z_box = pad
    fluid = lattice([nx, ny, nz], dx, origin=[0.0, 0.0, pad])
    bottom = lattice([nx, ny, nl], dx, origin=[0.0, 0.0, pad - nl * dx])
    top = lattice([nx, ny, nl], dx, origin=[0.0, 0.0, pad + H])
    box = (Lx, Ly, H + 2 * pad)
    return fluid, np.concatenate([bottom, top]), box, pad, h, cutoff


def _roller_scene(name, *, fluid_all, walls, box, pad, h, cutoff, dx, H, centres, radius, moments, rho0, nu, c0,
                  g, density_ratio, contact_ratio, b0, freq, kappa, kernel, dtype, wall: WallModel,
                  with_colloids=True, periodic_pairs=False):
    dim = 3
    periodic = (True, True, False)
    _check_wall(wall)
    if with_colloids:
        keep, centres, radii, members = rigid.carve(fluid_all, centres, radius, box, dx, dim, periodic)
        fluid = fluid_all[keep]
    else:
        fluid = fluid_all
    # hydrostatic start: rho = rho0 (1 + rho0 g depth / B)^(1/7), particle volume dx^3
    bcoef = rho0 * c0**2 / 7.0
    depth = pad + H - fluid[:, 2]
    rho_f = rho0 * (1 + rho0 * g * depth / bcoef) ** (1 / 7.0)
    params = make_params(rho0=rho0, c0=c0, nu=nu, h=h, body_force=[0.0, 0.0, -g], dtype=dtype,
                         p_background=wall.background_pressure * rho0 * c0**2)
    if with_colloids:
        bodies = rigid.make_bodies(centres, radii, members, density=density_ratio * rho0, moments=moments,
                                   dim=dim, dx=dx, dtype=dtype)
        col = rigid.make_colloids(centres, dim, dtype=dtype)
        r_m, _, v_m = rigid.member_kinematics(col, bodies, jnp.asarray(box, dtype), dim)
        r_m = np.asarray(r_m)
    else:
        r_m = np.zeros((0, 3))
    n_f, n_w, n_c = len(fluid), len(walls), len(r_m)
    r = np.concatenate([fluid, walls, r_m])
    rho = np.concatenate([rho_f, np.full(n_w + n_c, rho0)])
    kind = np.concatenate([np.full(n_f, FLUID), np.full(n_w, WALL), np.full(n_c, COLLOID)])
    P = make_particles(r, np.zeros_like(r), rho, rho * dx**3, kind, dtype=dtype)
    static = Static(dim=dim, n_fluid=n_f, n_wall=n_w, n_colloid=n_c, box=tuple(float(b) for b in box),
                    periodic=periodic, kernel=kernel, dx=dx, cutoff=cutoff, name=name,
                    pressure_closure=wall.pressure_closure, conserve_volume=wall.conserve_volume)
    if not with_colloids:
        return Scene(make_state(P), params, static)
    weight = (density_ratio - 1.0) * rho0 * 4.0 / 3.0 * math.pi * radius**3 * g
    model, h_res_m = _wall_model(wall, dx, radius)
    s_eq = contact.rest_height(radius, contact_ratio, 1.0)
    # the contact friction's load factor is 1 at the rest height (contact docstring, 3.)
    cwall = contact.make_wall(pad, contact_ratio * weight, h_res=h_res_m, lubrication=model, radius=radius,
                              dtype=dtype, friction=wall.wall_friction, friction_height=s_eq,
                              z_top=pad + H if wall.lid_contact else None, friction_load_max=wall.friction_load_max)
    # rigid's confinement -2 kappa (R - centre) acts on all three components: centred at the rest
    # height it adds a weak vertical spring 2 kappa (vs the contact stiffness 25 f_c / a)
    ext = rigid.make_external(dim, b0=b0, freq=freq, axis="z", steric=True, kappa=kappa,
                              centre=[box[0] / 2, box[1] / 2, pad + s_eq], dtype=dtype)._replace(wall=cwall)
    if periodic_pairs:  # dipole and steric pairs across the periodic sides (minimum image)
        ext = ext._replace(period=jnp.asarray([box[0], box[1], 0.0], dtype))
    return rigid.ColloidScene(rigid.CoupledState(make_state(P), col), params, static, bodies, ext)


def _check_wall(wall):
    if not isinstance(wall, WallModel):
        raise ConfigError(f"scene.wall = {wall!r}: must be a scenes.wall_model.WallModel "
                          "(a [scene.wall] table in a run config)")


def _wall_model(wall, dx, a):
    """(model name, h_res [m]) of a roller scene's WallModel (checked there): lubrication
    False/'off', True/'film' or 'stokes' (``contact.LUBRICATION_MODELS``); h_res in units of a,
    0 = the model's default (stokes: ``contact.STOKES_H_RES`` a; film: ``contact.FILM_H_RES`` a)."""
    model, h_res = wall.model, wall.h_res
    if h_res == 0:
        return model, (contact.STOKES_H_RES if model == "stokes" else contact.FILM_H_RES) * a
    return model, h_res * a


def _checks(**kw):
    for k, v in kw.items():
        _positive(k, v)


def single_roller(*, n_radius: int = 3, box_x: float = 6.0, box_y: float = 5.0, box_z: float = 3.0,
                  density_ratio: float = 8.9, lam: float = 2.0, omega_tau: float = 3.0, b0: float = 1.0,
                  tilt: float = 45.0, heading: float = 30.0, g: float = 1.0, contact_ratio: float = 10.0,
                  c0: float = 0.0, c_ratio: float = 10.0, nu: float = 1.0, pair: bool = False,
                  kernel: str = "quintic", h_factor: float = 0.0, dtype: str = "float32",
                  wall: WallModel = WallModel()) -> rigid.ColloidScene:
    """One magnetic sphere (radius 1 = n_radius dx) resting on the bottom wall of a periodic
    box of box_x x box_y x box_z radii, vertical AC field b0 sin(2 pi f t) z with f and the
    moment set from (lam, omega_tau) as in the module docstring; the moment starts ``tilt``
    degrees from z towards the horizontal direction ``heading`` (degrees from x).

    wall: the gap model, contact friction, lid contact, pressure closure, volume hold and
    background pressure (``scenes.wall_model.WallModel``; the default is the smooth sphere; the
    friction's load factor is 1 at the rest height). ``presets.FULL_ROLLER`` is the stated
    full-model setting.
    pair: double the cell along y and add a second roller at (x, y + box_y) with its moment
    turned by 180 deg about z; it rolls the opposite way, so the cell carries no net momentum
    (no belt flow through the periodic images). Roller 0 is the first of the pair; their mutual
    dipole field is negligible at that distance."""
    _, dt_ = _common(kernel, dtype, 3)
    _checks(box_x=box_x, box_y=box_y, box_z=box_z, density_ratio=density_ratio, lam=lam, omega_tau=omega_tau,
            b0=b0, g=g, contact_ratio=contact_ratio, c_ratio=c_ratio, nu=nu)
    _nonneg("c0", c0), _nonneg("h_factor", h_factor)
    _int_at_least("n_radius", n_radius, 2)
    if density_ratio <= 1.0:
        raise ConfigError(f"scene.density_ratio = {density_ratio!r}: must be > 1 (the roller must sink onto the wall)")
    if box_z < 2.5 or min(box_x, box_y) < 2.5:
        raise ConfigError(f"scene.box_x/box_y/box_z = {box_x}, {box_y}, {box_z}: each must be >= 2.5 radii")
    rho0, a = 1.0, 1.0
    dx = a / n_radius
    nx, ny, nz = (int(round(b * n_radius)) for b in (box_x, box_y * (2 if pair else 1), box_z))
    fluid_all, walls, box, pad, h, cutoff = _slab(nx, ny, nz, dx, kernel, h_factor)
    drv = drive_parameters(density_ratio=density_ratio, lam=lam, omega_tau=omega_tau, b0=b0, rho0=rho0, nu=nu)
    c0 = c0 or c_ratio * drv["omega"] * a
    s_eq = contact.rest_height(a, contact_ratio, 1.0)
    yc = box[1] / 4 if pair else box[1] / 2
    centres = [[box[0] / 2, yc, pad + s_eq]] + ([[box[0] / 2, 3 * yc, pad + s_eq]] if pair else [])
    th, ph = math.radians(tilt), math.radians(heading)
    mvec = drv["moment"] * np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
    if pair:
        mvec = np.stack([mvec, mvec * np.array([-1.0, -1.0, 1.0])])
    return _roller_scene("single_roller", fluid_all=fluid_all, walls=walls, box=box, pad=pad, h=h, cutoff=cutoff,
                         dx=dx, H=nz * dx, centres=centres, radius=a, moments=mvec, rho0=rho0, nu=nu, c0=c0, g=g,
                         density_ratio=density_ratio, contact_ratio=contact_ratio, b0=b0, freq=drv["freq"],
                         kappa=0.0, kernel=kernel, dtype=dt_, wall=wall)


def roller_ensemble(*, n_colloids: int = 220, n_lateral: int = 56, n_height: int = 7, radius_dx: float = 1.5,
                    density_ratio: float = 8.9, lam: float = 2.0, omega_tau: float = 2.0,
                    g: float = 1.0, contact_ratio: float = 10.0, kappa: float = 1.0, dipole_ratio: float = 0.23,
                    c_ratio: float = 10.0, nu: float = 1.0, kernel: str = "quintic", seed: int = 0,
                    with_colloids: bool = True, dtype: str = "float32",
                    wall: WallModel = WallModel(lid_contact=True)):
    """The paper's 3D roller scene size: n_colloids rollers on the bottom of a periodic
    n_lateral^2 x n_height slab (plus 3 + 3 wall layers), harmonic in-plane confinement
    kappa |R - centre|^2 about the box centre. Defaults: 56 x 56 x 7 fluid sites + walls =
    40,768 lattice sites, 220 colloids of radius a = 1.5 dx (19 members each) on a square
    grid (spacing ~2.5 a) with random moment tilts (``seed``).

    m and B0 are split so that the single-roller drive m B0 = Lambda I w^2 holds and the ratio
    of dipole to field energy is the paper's, dipole_ratio = mu0 m / (4 pi d^3 B0) (2e-5 emu,
    d = 120 um, 50 Oe: 0.23). with_colloids=False gives the fluid-only scene of the same
    lattice (a ``state.Scene``). wall: as ``single_roller``, but with ``lid_contact`` on by
    default: the lid (the top of the slab, 4.67 a above the wall by default) pushes colloids back
    with the wall's contact law (``contact.Wall.z_top``), so that rollers stacked by the
    head-to-tail attraction cannot pass through the top wall. The colloid pair forces use the
    minimum image across the periodic sides (``rigid.External.period``)."""
    _, dt_ = _common(kernel, dtype, 3)
    _checks(radius_dx=radius_dx, density_ratio=density_ratio, lam=lam, omega_tau=omega_tau, g=g,
            contact_ratio=contact_ratio, c_ratio=c_ratio, nu=nu, dipole_ratio=dipole_ratio)
    _nonneg("kappa", kappa)
    _int_at_least("n_colloids", n_colloids, 1), _int_at_least("n_lateral", n_lateral, 8)
    _int_at_least("n_height", n_height, 3)
    a = 1.0
    dx = a / radius_dx
    rho0 = 1.0
    fluid_all, walls, box, pad, h, cutoff = _slab(n_lateral, n_lateral, n_height, dx, kernel, 0.0)
    if 2 * a + 0.1 > n_height * dx:
        raise ConfigError(f"scene.n_height = {n_height}: the slab must be taller than a diameter")
    drv = drive_parameters(density_ratio=density_ratio, lam=lam, omega_tau=omega_tau, b0=1.0, rho0=rho0, nu=nu)
    torque = drv["moment"]  # m B0 with B0 = 1
    m_over_b = dipole_ratio * 4 * math.pi * (2 * a) ** 3 / MU0
    moment, b0 = math.sqrt(torque * m_over_b), math.sqrt(torque / m_over_b)
    k = int(math.ceil(math.sqrt(n_colloids)))
    spacing = box[0] / k
    if spacing < 2.05 * a:
        raise ConfigError(f"scene.n_colloids = {n_colloids}: {k} x {k} grid too dense for the box "
                          f"(spacing {spacing:.3g} < 2.05 a)")
    gx, gy = np.meshgrid((np.arange(k) + 0.5) * spacing, (np.arange(k) + 0.5) * spacing, indexing="ij")
    xy = np.stack([gx.ravel(), gy.ravel()], -1)[:n_colloids]
    s_eq = contact.rest_height(a, contact_ratio, 1.0)
    centres = np.concatenate([xy, np.full((n_colloids, 1), pad + s_eq)], -1)
    rng = np.random.default_rng(seed)
    th = rng.uniform(0.2, 1.2, n_colloids)
    ph = rng.uniform(0, 2 * np.pi, n_colloids)
    mom = moment * np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], -1)
    c0 = c_ratio * drv["omega"] * a
    return _roller_scene("roller_ensemble", fluid_all=fluid_all, walls=walls, box=box, pad=pad, h=h,
                         cutoff=cutoff, dx=dx, H=n_height * dx, centres=centres, radius=a, moments=mom, rho0=rho0,
                         nu=nu, c0=c0, g=g, density_ratio=density_ratio, contact_ratio=contact_ratio, b0=b0,
                         freq=drv["freq"], kappa=kappa, kernel=kernel, dtype=dt_, with_colloids=with_colloids,
                         wall=wall, periodic_pairs=True)


def wall_rolling(*, n_radius: int = 3, gap: float = 0.1, drive: str = "spin", omega: float = 0.5,
                 box_x: float = 12.0, box_y: float = 6.0, box_z: float = 4.0, shift: float = 0.0,
                 pair: bool = True, c_ratio: float = 10.0, nu: float = 1.0, kernel: str = "quintic",
                 h_factor: float = 0.0, dtype: str = "float32",
                 wall: WallModel = WallModel()) -> rigid.ColloidScene:
    """A neutrally buoyant sphere (radius 1 = n_radius dx, no gravity, no field) held at the
    fixed gap ``gap`` (delta / a: centre at a (1 + gap) above the bottom wall plane) of a
    periodic box of box_x x box_y radii with a no-slip lid at box_z radii.

    drive: 'spin' -- spun at Omega = omega y, free to translate along x and y (height held):
    the force-free rolling speed U / (Omega a) is the measurement; 'spin_held' -- spun with the
    translation held (coupling force and torque); 'translate' -- translating at U = omega a x
    without spin (drag and coupling torque). omega [1/s]: Re = omega a^2 / nu. wall: the
    ``scenes.wall_model.WallModel`` as in ``single_roller`` (its wall_friction has load factor 1
    at the held height; the contact push is off, so lid_contact does nothing here). shift:
    offset of the centre along x and y in dx (lattice phase:
    0 puts it on a cell corner, 0.5 on a lattice point). pair: two spheres at x = box_x/4 and
    3 box_x/4 driven in opposite senses, so the periodic row drives no net belt flow between
    the walls. c0 = c_ratio omega a."""
    _, dt_ = _common(kernel, dtype, 3)
    _checks(gap=gap, omega=omega, box_x=box_x, box_y=box_y, box_z=box_z, c_ratio=c_ratio, nu=nu)
    _nonneg("h_factor", h_factor)
    if not (isinstance(shift, (int, float)) and 0 <= shift <= 1):
        raise ConfigError(f"scene.shift = {shift!r}: the lattice offset must be in [0, 1] dx")
    _int_at_least("n_radius", n_radius, 2)
    _choice("drive", drive, ["spin", "spin_held", "translate"])
    if pair and drive == "translate":
        raise ConfigError("scene.pair = true with drive = 'translate': the two spheres would move towards "
                          "each other through the periodic box; use pair = false (one sphere per cell)")
    if box_z < 2.0 * (1.0 + gap) + 0.5 or min(box_x / (2 if pair else 1), box_y) < 4.0:
        raise ConfigError(f"scene.box_x/box_y/box_z = {box_x}, {box_y}, {box_z}: need box_x, box_y >= 4 radii "
                          f"(box_x >= 8 with pair) and "
                          f"box_z >= 2 (1 + gap) + 0.5 = {2.0 * (1.0 + gap) + 0.5:g} radii (lid clear of the sphere)")
    rho0, a = 1.0, 1.0
    dx = a / n_radius
    _check_wall(wall)
    model, h_res_m = _wall_model(wall, dx, a)
    nx, ny, nz = (int(round(b * n_radius)) for b in (box_x, box_y, box_z))
    fluid_all, walls, box, pad, h, cutoff = _slab(nx, ny, nz, dx, kernel, h_factor)
    xs = [box[0] / 4, 3 * box[0] / 4] if pair else [box[0] / 2]
    cs_ = [np.array([x + shift * dx, box[1] / 2 + shift * dx, pad + a * (1.0 + gap)]) for x in xs]
    sign = np.array([1.0, -1.0][:len(xs)])[:, None]
    keep, centres, radii, members = rigid.carve(fluid_all, cs_, a, box, dx, 3, (True, True, False))
    fluid = fluid_all[keep]
    spin = drive in ("spin", "spin_held")
    free_trans = [[1.0, 1.0, 0.0]] if drive == "spin" else 0.0
    bodies = rigid.make_bodies(centres, radii, members, density=rho0, moments=0.0, dim=3, dx=dx,
                               free_trans=free_trans, free_rot=0.0, dtype=dt_)
    col = rigid.make_colloids(centres, 3, V=sign * ([0.0, 0.0, 0.0] if spin else [omega * a, 0.0, 0.0]),
                              omega=sign * ([0.0, omega, 0.0] if spin else [0.0, 0.0, 0.0]), dtype=dt_)
    r_m, _, v_m = rigid.member_kinematics(col, bodies, jnp.asarray(box, dt_), 3)
    r_m, v_m = np.asarray(r_m), np.asarray(v_m)
    n_f, n_w, n_c = len(fluid), len(walls), len(r_m)
    r = np.concatenate([fluid, walls, r_m])
    v = np.concatenate([np.zeros((n_f + n_w, 3)), v_m])
    kind = np.concatenate([np.full(n_f, FLUID), np.full(n_w, WALL), np.full(n_c, COLLOID)])
    P = make_particles(r, v, np.full(len(r), rho0), np.full(len(r), rho0 * dx**3), kind, dtype=dt_)
    c0 = c_ratio * omega * a
    params = make_params(rho0=rho0, c0=c0, nu=nu, h=h, body_force=[0.0, 0.0, 0.0], dtype=dt_,
                         p_background=wall.background_pressure * rho0 * c0**2)
    static = Static(dim=3, n_fluid=n_f, n_wall=n_w, n_colloid=n_c, box=tuple(float(b) for b in box),
                    periodic=(True, True, False), kernel=kernel, dx=dx, cutoff=cutoff, name="wall_rolling",
                    pressure_closure=wall.pressure_closure, conserve_volume=wall.conserve_volume)
    cwall = contact.make_wall(pad, 0.0, h_res=h_res_m, lubrication=model, radius=a, dtype=dt_,
                              friction=wall.wall_friction, friction_height=a * (1.0 + gap),
                              z_top=pad + nz * dx if wall.lid_contact else None,
                              friction_load_max=wall.friction_load_max)
    ext = rigid.make_external(3, b0=0.0, freq=0.0, axis="z", steric=False, dtype=dt_)._replace(wall=cwall)
    return rigid.ColloidScene(rigid.CoupledState(make_state(P), col), params, static, bodies, ext)
