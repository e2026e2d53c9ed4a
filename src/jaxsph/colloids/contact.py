"""Colloid-wall contact for rollers on the bottom wall of the full (SPH) model.

Why a contact model
-------------------
Under a roller the gap to the wall is far thinner than the particle spacing dx, so the
lubrication film that would keep a real sphere off the wall is not resolved: no fluid
particle sits in it and the member particles of the colloid and the Adami wall particles
do not interact with each other (solids only talk to fluid). Without a contact force a
heavy colloid would sink through the wall particles.

The model (three parts)
-----------------------
1. **Normal repulsion from the wall plane.** With s the height of the colloid centre above
   the wall plane z = z_w (where the fluid lattice starts; the wall normal n is the last
   axis, z in 3D) and a the radius,

       F_n(s) = f_c (a / s)^(p + 1) n,      U(s) = f_c a / p (a / s)^p,

   p = 24, the exponent of the colloid-colloid steric repulsion of the paper
   (``magnetics.steric_forces``). f_c is the force at contact (s = a); the scenes set it to
   a multiple of the buoyant weight W, so the colloid rests at s_eq = a (f_c / W)^(1/25)
   (f_c = 10 W: s_eq = 1.096 a, a gap delta = s - a of ~0.1 a, thinner than dx). Smooth
   and never exactly zero, so gradients see no kink.
2. **Hydrodynamics of the unresolved gap** (``Wall.lubrication`` = 1; the model is chosen
   by name, ``LUBRICATION_MODELS``: 'off', 'film', 'stokes'). The SPH resolves the flow
   around the sphere but not the lubrication flow in the gap, which is what turns spin into
   translation near a wall. Both models add a resistance matrix (force F and torque T on the
   sphere; U_t the tangential velocity, w = a Omega x n, V_n the normal velocity)

       F_t = -6 pi mu a [ d_tt U_t - d_tr w ],      F_n = -6 pi mu a d_zz V_n,
       T   =  6 pi mu a^2 d_tr (n x U_t) - 8 pi mu a^3 d_rr Omega_t

   (symmetric: force per spin = torque per translation; dissipative; zero once delta >= h_res):

   * 'film' (default of the roller scenes, h_res = ``FILM_H_RES`` a = a): leading-log
     lubrication (Goldman, Cox & Brenner 1967; O'Neill & Stewartson 1967) of the film between
     delta and h_res, L = max(ln(h_res / delta), 0): d_tt = 8/15 L, d_tr = 2/15 L, d_rr = 2/5 L,
     d_zz = a (1/delta - 1/h_res).
   * 'stokes' (an alternative): the exact Stokes resistance of a sphere parallel / normal to a
     plane wall f(delta) = (f_tt, f_tr, f_rr, f_zz) (tabulated bispherical solutions of
     O'Neill 1964, Dean & O'Neill 1963, Brenner 1961, as in Goldman, Cox & Brenner 1967:
     ``_STOKES_TABLE``, log-interpolated, leading-log below 0.001 a) minus its value at h_res
     (``STOKES_H_RES`` = 0.7 a): d = f(min(delta, h_res)) - f(h_res).

   Why h_res = a: in the matched expansion of O'Neill & Stewartson the inner (lubrication)
   region, whose outer edge is at r ~ a, gives the ln(a/delta) terms and the outer region the
   O(1) constants. The SPH with no particle in the gap supplies only the outer flow, so the
   film model must supply the whole inner region, delta to a. The model is meant for gaps below
   dx/2 (above that a particle layer fits in the gap and the SPH couples by itself). Note that
   the smooth-sphere rolling speed f_tr / f_tt is only 0.052 at delta = 0.1 a and tends to 1/4
   only as ln(a/delta) -> infinity: the paper's slip 0.25-0.3 needs contact friction (3.).
3. **Optional contact friction with the substrate** (``Wall.friction`` = zeta, default off).
   Real spheres touch the glass through surface asperities. The contact point of the sphere,
   at -a n from the centre, slides over the wall at v_c = U_t - a Omega x n (zero for rolling
   without slip). A rate-proportional friction proportional to the contact load acts there:

       F_f = -zeta 6 pi mu a (s_f / s)^(p + 1) v_c,      T_f = (-a n) x F_f,

   with s_f (``Wall.friction_height``) the height at which the load factor is 1: the scenes put
   it at the contact rest height, so (s_f / s)^(p + 1) = F_n(s) / F_n(s_f) is the normal
   contact force over the weight it carries at rest, and the friction fades as the sphere lifts.
   ``Wall.friction_load_max`` (e.g. 1) caps the load factor, so that the friction does not grow
   when the sphere is pressed below its rest height. It dissipates, F_f . U + T_f . Omega =
   -|F_f|^2 / (zeta 6 pi mu a (s_f/s)^(p+1)) <= 0, and it does not resist spin about the wall
   normal. A quasi-steady force-free sphere spun at Omega then rolls at

       U / (Omega a) = (f_tr + zeta) / (f_tt + zeta)

   (per 6 pi mu a, with the gap resistances f), so zeta sets the slip: at the rest gap
   delta = 0.0965 a (exact f_tt = 2.281, f_tr = 0.1216) zeta = 0.70 gives 0.275, and
   zeta -> infinity gives rolling without slip. zeta is a stated input (a calibration), not a
   prediction; ``friction_for_slip`` inverts the relation with the exact resistances, which is
   only a first guess for the SPH, whose own resistances are higher than the exact ones.
Not modelled: Coulomb (load-bounded) friction, magnetic images, inertia in the gap.
Measured rolling ratios and slips: docs/notes/2026-12-24-roller-validation-runs.md.

No tunnelling (used by ``timestep.colloid_time_step_limits``)
-------------------------------------------------------------
Both the wall contact and the colloid-colloid steric repulsion U_H = mu0 m^2/(16 pi d^3)
(d / r)^24 (``magnetics``) are steep power laws. Their force changes by a factor e over
the *contact range*

      l_wall = a / (p + 1)           (wall, in s)
      l_pair = d / (p + 1) = 2a/25   (pair, in the centre distance r)

so a step cannot jump through a contact if (i) no colloid moves more than a fraction of
the range per step, |V|max dt <= 0.25 l_wall and 2 |V|max dt <= 0.25 l_pair (relative speed
of a pair), and (ii) the contact spring is resolved, dt <= 0.2 sqrt(M / k) with the contact
stiffness k = dF/ds at contact: k_wall = (p + 1) f_c / a, and for a pair the radial
stiffness of the steric plus the dipole attraction at r = d (``pair_contact_stiffness``).
Condition (ii) makes a colloid pressed into contact by a force of order f_c oscillate
with >= 30 steps per period; condition (i) keeps a colloid arriving at the contact from
overshooting by more than a quarter of the range in one step.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxsph.errors import ConfigError
from jaxsph.units import MU0

POWER = 24  # exponent of the contact potential (same as the colloid-colloid steric)
RANGE_FRACTION = 0.25  # allowed displacement per step / contact range
STIFFNESS_CFL = 0.2  # dt sqrt(k / M) at most


class Wall(NamedTuple):
    """A flat bottom wall for colloid contact (array leaves: differentiable).

    z: position of the wall plane along the last axis [m]; f_contact: normal force at
    contact, s = a [N] (0 switches the contact off); h_res: film thickness the SPH resolves
    [m] (the unresolved film is thinner); lubrication: 1.0 on, 0.0 off; stokes: 1.0 for the
    'stokes' model (exact sphere-wall resistance difference), 0.0 for the leading-log 'film';
    friction, friction_height: the optional contact friction zeta and its reference height s_f [m]
    (both None when off). z_top: an optional lid plane above the wall [m] (None when off): a
    colloid centre a height s' = z_top - z below it feels the same steep push f_c (a / s')^(p+1),
    downward; the lid has no film or friction term. It keeps colloids that stack (dipole
    attraction along a vertical field) from passing the top wall of a thin slab, whose SPH wall
    particles alone do not stop a rigid body.
    """

    z: object
    f_contact: object
    h_res: object = None
    lubrication: object = None
    stokes: object = None
    friction: object = None  # zeta of the contact friction (module docstring, 3.); None = off
    friction_height: object = None  # s_f [m]: height where the friction's load factor is 1
    friction_load_max: object = None  # largest load factor (module docstring, 3.); None = no cap
    z_top: object = None  # optional lid plane [m]: the same contact push, downward (no film, no friction)


# the unresolved-gap models (module docstring): name -> (lubrication flag, stokes flag)
LUBRICATION_MODELS = {"off": (0.0, 0.0), "film": (1.0, 0.0), "stokes": (1.0, 1.0)}
STOKES_GAP_MAX = 0.7  # largest h_res / a of the 'stokes' model (end of the tabulated range)
STOKES_H_RES = 0.7  # default h_res / a of the 'stokes' model (module docstring)
FILM_H_RES = 1.0  # default h_res / a of the 'film' model in the roller scenes: the whole inner region


def make_wall(z, f_contact, h_res=0.0, lubrication=False, dtype=None, radius=None, friction=0.0,
              friction_height=None, z_top=None, friction_load_max=None):
    """lubrication: False/'off', True/'film' or 'stokes' (``LUBRICATION_MODELS``); with 'stokes'
    pass the colloid radius so that h_res <= STOKES_GAP_MAX a can be checked. friction: zeta >= 0
    of the contact friction (0 = off, the default); with zeta > 0, friction_height s_f > 0 [m]
    (module docstring, 3.); friction_load_max: None (the load factor follows the contact load) or a
    number >= 1, the largest load factor (1: the friction never exceeds its value at the rest load).
    z_top: the lid plane [m] (``Wall``), above z; None = no lid contact."""
    def _number(x):
        try:
            return None if isinstance(x, bool) else float(x)
        except (TypeError, ValueError):
            return None

    zeta, s_f = _number(friction), _number(friction_height)
    if zeta is None or not (math.isfinite(zeta) and zeta >= 0):
        raise ConfigError(f"contact wall friction = {friction!r}: the friction coefficient zeta must be a finite "
                          "number >= 0 (0 = no contact friction)")
    if zeta > 0 and (s_f is None or not (math.isfinite(s_f) and s_f > 0)):
        raise ConfigError(f"contact wall friction_height = {friction_height!r}: with friction > 0 the reference "
                          "height s_f must be a finite length > 0 (the contact rest height of the colloid centre)")

    cap = None if friction_load_max is None else _number(friction_load_max)
    if friction_load_max is not None and (cap is None or not (math.isfinite(cap) and cap >= 1.0)):
        raise ConfigError(f"contact wall friction_load_max = {friction_load_max!r}: the largest load factor of the "
                          "contact friction must be a finite number >= 1 (1 = never above the rest load), or None")
    if not (math.isfinite(z) and math.isfinite(f_contact) and f_contact >= 0):
        raise ConfigError(f"contact wall z = {z!r}, f_contact = {f_contact!r}: must be finite, f_contact >= 0")
    model = {False: "off", True: "film"}.get(lubrication, lubrication) if isinstance(lubrication, bool) \
        else lubrication
    if model not in LUBRICATION_MODELS:
        raise ConfigError(f"contact wall lubrication = {lubrication!r}: allowed values are "
                          f"{', '.join(LUBRICATION_MODELS)} (or True = film, False = off)")
    on, stokes = LUBRICATION_MODELS[model]
    if on and not (math.isfinite(h_res) and h_res > 0):
        raise ConfigError(f"contact wall h_res = {h_res!r}: the resolved film thickness must be > 0 "
                          "when lubrication is on")
    if stokes and radius is not None and h_res > STOKES_GAP_MAX * radius:
        raise ConfigError(f"contact wall h_res = {h_res!r}: the 'stokes' model needs h_res <= "
                          f"{STOKES_GAP_MAX} a = {STOKES_GAP_MAX * radius:g} (its tabulated range)")
    dtype = dtype or jnp.zeros(()).dtype
    f = lambda x: jnp.asarray(x, dtype)
    # off: no leaves, the graph of a wall without it
    fr = (f(zeta), f(s_f), None if cap is None else f(cap)) if zeta > 0 else (None, None, None)
    if z_top is not None and not (isinstance(z_top, (int, float)) and math.isfinite(z_top) and z_top > z):
        raise ConfigError(f"contact wall z_top = {z_top!r}: the lid plane must be a finite height above the "
                          f"wall plane z = {z:g}")
    return Wall(f(z), f(f_contact), f(h_res), f(on), f(stokes), fr[0], fr[1], fr[2],
                None if z_top is None else f(z_top))


# Exact Stokes resistance of a sphere moving parallel to a plane wall, at gap delta / a (the
# bispherical-coordinate series of O'Neill 1964 for translation and Dean & O'Neill 1963 for
# rotation, as tabulated by Goldman, Cox & Brenner 1967). Columns: delta / a; f_tt = F / (6 pi mu a U);
# f_tr = F / (6 pi mu a^2 Omega) (= T / (6 pi mu a^2 U), symmetric); f_rr = T / (8 pi mu a^3 Omega);
# f_zz = F / (6 pi mu a U) normal to the wall (Brenner 1961 series; -> a/delta - ln(delta/a)/5 + 0.971).
# Values from a numerical evaluation of those series (haloless/StupidCFD, WallSphereResTab.csv),
# checked here against the small-gap asymptotes (``stokes_wall_asymptotic``: 0.05 % / 0.3 % / 0.2 % at
# delta = 0.001 a) and the far-field reflections (Faxen f_tt at h = 4 a: 0.004 %).
_STOKES_TABLE = np.array([
    # delta/a  f_tt       f_tr        f_rr (x 6 pi mu a^3; scaled by 3/4 below)  f_zz (- a/delta below)
    [0.001, 4.6400382, 0.66548246, 4.1839783, 1002.351],
    [0.002, 4.2717312, 0.57446446, 3.8186464, 502.215],
    [0.005, 3.7867299, 0.45592759, 3.3412552, 202.033],
    [0.01, 3.4225330, 0.36868987, 2.9877302, 101.8962],
    [0.02, 3.0626292, 0.28508539, 2.6456529, 51.76073],
    [0.03, 2.8552570, 0.23868768, 2.4535240, 35.01591],
    [0.05, 2.5989633, 0.18390045, 2.2232813, 21.58582],
    [0.07, 2.4342391, 0.15063364, 2.0808461, 15.80924],
    [0.10, 2.2643030, 0.11835113, 1.9398016, 11.45916],
    [0.15, 2.0785583, 0.08599533, 1.7943146, 8.055355],
    [0.20, 1.9527071, 0.06618354, 1.7021856, 6.340887],
    [0.25, 1.8591131, 0.05274702, 1.6377725, 5.305324],
    [0.30, 1.7855781, 0.04306008, 1.5900077, 4.61072],
    [0.35, 1.7256543, 0.03578322, 1.5531647, 4.111776],
    [0.40, 1.6755280, 0.03015147, 1.5239268, 3.735617],
    [0.45, 1.6327617, 0.02569275, 1.5002174, 3.441634],
    [0.55, 1.5631975, 0.01915862, 1.4643041, 3.01129],
    [0.60, 1.5343821, 0.01672410, 1.4504654, 2.848907],
    [0.70, 1.4854156, 0.01296728, 1.4284548, 2.592396],
])
_STOKES_TABLE[:, 3] *= 0.75
_STOKES_TABLE[:, 4] -= 1.0 / _STOKES_TABLE[:, 0]  # smooth remainder of f_zz = a/delta + ...


def stokes_wall_asymptotic(gap):
    """Small-gap forms (f_tt, f_tr, f_rr) at delta / a = gap (O'Neill & Stewartson 1967; Goldman, Cox &
    Brenner 1967), with the constants that match the exact tabulation at delta = 0.001 a:
    f_tt = -8/15 ln + 0.9543, f_tr = -2/15 ln - 0.2573, f_rr = -2/5 ln + 0.3709 (GCB quote 0.9588,
    0.2526, 0.3817: within 0.1-0.4 % of the table there)."""
    lg = np.log(gap)
    return -8 / 15 * lg + 0.9543, -2 / 15 * lg - 0.2573, -0.4 * lg + 0.3709


def stokes_wall_resistance(gap):
    """(f_tt, f_tr, f_rr, f_zz) of the exact Stokes solution at delta / a = gap (numpy, float64): log-linear
    interpolation of ``_STOKES_TABLE`` for 0.001 <= gap <= 0.7, the asymptotic slopes below."""
    g = np.asarray(gap, np.float64)
    if np.any(g > STOKES_GAP_MAX) or np.any(g <= 0):
        raise ValueError(f"stokes_wall_resistance: gap / a = {gap!r} outside (0, {STOKES_GAP_MAX}]")
    lg, lt = np.log(g), np.log(_STOKES_TABLE[:, 0])
    below = np.minimum(lg - lt[0], 0.0)
    return tuple(np.interp(np.maximum(lg, lt[0]), lt, _STOKES_TABLE[:, k]) + slope * below + (1 / g if k == 4 else 0)
                 for k, slope in ((1, -8 / 15), (2, -2 / 15), (3, -0.4), (4, -0.2)))


def _stokes_excess(delta_over_a, hres_over_a):
    """Resistance the 'stokes' model adds: R(delta) - R(h_res), each of (f_tt, f_tr, f_rr, f_zz), zero for
    delta >= h_res (jnp, differentiable: log-linear interpolation; leading-log continuation below
    0.001 a)."""
    lt = jnp.asarray(np.log(_STOKES_TABLE[:, 0]), delta_over_a.dtype)
    lo = math.log(1e-3)
    slopes = (-8 / 15, -2 / 15, -0.4, -0.2)

    def f(g, k):
        lg = jnp.log(g)
        col = jnp.asarray(_STOKES_TABLE[:, k], delta_over_a.dtype)
        v = jnp.interp(jnp.clip(lg, lo, math.log(STOKES_GAP_MAX)), lt, col)
        return v + slopes[k - 1] * jnp.minimum(lg - lo, 0.0) + (1.0 / g if k == 4 else 0.0)

    d = jnp.minimum(delta_over_a, hres_over_a)
    return tuple(f(d, k) - f(hres_over_a, k) for k in (1, 2, 3, 4))


def _film_coefficients(delta, a, wall: Wall):
    """(d_tt, d_tr, d_rr, d_zz): added resistance in units 6 pi mu a, 6 pi mu a^2, 8 pi mu a^3, 6 pi mu a
    (module docstring) at gap delta [m], for the wall's model (film / stokes; all 0 when off)."""
    on = wall.lubrication > 0
    # with lubrication off (h_res may be 0) keep every term finite, so that 0 x term has a
    # zero, not a NaN, derivative
    h_res = jnp.where(on, wall.h_res, 1.0)
    log = jnp.maximum(jnp.log(h_res / delta), 0.0)
    film = (8 / 15 * log, 2 / 15 * log, 0.4 * log, a * jnp.maximum(1.0 / delta - 1.0 / h_res, 0.0))
    if wall.stokes is None:  # a Wall built without the field: the film model
        return tuple(wall.lubrication * f_ for f_ in film)
    ex = _stokes_excess(jnp.maximum(delta / a, 1e-6), jnp.clip(h_res / a, 1e-3, STOKES_GAP_MAX))
    return tuple(wall.lubrication * ((1.0 - wall.stokes) * f_ + wall.stokes * e_) for f_, e_ in zip(film, ex))


