"""Validation cases for rigid colloids (``jaxsph validate CASE [--set dim=3] ...``; merged into
``validation.CASES``).

| case            | reference                                                   | metric                  | tol   |
|-----------------|-------------------------------------------------------------|-------------------------|-------|
| dipole_pair     | two dipoles in lab units: 3 mu0 m^2/(4 pi d^4) side by side | max rel. error of F, T  | 1e-6  |
|                 | (repel), -2x head to tail; random pairs vs the closed form  | (float32: 1e-4)         |       |
| rotating_sphere | body spun at Omega in a concentric no-slip wall R_o:        | |T / T_exact - 1|, mean | 5 %   |
|                 | 2D 4 pi mu Omega a^2 R_o^2 / (R_o^2 - a^2), 3D 8 pi mu      | over the last 10 %      |       |
|                 | Omega a^3 R_o^3 / (R_o^3 - a^3) (``couette_torque``)        |                         |       |
| shear_spin      | torque-free disk at the centre of plane Couette flow (gap H,| |Omega / Omega_ref - 1| | 5 %   |
|                 | row period L): Stokes value for that geometry, method of    |                         |       |
|                 | fundamental solutions (``confined_shear_reference``)        |                         |       |
| stokes_drag     | fixed disk / sphere, periodic box, body-force driven:       | |K / K_ref - 1|; force  | 5 %,  |
|                 | square / simple-cubic array (Hasimoto; Sangani & Acrivos)   | balance                 | 1 %   |
| sedimentation   | free body, buoyant weight F_b, uniform back-force on the    | |U_rel / U_ref - 1|     | 5 %   |
|                 | fluid: in the body frame stokes_drag with G tau = F_b tau/V_f|                        |       |

Conventions of the array references (``hasimoto_drag``): F = G tau (mean pressure gradient times
the whole cell) and U the superficial velocity. With the fluid alone pushed by a body force the
drag on the body is G (1 - c) tau, hence K_sim = F_drag / ((1 - c) scale U).

Nondimensional units: a = 1, rho0 = 1, nu = 1 (see ``scenes.colloid_cases``); a = n_radius dx.
The 5 % tolerances are met at moderate resolution for the drag and sedimentation cases (a = 4 dx)
and need a finer sphere for the rotating body (a = 8 dx in 2D, 5 dx in 3D, the defaults of
``rotating_sphere``): the member-particle torque of a rotating body converges at first order in dx. Measured values per resolution are in
docs/notes/2026-12-24-core-history.md.
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph import units
from jaxsph.colloids import magnetics as mag
from jaxsph.colloids import rigid
from jaxsph.errors import ConfigError
from jaxsph.scenes import colloid_cases
from jaxsph.sph.timestep import time_step_limits
from jaxsph.validation.common import build as _build
from jaxsph.validation.common import result as _result
from jaxsph.validation.common import step_progress


def _run(sc, t_end, record, chunk=2000):
    if not (math.isfinite(t_end) and t_end > 0):
        raise ConfigError(f"t_end = {t_end!r}: must be a positive finite time (0 selects the case's default)")
    dt = time_step_limits(sc.state.sim, sc.params, sc.static)["dt"]
    n = max(1, int(math.ceil(t_end / dt)))
    cs, recs = advance_recorded(sc, dt, n, record, chunk)
    return cs, recs, dt, n


def advance_recorded(sc, dt, n_steps, record, chunk=2000):
    """Advance a colloid scene n_steps (>= 1) in chunks; return the final state and the per-step
    records of ``record(cs)`` concatenated as float64 arrays."""
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt, record=record)
    cs, nbrs = sc.state, sim.allocate(sc.state)
    recs, done = [], 0
    with step_progress(n_steps) as bar:
        while done < n_steps:
            k = min(chunk, n_steps - done)
            cs, nbrs, rec = sim.advance(cs, nbrs, k)
            recs.append(jax.tree.map(lambda x: np.asarray(x, np.float64), rec))
            done += k
            bar.update(k)
    return cs, jax.tree.map(lambda *xs: np.concatenate(xs), *recs)


def couette_torque(omega, mu, a, ro, dim):
    """Torque on a disk/sphere of radius a spun at omega inside a concentric fixed no-slip wall ro
    (Stokes; 2D per unit length): 4 pi mu omega a^2 ro^2 / (ro^2 - a^2) (circular Couette, exact
    at any Re below the Taylor instability) | 8 pi mu omega a^3 ro^3 / (ro^3 - a^3) (spherical Couette)."""
    if dim == 2:
        return 4 * math.pi * mu * omega * a**2 * ro**2 / (ro**2 - a**2)
    return 8 * math.pi * mu * omega * a**3 * ro**3 / (ro**3 - a**3)


# the case's body resolution unless set: the coarsest within 5 % with margin (2D, R_o = 3 a:
# 2.7 % at a = 8 dx, 4.9 % at 7 dx, 9.0 % at 6 dx; 3D, R_o = 2.5 a: 2.5 % at 5 dx, 7.4 % at 4 dx)
ROTATING_SPHERE_DEFAULTS = {2: {"n_radius": 8}, 3: {"n_radius": 5, "outer_ratio": 2.5}}


def rotating_sphere(**overrides):
    defaults = ROTATING_SPHERE_DEFAULTS.get(overrides.get("dim", 2), {})
    sc, a, opts = _build(colloid_cases.rotating_sphere, {**defaults, **overrides}, {"t_end": 0.0})
    dim = sc.static.dim
    ro, om, mu = a["outer_ratio"], a["omega"], a["rho0"] * a["nu"]
    # default: 0.4 R_o^2 / nu, several decay times of the slowest mode (~(R_o - a)^2 / (pi^2 nu))
    t_end = float(opts["t_end"]) or 0.4 * ro**2 / a["nu"]
    t0 = time.perf_counter()
    _, T, dt, n = _run(sc, t_end, (lambda cs: cs.colloids.t_hydro[0]) if dim == 2 else
                       (lambda cs: cs.colloids.t_hydro[0, 2]))
    exact = couette_torque(om, mu, 1.0, ro, dim)
    t_sim = -float(np.mean(T[-max(1, n // 10):]))
    vol = 4.0 / 3.0 * math.pi if dim == 3 else math.pi
    metric = ("|T / (4 pi mu Omega a^2 R_o^2 / (R_o^2 - a^2)) - 1|" if dim == 2 else
              "|T / (8 pi mu Omega a^3 R_o^3 / (R_o^3 - a^3)) - 1|")
    return _result("rotating_sphere", metric, abs(t_sim / exact - 1), 0.05, torque=t_sim, torque_exact=exact,
                   dim=dim, n_radius=a["n_radius"], outer_ratio=ro,
                   member_volume_over_nominal=float(sc.bodies.volume[0]) / vol,
                   n_particles=sc.static.n, steps=n, dt=dt, t_end=t_end, wall_s=time.perf_counter() - t0)


# ----------------------------------------------------------------------------- confined shear reference
def _periodic_stokeslet(dx, dy, period):
    """Velocity (..., 2, 2) at offset (dx, dy) of a row of 2D point forces of period ``period`` along
    x (mu = 1): u = G f. Closed form of the singly periodic Stokeslet (Pozrikidis 1992, *Boundary
    integral and singularity methods*, sec. 4): with k = 2 pi / period and
    A = ln(2 cosh k y - 2 cos k x) / 2, G = -(1 / 4 pi) [[A + y A_y - 1, -y A_x], [-y A_x, A - y A_y]];
    near the source it reduces to the free Stokeslet (-ln r + x x / r^2) / 4 pi up to a constant."""
    k = 2 * math.pi / period
    den = np.cosh(k * dy) - np.cos(k * dx)
    A = 0.5 * np.log(2 * den)
    ax = 0.5 * k * np.sin(k * dx) / den
    ay = 0.5 * k * np.sinh(k * dy) / den
    sxx, sxy, syy = A + dy * ay - 1, -dy * ax, A - dy * ay
    return -np.stack([np.stack([sxx, sxy], -1), np.stack([sxy, syy], -1)], -2) / (4 * math.pi)


def confined_shear_reference(gap, period, a=1.0, n_body=48, per_length=8):
    """Stokes-flow reference for the ``shear_spin`` geometry: a disk of radius a held at the centre of
    plane Couette flow (walls y = +-gap/2 moving at +-gamma gap / 2), periodic along x with
    ``period`` (a row of disks). Method of fundamental solutions: ``n_body`` periodic Stokeslets on
    a circle of radius 0.6 a inside the disk, ``per_length`` per unit length on lines 0.5 a behind
    each wall, a free uniform velocity; no-slip collocated at twice as many boundary points; least
    squares. Returns the torque on a non-rotating disk T0 / (2 pi mu a^2 gamma) (-1 unbounded), the
    rotational resistance R / (4 pi mu a^2) (-1 unbounded) and the torque-free spin
    Omega / (-gamma / 2) = (T0 / R) / (gamma / 2) (1 unbounded). Converged to < 1e-7 in these
    numbers (doubling the points); gap = period = 40 a gives spin 0.9989."""
    nw = int(round(per_length * period))
    th = 2 * np.pi * (np.arange(n_body) + 0.5) / n_body
    src_b = 0.6 * a * np.stack([np.cos(th), np.sin(th)], -1)
    xs = period * (np.arange(nw) + 0.5) / nw - period / 2
    src = np.concatenate([src_b, np.stack([xs, np.full(nw, gap / 2 + 0.5 * a)], -1),
                          np.stack([xs, np.full(nw, -gap / 2 - 0.5 * a)], -1)])
    tc = 2 * np.pi * np.arange(2 * n_body) / (2 * n_body)
    col_b = a * np.stack([np.cos(tc), np.sin(tc)], -1)
    xc = period * np.arange(2 * nw) / (2 * nw) - period / 2
    col = np.concatenate([col_b, np.stack([xc, np.full(2 * nw, gap / 2)], -1),
                          np.stack([xc, np.full(2 * nw, -gap / 2)], -1)])
    d = col[:, None, :] - src[None]
    m = _periodic_stokeslet(d[..., 0], d[..., 1], period).transpose(0, 2, 1, 3).reshape(2 * len(col), -1)
    const = np.tile(np.eye(2), (len(col), 1))
    mat = np.concatenate([m, const], 1)

    # two right-hand sides: (Omega, gamma) = (0, 1) and (1, 0)
    rhs = np.zeros((len(col), 2, 2))
    nb = 2 * n_body
    rhs[:nb, 0, 1], rhs[:nb, 1, 1] = -col_b[:, 1], col_b[:, 0]
    rhs[nb:nb + 2 * nw, 0, 0], rhs[nb + 2 * nw:, 0, 0] = gap / 2, -gap / 2
    sol = np.linalg.lstsq(mat, rhs.reshape(-1, 2), rcond=None)[0]
    f = sol[:2 * n_body].reshape(n_body, 2, 2)  # forces of the body's singularities on the fluid
    t0, r = -np.sum(src_b[:, 0, None] * f[:, 1] - src_b[:, 1, None] * f[:, 0], 0)
    return {"torque_fixed": float(t0 / (2 * math.pi * a**2)), "resistance": float(r / (4 * math.pi * a**2)),
            "spin": float((-t0 / r) / -0.5)}


def shear_spin(**overrides):
    sc, a, opts = _build(colloid_cases.shear_spin, overrides, {"t_end": 0.0})
    gam, n = a["shear_rate"], a["n_radius"]
    gap, period = round(a["gap_ratio"] * n) / n, round(a["period_ratio"] * n) / n  # as built (a = 1)
    t_end = float(opts["t_end"]) or 0.2 * gap**2 / a["nu"]  # ~2 decay times H^2 / (pi^2 nu) of the channel
    t0 = time.perf_counter()
    _, W, dt, steps = _run(sc, t_end, lambda cs: cs.colloids.omega[0])
    ref = confined_shear_reference(gap, period)
    w = float(np.mean(W[-max(1, steps // 10):]))
    w_ref = -gam / 2 * ref["spin"]
    return _result("shear_spin", "|Omega / Omega_Stokes(confined, periodic row) - 1|", abs(w / w_ref - 1), 0.05,
                   omega=w, omega_reference=w_ref, spin_over_half_shear=w / (-gam / 2),
                   reference_spin_over_half_shear=ref["spin"], n_radius=n, gap_ratio=gap, period_ratio=period,
                   particle_reynolds=gam / a["nu"], channel_reynolds=gam * gap**2 / a["nu"],
                   n_particles=sc.static.n, steps=steps, dt=dt, t_end=t_end, wall_s=time.perf_counter() - t0)


def hasimoto_drag(conc):
    """K = F / (4 pi mu U) for a square array of cylinders at area fraction c (dilute series of
    Hasimoto 1959, extended by Sangani & Acrivos 1982, Int. J. Multiphase Flow 8, 193):

        1 / K = -ln(c)/2 - 0.738 + c - 0.887 c^2 + 2.038 c^3 + O(c^4).

    Conventions (the ones of both papers): F = G tau is the force per cylinder (per unit length)
    that balances a mean pressure gradient G over the whole unit cell of area tau, and U is the
    superficial velocity (volume flux / tau). With the flow driven by a body force g on the fluid
    alone (periodic pressure), G = rho g, so F = rho g tau = F_drag / (1 - c_solid).
    Checked against S&A's Table 1 (their numerical solution): F/(mu U) = 15.56 at c = 0.05 and
    24.83 at c = 0.1, reproduced by 4 pi K within 0.1 % (tests/validation/test_colloid_validation.py)."""
    return 1.0 / (-0.5 * math.log(conc) - 0.738 + conc - 0.887 * conc**2 + 2.038 * conc**3)


def hasimoto_drag_3d(conc):
    """K = F / (6 pi mu a U) for a simple-cubic array of spheres at volume fraction c (Hasimoto
    1959 to O(c); higher terms Sangani & Acrivos 1982, Int. J. Multiphase Flow 8, 343):

        1 / K = 1 - 1.7601 c^(1/3) + c - 1.5593 c^2 + 3.9799 c^(8/3) - 3.0734 c^(10/3) + ...

    Same conventions as ``hasimoto_drag`` (F = G tau, U superficial). Checked against the
    multipole solution of Zick & Homsy (1982, J. Fluid Mech. 115, 13), Table 2: K = 2.008,
    2.810, 4.292 at c = 0.027, 0.064, 0.125, reproduced within 0.1 %."""
    x = conc ** (1.0 / 3.0)
    return 1.0 / (1.0 - 1.7601 * x + conc - 1.5593 * conc**2 + 3.9799 * x**8 - 3.0734 * x**10)


def array_drag(conc, dim):
    """Periodic-array drag coefficient: 2D ``hasimoto_drag`` (F = 4 pi mu U K), 3D ``hasimoto_drag_3d``
    (F = 6 pi mu a U K)."""
    return hasimoto_drag(conc) if dim == 2 else hasimoto_drag_3d(conc)


def stokes_scale(mu, a, dim):
    """F / (U K): 4 pi mu (2D, per unit length), 6 pi mu a (3D)."""
    return 4 * math.pi * mu if dim == 2 else 6 * math.pi * mu * a


class _ArrayCell(NamedTuple):
    """One body per periodic cell of side L: the quantities both array cases need."""

    dim: int
    L: float
    nu: float
    rho0: float
    mu: float
    tau: float  # cell volume (2D: area)
    k_ref: float  # periodic-array drag coefficient at the nominal solid fraction

    def t_end(self, opts, body_mass=0.0):
        """opts' t_end, or the slowest relaxation: the cell's viscous modes exp(-4 pi^2 nu t / L^2)
        (8 e-folds) and the mean flow's rise (rho tau + body mass) / (drag scale K) (6 e-folds)."""
        relax = (self.rho0 * self.tau + body_mass) / (stokes_scale(self.mu, 1.0, self.dim) * self.k_ref)
        return float(opts["t_end"]) or max(8.0 * self.L**2 / (4 * math.pi**2 * self.nu), 6.0 * relax)


