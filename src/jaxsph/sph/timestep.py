"""Explicit WCSPH time-step limits.

* acoustic CFL:   dt <= 0.25 h / (c0 + |v|max)
* viscous:        dt <= 0.125 h^2 / nu
* body/pair force: dt <= 0.25 sqrt(h / |a|max)

The stable step is the smallest of the three. A user-given dt above it is refused unless
forced (``choose_dt(..., force=True)``), since the run would blow up or be silently wrong.

With rigid colloids (``colloid_time_step_limits``) four more limits join them:

* field:             dt <= 1 / (20 f)          (at least 20 steps per AC field period)
* contact_range:     dt <= 0.25 l / v          (no colloid moves more than a quarter of the
                     contact range l per step: l = a/25 for the wall, v the colloid speed
                     bound; l = 2a/25 with the pair speed 2 v for the colloid-colloid steric)
* contact_stiffness: dt <= 0.2 sqrt(M / k)     (the contact spring k at contact is resolved)
* contact_damping:   dt <= 0.5 M / c           (explicit lubrication drag c of the unresolved
                     film at the current gap plus the optional contact friction,
                     translational / squeeze / rotational (I / c))

(see ``jaxsph.colloids.contact`` for the ranges and stiffnesses). In the scenes the SPH limits
govern; a user dt above any limit is refused (one-line ConfigError naming the limit).
"""

from __future__ import annotations

import math

import numpy as np

from jaxsph.colloids import contact
from jaxsph.errors import ConfigError

CFL_ACOUSTIC = 0.25
CFL_VISCOUS = 0.125
CFL_FORCE = 0.25


def time_step_limits(state, params, static) -> dict:
    """The three limits [s] and their minimum ``dt``, as Python floats."""
    fluid = static.fluid_slice
    v = np.asarray(state.particles.v[fluid], dtype=np.float64)
    a = np.asarray(state.particles.acc[fluid], dtype=np.float64)
    h = float(params.h)
    vmax = float(np.sqrt((v**2).sum(-1)).max()) if v.size else 0.0
    amax = max(float(np.linalg.norm(np.asarray(params.body_force, dtype=np.float64))),
               float(np.sqrt((a**2).sum(-1)).max()) if a.size else 0.0)
    acoustic = CFL_ACOUSTIC * h / (float(params.c0) + vmax)
    nu = float(params.nu)
    viscous = CFL_VISCOUS * h * h / nu if nu > 0 else math.inf
    force = CFL_FORCE * math.sqrt(h / amax) if amax > 0 else math.inf
    return {"acoustic": acoustic, "viscous": viscous, "force": force,
            "dt": min(acoustic, viscous, force)}


def choose_dt(limits: dict, user_dt=None, force: bool = False, forcible: bool = True) -> float:
    """The step to use: the stable limit, or ``user_dt`` if it is within it (or forced).

    ``forcible``: whether the caller offers ``time.force_dt`` (a run config does; the
    validation cases do not), which decides the hint of the error message."""
    if user_dt is None:
        return limits["dt"]
    if not (user_dt > 0 and math.isfinite(user_dt)):
        raise ConfigError(f"time.dt = {user_dt!r}: must be a positive finite number of seconds")
    if user_dt > limits["dt"] * (1 + 1e-9) and not force:
        which = min((k for k in limits if k != "dt"), key=lambda k: limits[k])
        raise ConfigError(
            f"time.dt = {user_dt:.4g} s exceeds the stable step {limits['dt']:.4g} s "
            f"({which} limit); use dt <= {limits['dt']:.4g}" + (" or set time.force_dt = true" if forcible else ""))
    return float(user_dt)


def describe(limits: dict) -> str:
    return ("time-step limits [s]: acoustic {acoustic:.4g}, viscous {viscous:.4g}, "
            "force {force:.4g} -> stable dt {dt:.4g}").format(**limits)


FIELD_STEPS = 20  # steps per AC field period, at least