def lubrication_forces(R, V, omega, radius, wall: Wall, mu):
    """Force and torque of the unresolved gap (module docstring), (nc, 3) each."""
    a = jnp.broadcast_to(radius, R.shape[:1])
    delta = jnp.maximum(wall_gap_height(R, wall) - a, 1e-3 * a)
    n = jnp.zeros((3,), R.dtype).at[2].set(1.0)
    vn = V[:, 2]
    ut = V.at[:, 2].set(0.0)
    om_t = omega.at[:, 2].set(0.0)
    w = a[:, None] * jnp.cross(omega, n)
    d_tt, d_tr, d_rr, d_zz = _film_coefficients(delta, a, wall)
    six = 6.0 * jnp.pi * mu * a
    F = -six[:, None] * (d_tt[:, None] * ut - d_tr[:, None] * w)
    F = F.at[:, 2].add(-six * d_zz * vn)  # squeeze film
    T = (six * a * d_tr)[:, None] * jnp.cross(jnp.broadcast_to(n, ut.shape), ut) \
        - (8.0 * jnp.pi * mu * a**3 * d_rr)[:, None] * om_t
    return F, T


def friction_forces(R, V, omega, radius, wall: Wall, mu, power: int = POWER):
    """Force and torque of the contact friction (module docstring, 3.), (nc, 3) each [N, N m].
    Zero when the wall has no friction (``wall.friction`` None)."""
    if wall.friction is None:
        return jnp.zeros_like(V), jnp.zeros_like(omega)
    a = jnp.broadcast_to(radius, R.shape[:1])
    s = jnp.maximum(wall_gap_height(R, wall), 1e-3 * a)
    n = jnp.zeros((3,), R.dtype).at[2].set(1.0)
    gamma = wall.friction * 6.0 * jnp.pi * mu * a * friction_load_factor(s, wall, power)
    v_c = V.at[:, 2].set(0.0) - a[:, None] * jnp.cross(omega, n)
    F = -gamma[:, None] * v_c
    T = jnp.cross(-a[:, None] * n, F)
    return F, T