def _array_cell(sc, a) -> _ArrayCell:
    dim, L = sc.static.dim, sc.static.box[0]
    nu, rho0 = a["nu"], a["rho0"]
    return _ArrayCell(dim=dim, L=L, nu=nu, rho0=rho0, mu=rho0 * nu, tau=L**dim,
                      k_ref=array_drag(colloid_cases.nominal_fraction(1.0, L, dim), dim))


def stokes_drag(**overrides):
    sc, a, opts = _build(colloid_cases.stokes_drag, overrides, {"t_end": 0.0})
    cell = _array_cell(sc, a)
    dim, L, nu, rho0, mu, tau, k_ref = cell
    t_end = cell.t_end(opts)
    t0 = time.perf_counter()
    nf = sc.static.n_fluid

    def rec(cs):
        P = cs.sim.particles
        return (cs.colloids.f_hydro[0, 0], (P.mass[:nf] @ P.v[:nf, 0]))

    cs, (F, mom), dt, n = _run(sc, t_end, rec)
    tail = slice(-max(1, n // 10), None)
    F = float(np.mean(F[tail]))
    # superficial velocity: fluid momentum / (rho0 tau) (the body is at rest)
    U = float(np.mean(mom[tail])) / (rho0 * tau)
    solid = float(sc.bodies.volume[0]) / tau
    # the array results refer to F = G tau (mean pressure gradient x whole cell); the fluid alone
    # carries the body force here, so F_drag = g rho (1 - solid) tau and G tau = F_drag / (1 - solid)
    k_sim = F / ((1.0 - solid) * stokes_scale(mu, 1.0, dim) * U)
    m_fluid = float(np.sum(np.asarray(sc.state.sim.particles.mass[:nf])))
    f_body = float(a["g"]) * m_fluid
    imbalance = abs(F / f_body - 1)
    scale = "4 pi mu U" if dim == 2 else "6 pi mu a U"
    out = _result("stokes_drag", f"|F / ((1 - c) {scale}) / Hasimoto-Sangani-Acrivos - 1|", abs(k_sim / k_ref - 1),
                  0.05, steady_imbalance=imbalance, steady_imbalance_tolerance=0.01, drag_coefficient=k_sim,
                  reference=k_ref, uncorrected_drag_coefficient=k_sim * (1.0 - solid), force=F,
                  body_force_total=f_body, superficial_velocity=U, member_fraction=solid,
                  nominal_fraction=colloid_cases.nominal_fraction(1.0, L, dim), dim=dim, n_radius=a["n_radius"],
                  box_ratio=a["box_ratio"], n_particles=sc.static.n, steps=n, dt=dt, t_end=t_end,
                  wall_s=time.perf_counter() - t0)
    # steady state: the drag must balance the body force on the fluid
    out["passed"] = bool(out["passed"] and imbalance <= 0.01)
    return out


def sedimentation(**overrides):
    sc, a, opts = _build(colloid_cases.sedimentation, overrides, {"t_end": 0.0})
    cell = _array_cell(sc, a)
    dim, L, nu, rho0, mu, tau, k_ref = cell
    m_body = float(sc.bodies.mass[0])
    t_end = cell.t_end(opts, m_body)
    t0 = time.perf_counter()
    nf = sc.static.n_fluid
    dx = sc.static.dx

    def rec(cs):
        P = cs.sim.particles
        return cs.colloids.V[0], P.mass[:nf] @ P.v[:nf], cs.colloids.omega[0]

    cs, (Vc, mom, om), dt, n = _run(sc, t_end, rec)
    tail = slice(-max(1, n // 10), None)
    v_c = float(np.mean(Vc[tail, 1]))
    u_s = float(np.mean(mom[tail, 1])) / (rho0 * tau)
    vf = nf * dx**dim
    u_rel = u_s - vf / tau * v_c  # superficial fluid speed relative to the body (particle frame)
    f_b = (a["density_ratio"] - 1.0) * rho0 * colloid_cases.nominal_fraction(1.0, 1.0, dim) * a["g"]
    # particle frame = stokes_drag with the fluid pushed by F_b / V_f: G tau = F_b tau / V_f
    u_ref = f_b * tau / vf / (stokes_scale(mu, 1.0, dim) * k_ref)
    p_tot = np.asarray(mom[-1], np.float64) + m_body * np.asarray(Vc[-1], np.float64)
    out = _result("sedimentation", "|U_rel / U_Hasimoto - 1|, U_rel = U_superficial - (V_f / tau) V_body",
                  abs(u_rel / u_ref - 1), 0.05, terminal_relative_speed=u_rel, reference_speed=u_ref,
                  body_velocity=v_c, fluid_superficial_velocity=u_s,
                  total_momentum_over_body_momentum=float(np.abs(p_tot).max() / abs(m_body * v_c)),
                  spin_over_relative_speed=float(np.max(np.abs(om[tail]))) / abs(u_rel), reference_K=k_ref, dim=dim,
                  n_radius=a["n_radius"], box_ratio=a["box_ratio"], density_ratio=a["density_ratio"],
                  n_particles=sc.static.n, steps=n, dt=dt, t_end=t_end, wall_s=time.perf_counter() - t0)
    return out


def dipole_reference(pos, m):
    """Force on each dipole and the field of the others at it, by the SI point-dipole closed form
    (F_j = 3 mu0 / (4 pi r^4) [(m_i.e) m_j + (m_j.e) m_i + (m_i.m_j) e - 5 (m_i.e)(m_j.e) e],
    B_i(r_j) = mu0 / (4 pi r^3) [3 e (e.m_i) - m_i], e the unit vector from i to j), evaluated
    independently of ``magnetics`` (numpy float64 double loop): (F (N, D) [N], B (N, D) [T])."""
    mu0 = 4e-7 * math.pi
    f = np.zeros_like(pos)
    b = np.zeros_like(pos)
    for j in range(len(pos)):
        for i in range(len(pos)):
            if i != j:
                r = pos[j] - pos[i]
                d = np.linalg.norm(r)
                e = r / d
                mi, mj = m[i], m[j]
                f[j] += 3 * mu0 / (4 * math.pi * d**4) * (
                    (mi @ e) * mj + (mj @ e) * mi + (mi @ mj) * e - 5 * (mi @ e) * (mj @ e) * e)
                b[j] += mu0 / (4 * math.pi * d**3) * (3 * e * (e @ mi) - mi)
    return f, b


def dipole_pair(moment_emu=2e-5, distance_um=120.0, field_oe=50.0, n_random=5, seed=0):
    """Two dipoles given in lab units (emu, um, Oe), converted by ``units``: the side-by-side
    repulsion 3 mu0 m^2/(4 pi d^4) (5.79e-7 N for two 2e-5 emu moments at 120 um) and twice that
    as attraction head to tail; then ``n_random`` random pairs (positions within 3 d, random
    orientations, a random external field of |B| = field_oe) against the closed form.
    Metric: the largest relative error of force and torque (tolerance 1e-6 in float64,
    1e-4 in float32)."""
    for k, v in dict(moment_emu=moment_emu, distance_um=distance_um, field_oe=field_oe).items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ConfigError(f"dipole_pair: {k} = {v!r}: must be a positive finite number")
    if not (isinstance(n_random, int) and n_random >= 0):
        raise ConfigError(f"dipole_pair: n_random = {n_random!r}: must be an integer >= 0")
    m0 = units.emu_to_Am2(moment_emu)
    d = units.um_to_m(distance_um)
    b0 = units.oe_to_tesla(field_oe)
    dt = jnp.zeros(()).dtype

    def pair_force(direction):
        pos = jnp.asarray([[0.0, 0.0, 0.0], [d, 0.0, 0.0]], dt)
        m = m0 * jnp.asarray([direction, direction], dt)
        return float(mag.dipole_forces(pos, m)[1, 0])

    side, head = pair_force([0.0, 0.0, 1.0]), pair_force([1.0, 0.0, 0.0])
    scale = 3 * 4e-7 * math.pi * m0**2 / (4 * math.pi * d**4)
    rng = np.random.default_rng(seed)
    err = max(abs(side / scale - 1), abs(head / (-2 * scale) - 1))
    for _ in range(int(n_random)):
        pos = rng.uniform(-1.5 * d, 1.5 * d, size=(2, 3))
        if np.linalg.norm(pos[1] - pos[0]) < 0.5 * d:
            pos[1] = pos[0] + 0.5 * d * (pos[1] - pos[0]) / np.linalg.norm(pos[1] - pos[0])
        m = rng.normal(size=(2, 3))
        m *= m0 / np.linalg.norm(m, axis=1, keepdims=True)
        b_ext = rng.normal(size=3)
        b_ext *= b0 / np.linalg.norm(b_ext)
        f_ref, b_ref = dipole_reference(pos, m)
        t_ref = np.cross(m, b_ref + b_ext)
        f = np.asarray(mag.dipole_forces(jnp.asarray(pos, dt), jnp.asarray(m, dt)), np.float64)
        t = np.asarray(mag.dipole_torques(jnp.asarray(pos, dt), jnp.asarray(m, dt), jnp.asarray(b_ext, dt)), np.float64)
        err = max(err, np.abs(f - f_ref).max() / np.abs(f_ref).max(), np.abs(t - t_ref).max() / np.abs(t_ref).max())
    tol = 1e-6 if dt == jnp.float64 else 1e-4
    out = _result("dipole_pair", "max relative error of force and torque vs closed form", err, tol,
                   side_by_side_force=side, head_to_tail_force=head, closed_form_side=scale,
                   repel_side_by_side=bool(side > 0), attract_head_to_tail=bool(head < 0),
                   moment_Am2=m0, distance_m=d, dtype=str(dt))
    out["passed"] = bool(out["passed"] and side > 0 and head < 0)
    return out


CASES = {"dipole_pair": dipole_pair, "rotating_sphere": rotating_sphere, "shear_spin": shear_spin, "stokes_drag": stokes_drag,
         "sedimentation": sedimentation}