def colloid_time_step_limits(state, params, static, bodies, ext, *, speed: float = 0.0) -> dict:
    """The SPH limits of ``time_step_limits`` plus the field and contact limits [s].

    state: a ``rigid.CoupledState``; bodies, ext: ``rigid.Bodies`` / ``rigid.External``.
    speed: a bound on the colloids' translational speed during the run [m/s] (the scene's
    estimate); the current max |V| is used when larger. Limits that do not apply (no field,
    one colloid, no wall, zero speed) are inf.
    """
    lim = time_step_limits(state.sim, params, static)
    f = float(ext.freq)
    lim["field"] = 1.0 / (FIELD_STEPS * f) if f > 0 and float(ext.b0) != 0 else math.inf
    V = np.asarray(state.colloids.V, np.float64)
    v = max(float(speed), float(np.sqrt((V**2).sum(-1)).max()) if V.size else 0.0)
    radius = np.asarray(bodies.radius, np.float64)
    mass = np.asarray(bodies.mass, np.float64)
    nc = len(radius)
    rng, stiff = math.inf, math.inf
    wall = getattr(ext, "wall", None)
    if wall is not None and float(wall.f_contact) > 0:
        rng = min(rng, float(contact.wall_range(radius.min())) / max(v, 1e-300))
        k = contact.wall_contact_stiffness(radius, float(wall.f_contact))
        stiff = min(stiff, float(np.min(np.sqrt(mass / k))))
    if nc > 1 and float(ext.steric) > 0:
        m = float(np.linalg.norm(np.asarray(bodies.moment_body, np.float64), axis=-1).max())
        a = float(radius.mean())
        rng = min(rng, float(contact.pair_range(a)) / max(2.0 * v, 1e-300))
        k = float(contact.pair_contact_stiffness(m, a))
        if k > 0:
            stiff = min(stiff, math.sqrt(float(mass.min()) / k))
    damp = math.inf
    lubricated = wall is not None and wall.lubrication is not None and float(wall.lubrication) > 0
    if lubricated or (wall is not None and getattr(wall, "friction", None) is not None):
        if static.dim != 3:
            raise ConfigError(f"contact wall: the lubrication film model and the contact friction are 3D only "
                              f"(sphere on a plane); this scene is {static.dim}D: make the wall with "
                              f"lubrication=False and friction=0")
        s = np.asarray(state.colloids.R, np.float64)[:, -1] - float(wall.z)
        # the squeeze coefficient grows as 1/gap: bound it at half the present gap, below which
        # the steep contact push keeps the body (the rollers dip by ~10 % of their gap)
        s = radius + 0.5 * np.maximum(s - radius, 0.0)
        inertia = np.asarray(bodies.inertia, np.float64)
        mu = float(params.rho0) * float(params.nu)
        # only the degrees of freedom that move under the drag count (a held height or a prescribed
        # spin is not integrated): free_trans (nc,) or per axis (nc, D)
        ft = np.asarray(bodies.free_trans, np.float64).reshape(nc, -1)
        ft = np.broadcast_to(ft, (nc, static.dim))
        fr = np.asarray(bodies.free_rot, np.float64)
        for i in range(nc):
            ct, cr, cn = contact.lubrication_coefficients(float(s[i]), float(radius[i]), wall, mu) \
                if lubricated else (0.0, 0.0, 0.0)
            gt, gr = contact.friction_coefficients(float(s[i]), float(radius[i]), wall, mu)
            ct, cr = ct + gt, cr + gr
            for c, mm in ((ct * (ft[i, :-1].max() > 0), mass[i]), (cn * (ft[i, -1] > 0), mass[i]),
                          (cr * (fr[i] > 0), inertia[i])):
                if c > 0:
                    damp = min(damp, float(mm) / c)
    lim["contact_damping"] = 0.5 * damp
    lim["contact_range"] = contact.RANGE_FRACTION * rng if v > 0 else math.inf
    lim["contact_stiffness"] = contact.STIFFNESS_CFL * stiff
    lim["dt"] = min(v_ for k_, v_ in lim.items() if k_ != "dt")
    return lim


def describe_colloid(limits: dict) -> str:
    parts = ", ".join(f"{k} {v:.4g}" for k, v in limits.items() if k != "dt")
    which = min((k for k in limits if k != "dt"), key=lambda k: limits[k])
    return f"time-step limits: {parts} -> dt {limits['dt']:.4g} ({which} governs)"