def friction_load_factor(s, wall: Wall, power: int = POWER):
    """The contact friction's load factor (s_f / s)^(p + 1) at centre height s [m], at most
    ``wall.friction_load_max`` where that is set (module docstring, 3.)."""
    factor = (wall.friction_height / s) ** (power + 1)
    return factor if wall.friction_load_max is None else jnp.minimum(factor, wall.friction_load_max)


def friction_coefficients(s, radius, wall: Wall, mu, power: int = POWER):
    """(translational, rotational) damping coefficients of the contact friction at height s [m],
    for the time step: gamma and a^2 gamma (0, 0 when off)."""
    if wall.friction is None:
        return 0.0, 0.0
    gamma = float(wall.friction) * 6 * math.pi * mu * radius * float(friction_load_factor(s, wall, power))
    return gamma, radius**2 * gamma


def friction_for_slip(slip, gap):
    """The zeta at which a quasi-steady force-free sphere at delta / a = gap, spun at Omega, rolls
    at U / (Omega a) = slip with the exact Stokes gap resistances: (f_tr + zeta) / (f_tt + zeta)
    = slip (module docstring, 3.). slip must lie between f_tr / f_tt and 1. A first guess for the
    SPH model, whose own resistances are higher, so the SPH slip at this zeta comes out lower."""
    tt, tr, _, _ = stokes_wall_resistance(gap)
    if not (tr / tt < slip < 1.0):
        raise ConfigError(f"slip = {slip!r}: must lie between the smooth-sphere value {tr / tt:.4g} at gap "
                          f"{gap:g} a and 1 (rolling without slip)")
    return (slip * tt - tr) / (1.0 - slip)


