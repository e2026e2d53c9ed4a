"""Magnetic, steric, confinement and gravity terms for point-dipole colloids (SI units).

All functions are pure ``jax.numpy``, shape-polymorphic in the spatial dimension D (2 or 3)
and safe under ``jit``, ``grad`` and ``vmap``. Positions ``pos`` are (N, D) [m], moments
``m`` are (N, D) [A m^2], fields are flux densities B [T]. Pair sums run over all pairs
(no cutoff unless one is given); the self pair is masked with the "double where" trick so
that gradients stay finite.

Physics (derived from the dipole energy, not transcribed from the paper's eqs. 5 and 8)
----------------------------------------------------------------------------------------
With r = r_j - r_i, rhat = r/|r|:

* energy of a pair   U_ij = mu0/(4 pi |r|^3) [ m_i.m_j - 3 (m_i.rhat)(m_j.rhat) ]
* field of i at j    B_i(r_j) = mu0/(4 pi |r|^3) [ 3 rhat (rhat.m_i) - m_i ]
* force on j         F_j = -dU_ij/dr_j
                         = 3 mu0/(4 pi |r|^4) [ (m_i.rhat) m_j + (m_j.rhat) m_i + (m_i.m_j) rhat
                                                - 5 (m_i.rhat)(m_j.rhat) rhat ]
  (side by side: repulsion 3 mu0 m^2/(4 pi r^4); head to tail: attraction twice that).
* torque on j        T_j = m_j x (B_ext + sum_i B_i(r_j))   (3D vector; in 2D the scalar
                      z component m_x B_y - m_y B_x).

A moment in a static field feels a torque that turns it towards the field (energy -m.B
decreases), which the tests check.

Steric repulsion (paper Sec. II B 2, in SI units, scaled at contact)
--------------------------------------------------------------------
    U_H(r) = mu0 m^2 / (16 pi d^3) (d / r)^24,    d = 2 * radius (contact distance).

The paper writes m^2/(16 pi a^3) (a/r)^24 in Gaussian units with an ambiguous a; in SI the
dipolar energy scale carries mu0/(4 pi), so the steric scale is one quarter of the
side-by-side dipole energy at contact, mu0 m^2/(4 pi d^3). Its force at r = d,
24 U_H(d)/d = 6 mu0 m^2/(4 pi d^4), exactly balances the head-to-tail dipole attraction at
contact, so touching chains sit at r = d.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxsph.units import MU0

_K = MU0 / (4.0 * jnp.pi)  # mu0 / (4 pi) [T m / A]


# ----------------------------------------------------------------------------- pair geometry
def pair_vectors(pos, cutoff=None, period=None):
    """All-pairs separation data.

    Returns (r, dist, inv, mask) with r[i, j] = pos[j] - pos[i] (N, N, D), dist and
    inv = 1/dist (N, N), mask (N, N) True for the pairs that interact (i != j and, if a
    cutoff [m] is given, dist < cutoff). Masked entries of dist/inv are 1 and of r are 0,
    so nothing downstream (values or gradients) becomes NaN. period: optional (D,) lengths of
    a periodic box [m], 0 along open axes: r is then the minimum-image separation (each pair
    interacts with the nearest copy only; no lattice sum).
    """
    pos = jnp.asarray(pos)  # a host float64 array becomes the default float dtype first
    n = pos.shape[0]
    r = pos[None, :, :] - pos[:, None, :]
    if period is not None:
        L = jnp.asarray(period, r.dtype)
        safe = jnp.where(L > 0, L, 1.0)
        r = r - jnp.where(L > 0, safe * jnp.round(r / safe), 0.0)
    off_diag = ~jnp.eye(n, dtype=bool)
    # double where: replace the self-pair separation by a harmless unit vector *before* the
    # norm, so that d|r|/dr is never evaluated at r = 0.
    r_safe = jnp.where(off_diag[..., None], r, jnp.ones_like(r))
    dist = jnp.sqrt(jnp.sum(r_safe * r_safe, axis=-1))
    mask = off_diag
    if cutoff is not None:
        mask = mask & (dist < cutoff)
    dist = jnp.where(mask, dist, 1.0)
    r = jnp.where(mask[..., None], r_safe, 0.0)
    return r, dist, 1.0 / dist, mask


# ----------------------------------------------------------------------------- dipoles
def dipole_energy(pos, m, cutoff=None, period=None):
    """Total dipole-dipole energy sum_{i<j} U_ij [J] (all pairs, or within ``cutoff``)."""
    r, _, inv, mask = pair_vectors(pos, cutoff, period)
    rhat = r * inv[..., None]
    mi_r = jnp.einsum("ijd,id->ij", rhat, m)
    mj_r = jnp.einsum("ijd,jd->ij", rhat, m)
    mimj = m @ m.T
    u = _K * inv**3 * (mimj - 3.0 * mi_r * mj_r)
    return 0.5 * jnp.sum(jnp.where(mask, u, 0.0))


def dipole_fields(pos, m, cutoff=None, period=None):
    """Field at each particle from all the others, B_j = sum_i B_i(r_j), (N, D) [T]."""
    r, _, inv, mask = pair_vectors(pos, cutoff, period)
    rhat = r * inv[..., None]
    mi_r = jnp.einsum("ijd,id->ij", rhat, m)  # (m_i . rhat_ij)
    b = _K * inv[..., None] ** 3 * (3.0 * rhat * mi_r[..., None] - m[:, None, :])
    b = jnp.where(mask[..., None], b, 0.0)
    return jnp.sum(b, axis=0)


def dipole_forces(pos, m, cutoff=None, period=None):
    """Force on each particle from all the others, F_j = sum_i F_ij, (N, D) [N]."""
    r, _, inv, mask = pair_vectors(pos, cutoff, period)
    rhat = r * inv[..., None]
    mi_r = jnp.einsum("ijd,id->ij", rhat, m)
    mj_r = jnp.einsum("ijd,jd->ij", rhat, m)
    mimj = m @ m.T
    pref = 3.0 * _K * inv**4
    f = pref[..., None] * (
        mi_r[..., None] * m[None, :, :]
        + mj_r[..., None] * m[:, None, :]
        + (mimj - 5.0 * mi_r * mj_r)[..., None] * rhat
    )
    f = jnp.where(mask[..., None], f, 0.0)
    return jnp.sum(f, axis=0)


def cross(a, b):
    """Cross product; for D = 2 the scalar z component a_x b_y - a_y b_x."""
    if a.shape[-1] == 2:
        return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return jnp.cross(a, b)


def magnetic_torques(m, b):
    """Torque m x B on each moment, (N, 3) [N m] in 3D, (N,) z component in 2D."""
    return cross(m, b)


def dipole_torques(pos, m, b_ext, cutoff=None, period=None):
    """Torque on each moment from the external field plus the other dipoles.

    b_ext: (D,) or (N, D) external field [T]. Returns (N, 3) in 3D or (N,) in 2D [N m].
    """
    b = dipole_fields(pos, m, cutoff, period) + b_ext
    return magnetic_torques(m, b)


def zeeman_energy(m, b_ext):
    """Energy -sum_j m_j . B_ext [J] of the moments in the external field."""
    return -jnp.sum(m * b_ext)


# ----------------------------------------------------------------------------- external field
def ac_field(t, b0, f, axis):
    """Uniaxial AC field B(t) = b0 sin(2 pi f t) * axis [T].

    t [s], b0 amplitude [T] (use units.oe_to_tesla for Oe), f [Hz], axis: unit vector (D,).
    """
    return b0 * jnp.sin(2.0 * jnp.pi * f * t) * jnp.asarray(axis)


# ----------------------------------------------------------------------------- steric
def steric_energy_scale(moment, radius):
    """Steric energy scale mu0 m^2/(16 pi d^3) with d = 2 radius [J]."""
    d = 2.0 * radius
    return MU0 * moment**2 / (16.0 * jnp.pi * d**3)


def steric_energy(pos, moment, radius, power=24, period=None):
    """Total steric energy sum_{i<j} mu0 m^2/(16 pi d^3) (d/r)^power [J], d = 2 radius.

    moment: magnitude |m| [A m^2] (scalar), radius [m] (scalar).
    """
    _, _, inv, mask = pair_vectors(pos, period=period)
    d = 2.0 * radius
    u = steric_energy_scale(moment, radius) * (d * inv) ** power
    return 0.5 * jnp.sum(jnp.where(mask, u, 0.0))


def steric_forces(pos, moment, radius, power=24, period=None):
    """Steric force on each particle, -grad of ``steric_energy`` in closed form, (N, D) [N]."""
    r, _, inv, mask = pair_vectors(pos, period=period)
    d = 2.0 * radius
    u = steric_energy_scale(moment, radius) * (d * inv) ** power
    # F_on_j = -dU/dr_j = power * U / |r| * rhat  (pushes j away from i)
    mag = jnp.where(mask, power * u * inv * inv, 0.0)  # power U / |r|^2
    return jnp.sum(mag[..., None] * r, axis=0)


# ----------------------------------------------------------------------------- confinement etc.
def confinement_energy(r_par, kappa):
    """Harmonic confinement sum_i kappa |r_par,i|^2 [J] (paper's U^C = kappa r^2; kappa [N/m]).

    r_par: (N, 2) in-plane positions measured from the confinement centre [m].
    """
    return kappa * jnp.sum(r_par * r_par)


def confinement_forces(r_par, kappa):
    """F = -grad(kappa |r|^2) = -2 kappa r_par, (N, 2) [N]."""
    return -2.0 * kappa * r_par


def kappa_from_lens(radius, rho_particle, rho_fluid, lens_curvature_radius, g=9.80665):
    """Confinement stiffness of a heavy sphere on a concave lens [N/m].

    A sphere of radius a on a spherical bottom of curvature radius R_c sits at height
    h ~ r^2 / (2 (R_c - a)) ~ r^2/(2 R_c), so the buoyancy-corrected gravitational energy
    is Delta m g r^2 / (2 R_c) = kappa r^2 with kappa = Delta m g / (2 R_c).
    """
    dm = (rho_particle - rho_fluid) * (4.0 / 3.0) * jnp.pi * radius**3
    return dm * g / (2.0 * lens_curvature_radius)


def sphere_mass(radius, rho_particle):
    """Mass of a sphere [kg]."""
    return rho_particle * (4.0 / 3.0) * jnp.pi * radius**3


def sphere_inertia(radius, rho_particle):
    """Moment of inertia 2/5 m a^2 of a homogeneous sphere [kg m^2]."""
    return 0.4 * sphere_mass(radius, rho_particle) * radius**2


def gravity_buoyancy_force(radius, rho_particle, rho_fluid, g=9.80665, dim=3):
    """Weight minus buoyancy of a sphere, a (dim,) vector along -z [N]."""
    w = (rho_particle - rho_fluid) * (4.0 / 3.0) * jnp.pi * radius**3 * g
    return jnp.zeros(dim).at[dim - 1].set(-w)


def wall_contact_force(z, radius, stiffness, z_wall=0.0):
    """Soft normal contact with a bottom wall at z_wall: F_z = k max(radius - (z - z_wall), 0).

    z: (N,) heights of the sphere centres [m]; stiffness k [N/m]. Returns (N,) [N] (>= 0).
    The overlap is smoothed nowhere (a kink at contact): it is a penalty, not a model of
    lubrication.
    """
    overlap = radius - (z - z_wall)
    return stiffness * jnp.maximum(overlap, 0.0)
