"""State pytrees of a simulation.

Three kinds of objects, kept apart on purpose:

* ``Particles`` / ``SimState`` -- arrays that change every step (positions, velocities, ...).
* ``Params`` -- physical parameters as array leaves, so ``jax.grad`` and ``jax.vmap`` over
  them work (e.g. ``jax.grad(loss)(params)`` gives d loss / d viscosity).
* ``Static`` -- counts, kernel, dimension, box: hashable, used as a static jit argument.

All quantities are SI (m, s, kg, Pa) unless a scene says it is nondimensional; the solver
itself only needs a consistent unit system.

Particles are stored in a fixed order: fluid particles first, then wall particles, then
colloid member particles. ``Static`` holds the counts, so the slices are static.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

FLUID, WALL, COLLOID = 0, 1, 2


class Particles(NamedTuple):
    """Per-particle arrays. N particles in ``dim`` dimensions."""

    r: jax.Array  # (N, dim) position [m]
    v: jax.Array  # (N, dim) velocity [m/s]; for wall particles the prescribed wall velocity
    rho: jax.Array  # (N,) density [kg/m^3]
    mass: jax.Array  # (N,) mass [kg]
    kind: jax.Array  # (N,) int32: FLUID, WALL or COLLOID
    acc: jax.Array  # (N, dim) acceleration of the last force evaluation [m/s^2] (KDK scheme)


class SimState(NamedTuple):
    particles: Particles
    t: jax.Array  # () simulated time [s]
    step: jax.Array  # () int32 step counter


class Params(NamedTuple):
    """Differentiable physical parameters (all array leaves)."""

    rho0: jax.Array  # reference density [kg/m^3]
    c0: jax.Array  # artificial sound speed [m/s]
    gamma: jax.Array  # Tait exponent (7 for water)
    nu: jax.Array  # kinematic viscosity [m^2/s]
    body_force: jax.Array  # (dim,) body acceleration, e.g. gravity [m/s^2]
    h: jax.Array  # smoothing length [m]
    p_background: jax.Array  # background pressure added to the Tait pressure [Pa]

    @property
    def mu(self):
        """Dynamic viscosity at the reference density [Pa s]."""
        return self.rho0 * self.nu


def make_params(*, rho0, c0, nu, h, body_force, gamma=7.0, p_background=0.0, dtype=None) -> Params:
    """Build a ``Params`` with every leaf an array of ``dtype`` (default: JAX's float)."""
    dtype = dtype or jnp.zeros(()).dtype
    f = lambda x: jnp.asarray(x, dtype=dtype)
    return Params(rho0=f(rho0), c0=f(c0), gamma=f(gamma), nu=f(nu),
                  body_force=f(body_force), h=f(h), p_background=f(p_background))


@dataclasses.dataclass(frozen=True)
class Static:
    """Hashable settings fixed for a run (changing one recompiles).

    box: periodic box lengths used by the neighbour search. Non-periodic directions are
    padded by the scene builder so that no interaction wraps around them.
    cutoff: neighbour cutoff radius [m] = kernel support radius at the largest h allowed.
    wall_normal_axis: not needed by the Adami walls; kept None.
    """

    dim: int
    n_fluid: int
    n_wall: int
    box: tuple
    periodic: tuple
    kernel: str
    dx: float
    cutoff: float
    n_colloid: int = 0
    density_bounds: tuple = (0.5, 1.5)  # allowed rho/rho0 range; outside is "unstable"
    density_diffusion: float = 0.0  # delta of delta-SPH (Molteni & Colagrossi); 0 = off
    shifting: float = 0.0  # particle-shifting coefficient beta (dr = -beta h^2 grad C); 0 = off
    # closed container: keep the fluid's SPH volume sum m / rho fixed each step (fluid.conserve_volume)
    conserve_volume: bool = False
    # colloids: drop each body's discrete response to the uniform part of the fluid pressure
    # (rigid module docstring, "Pressure closure"); False = the plain pair-force reaction
    pressure_closure: bool = False
    name: str = "custom"

    @property
    def n(self) -> int:
        return self.n_fluid + self.n_wall + self.n_colloid

    @property
    def fluid_slice(self) -> slice:
        return slice(0, self.n_fluid)

    @property
    def wall_slice(self) -> slice:
        return slice(self.n_fluid, self.n_fluid + self.n_wall)

    @property
    def solid_slice(self) -> slice:
        """Walls and colloid members: every particle that is a no-slip boundary for the fluid."""
        return slice(self.n_fluid, self.n)

    @property
    def colloid_slice(self) -> slice:
        return slice(self.n_fluid + self.n_wall, self.n)


def make_particles(r, v, rho, mass, kind, dtype=None) -> Particles:
    dtype = dtype or jnp.zeros(()).dtype
    r = jnp.asarray(r, dtype)
    return Particles(r=r, v=jnp.asarray(v, dtype), rho=jnp.asarray(rho, dtype),
                     mass=jnp.asarray(mass, dtype), kind=jnp.asarray(kind, jnp.int32),
                     acc=jnp.zeros_like(r))


def make_state(particles: Particles, t=0.0) -> SimState:
    return SimState(particles=particles, t=jnp.asarray(t, particles.r.dtype),
                    step=jnp.asarray(0, jnp.int32))


class Scene(NamedTuple):
    """What every scene builder returns."""

    state: SimState
    params: Params
    static: Static