def lubrication_coefficients(s, radius, wall: Wall, mu):
    """(translational, rotational, squeeze) damping coefficients at height s, for the time step."""
    delta = max(s - radius, 1e-3 * radius)
    if not float(wall.lubrication):
        return 0.0, 0.0, 0.0
    d_tt, _, d_rr, d_zz = (float(x) for x in _film_coefficients(jnp.asarray(delta), jnp.asarray(radius), wall))
    six = 6 * math.pi * mu * radius
    return six * d_tt, 8 * math.pi * mu * radius**3 * d_rr, six * d_zz


def wall_gap_height(R, wall: Wall):
    """Height s of the colloid centres above the wall plane, (nc,) [m]."""
    return R[:, -1] - wall.z


def wall_forces(R, radius, wall: Wall, power: int = POWER):
    """Normal contact force f_c (a / s)^(p+1) on each colloid, along +last axis, (nc, D) [N]
    (minus the lid's f_c (a / s')^(p+1) when ``wall.z_top`` is set).

    radius: (nc,) or scalar [m]. s is clipped at 1e-3 a from below so that a colloid that
    has tunnelled (s <= 0, which the time step is chosen to prevent) gives a huge finite
    push back rather than inf/NaN.
    """
    s = wall_gap_height(R, wall)
    a = jnp.broadcast_to(radius, s.shape)
    s = jnp.maximum(s, 1e-3 * a)
    fn = wall.f_contact * (a / s) ** (power + 1)
    if wall.z_top is not None:  # the lid pushes down with the same law in its own gap
        s_top = jnp.maximum(wall.z_top - R[:, -1], 1e-3 * a)
        fn = fn - wall.f_contact * (a / s_top) ** (power + 1)
    return jnp.zeros_like(R).at[:, -1].set(fn)


