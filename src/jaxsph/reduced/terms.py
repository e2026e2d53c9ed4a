"""Optional roller terms: heading alignment and heading (wall-normal) rotational noise.

A term is a small pytree of array parameters (differentiable, vmappable) placed in
``ReducedParams.terms``; the roller step applies the terms it finds there, nothing else
switches them on:

    p = p._replace(terms=(heading_alignment(align=1.0, selfalign=1.0), heading_noise(0.5)))

Both act on the rolling direction only: they turn a roller's moment (and angular velocity)
about the wall normal z, so the rocking plane turns while the rocking is untouched.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsph.colloids import magnetics as mag
from jaxsph.errors import ConfigError
from jaxsph.reduced.params import check_values

HEADING_RANGE = 20.0  # radii: centre distance beyond which rollers do not align their headings
Z_AXIS = jnp.array([0.0, 0.0, 1.0])


def turn_about_z(v, angle):
    """Vectors v (N, 3) turned about the wall normal z by angle (N,) [rad]."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=-1)


def roller_heading_rate(r, vbar, params, align, selfalign):
    """Turning rate of each roller's rolling direction about z (N,) [rad/s].

        dpsi_i/dt = (c_a/a) sum_j w(r_ij) (e_i x vbar_j) . z + c_s/(alpha_t a) (e_i x F_c,i) . z

    r (N, 2) [m]; vbar (N, 2) [m/s] the period-averaged rolling velocity
    (``RollerState.vbar``), e_i = vbar_i/|vbar_i|; c_a = align, c_s = selfalign [-]; w = (2a/r_ij)^3 within HEADING_RANGE radii (the 1/r^3 decay of a
    roller's wall-bounded far flow), 0 beyond; F_c = -2 kappa r the confinement force.
    A phenomenological, calibrated term (polar alignment in the spirit of Bricard et al. 2013,
    plus a turn toward the trap force); see docs/model_reduced.md.
    """
    a = params.radius
    _, dist, inv, mask = mag.pair_vectors(r)
    near = mask & (dist < HEADING_RANGE * a)
    w = jnp.where(near, (2.0 * a * inv) ** 3, 0.0)
    speed = jnp.sqrt(jnp.sum(vbar * vbar, axis=-1) + 1e-18)  # floor 1 nm/s: finite derivative at rest
    e = vbar / speed[:, None]  # (0, 0) while vbar = 0: no turn
    toward_j = e[:, 0:1] * vbar[None, :, 1] - e[:, 1:2] * vbar[None, :, 0]  # (e_i x vbar_j) . z
    f_c = mag.confinement_forces(r, params.kappa)
    toward_trap = e[:, 0] * f_c[:, 1] - e[:, 1] * f_c[:, 0]
    return (align * jnp.sum(w * toward_j, axis=1) + selfalign * toward_trap / params.alpha_t) / a


class HeadingAlignment(NamedTuple):
    """Heading alignment term: align = c_a, selfalign = c_s of ``roller_heading_rate`` [-]."""

    align: jax.Array
    selfalign: jax.Array

    def update(self, u, omega, vbar, r, roll, dt, params):
        """One step of the term: (u, omega, vbar) after the turn.

        vbar (N, 2) [m/s] relaxes toward the step's rolling velocity roll/dt (roll (N, 2) [m])
        with time constant 1/f; then u and omega (N, 3) turn about z by dt * heading rate.
        """
        vbar = vbar + (roll / dt - vbar) * (1.0 - jnp.exp(-dt * params.f))
        turn = dt * roller_heading_rate(r, vbar, params, self.align, self.selfalign)
        return turn_about_z(u, turn), turn_about_z(omega, turn), vbar


class HeadingNoise(NamedTuple):
    """Rotational noise about the wall normal only, D_r = strength [rad^2/s]: the rolling
    direction diffuses, the rocking is untouched (the shape imperfections of Kaiser et al. 2017)."""

    strength: jax.Array

    def kicks(self, key, h, n_sub, n, dtype):
        """Rotation vectors (n_sub, N, 3) [rad] about z, variance 2 D_r h per sub-step h [s]."""
        kick = jnp.sqrt(2.0 * self.strength * h) * jax.random.normal(key, (n_sub, n, 1), dtype)
        return kick * Z_AXIS


def heading_alignment(align=0.0, selfalign=0.0, dtype=None) -> HeadingAlignment:
    """A :class:`HeadingAlignment` with array leaves of ``dtype`` (ConfigError if negative or not finite)."""
    check_values(dict(align=align, selfalign=selfalign), nonnegative=("align", "selfalign"))
    dtype = dtype or jnp.zeros(()).dtype
    return HeadingAlignment(align=jnp.asarray(align, dtype), selfalign=jnp.asarray(selfalign, dtype))


def heading_noise(strength, dtype=None) -> HeadingNoise:
    """A :class:`HeadingNoise` of D_r = strength [rad^2/s] (ConfigError if negative or not finite)."""
    check_values(dict(strength=strength), nonnegative=("strength",))
    return HeadingNoise(strength=jnp.asarray(strength, dtype or jnp.zeros(()).dtype))


TERMS = (HeadingAlignment, HeadingNoise)  # all rollers-only


def find(terms, kind):
    """The term of type ``kind`` in ``terms`` (None if absent; ConfigError if given twice or unknown)."""
    found = None
    for t in terms:
        if not isinstance(t, TERMS):
            raise ConfigError(f"terms: {type(t).__name__} is not a reduced-model term; allowed: "
                              f"{', '.join(c.__name__ for c in TERMS)}")
        if isinstance(t, kind):
            if found is not None:
                raise ConfigError(f"terms: {kind.__name__} given twice")
            found = t
    return found