def wall_energy(R, radius, wall: Wall, power: int = POWER):
    """Contact energy sum_i f_c a/p (a / s_i)^p [J] (its -gradient is ``wall_forces``)."""
    s = wall_gap_height(R, wall)
    a = jnp.broadcast_to(radius, s.shape)
    e = jnp.sum(wall.f_contact * a / power * (a / s) ** power)
    if wall.z_top is not None:
        e = e + jnp.sum(wall.f_contact * a / power * (a / (wall.z_top - R[:, -1])) ** power)
    return e


def rest_height(radius, f_contact, load, power: int = POWER):
    """Height s_eq where the contact force balances a downward load (e.g. the buoyant weight)."""
    return radius * (f_contact / load) ** (1.0 / (power + 1))


def wall_range(radius, power: int = POWER):
    """Distance over which the wall force changes by a factor e near contact [m]."""
    return radius / (power + 1)


def pair_range(radius, power: int = POWER):
    """Same for the colloid-colloid steric force at contact r = d = 2 a [m]."""
    return 2.0 * radius / (power + 1)


def wall_contact_stiffness(radius, f_contact, power: int = POWER):
    """dF/ds at contact, (p + 1) f_c / a [N/m]."""
    return (power + 1) * f_contact / radius


def pair_contact_stiffness(moment, radius, power: int = POWER):
    """Radial stiffness at contact r = d of the steric repulsion plus the head-to-tail dipole
    attraction, p (p + 1) U_H(d) / d^2 + 24 mu0 m^2 / (4 pi d^5) [N/m] (the radial block of
    ``reduced._pair_blocks`` at contact)."""
    d = 2.0 * radius
    u = MU0 * moment**2 / (16.0 * jnp.pi * d**3)
    return power * (power + 1) * u / d**2 + 24.0 * MU0 / (4.0 * jnp.pi) * moment**2 / d**5
