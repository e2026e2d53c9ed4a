"""Time stepping: one WCSPH step, ``lax.scan`` rollouts, and the host-side chunk driver.

Scheme: kick-drift-kick velocity Verlet, with the density drifted together with the
positions (a leapfrog in which (r, rho) are the "positions" and v the "momenta").
With a_n stored in the state from the previous force evaluation:

    v_{n+1/2} = v_n + dt/2 a_n                      (fluid particles)
    r_{n+1}   = r_n + dt v_{n+1/2}                  (walls move with their prescribed v)
    [neighbour-list update; pair geometry at r_{n+1}, computed once]
    rho_{n+1} = rho_n + dt D(r_{n+1}, v_{n+1/2})    (continuity)
    [wall extrapolation with p(rho_{n+1})]
    a_{n+1}   = A(r_{n+1}, v_{n+1/2}, rho_{n+1})    (pressure + viscosity + body force)
    v_{n+1}   = v_{n+1/2} + dt/2 a_{n+1}

The pressure must come from the *updated* density: evaluating D and A at the same old
density in one pass makes the acoustic (rho, v) oscillation grow every step (it is then
forward Euler for that pair); the Taylor-Green vortex then blows up by t ~ 0.2.
The viscous term sees the mid-step velocity (first-order in dt for that term only).

Each half kick changes the total momentum by dt/2 sum_i m_i a_i, which is zero for the
antisymmetric pair forces without walls or body force, so a periodic box conserves linear
momentum to round-off.

Pure functions (``make_step``, ``make_rollout``) are what ``jax.grad`` / ``jax.vmap`` see.
``Simulator`` runs chunks of steps in one jitted scan, checks jax-md's overflow flag on the
host after each chunk and, on overflow, reallocates a larger list and redoes the chunk from
its start, so no result rests on a silently truncated neighbour list.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsph.sph import neighbors
from jaxsph.sph.boundaries import wall_extrapolation
from jaxsph.errors import UnstableRunError
from jaxsph.sph.fluid import (Pairs, conserve_volume, continuity_rate, momentum_rate, shifting_displacement,
                              tait_pressure)
from jaxsph.sph.kernels import get_kernel
from jaxsph.sph.state import Params, SimState, Static


class Forces(NamedTuple):
    acc: jnp.ndarray  # (N, dim) acceleration incl. body force (0 for non-fluid particles)
    rho: jnp.ndarray  # (N,) density with the solid (wall, colloid) densities filled in
    p: jnp.ndarray  # (N,) pressure with the solid pressures filled in
    v_visc: jnp.ndarray  # (N, dim) velocities seen by the viscous term (solids: ghost velocity)
    mass: jnp.ndarray  # (N,) masses used (solids: rho_s dx^d)
    shift: jnp.ndarray | None = None  # (n_fluid, dim) particle-shifting displacement [m]; None without shifting


def fluid_forces(static: Static, pairs: Pairs, v_visc, rho, p, mass, state_mass, params: Params) -> Forces:
    """Forces from the fluid rows' pass, with the solid rows' state already filled into v_visc, rho,
    p and mass (``make_terms``' forces); state_mass: the state's masses [kg], for particle shifting."""
    fl = static.fluid_slice
    if static.shifting > 0.0:
        a_f, grad_c = momentum_rate(pairs, fl, v_visc, rho, p, mass, params, shift_volume=state_mass / rho)
        shift = shifting_displacement(grad_c, params, static)
    else:
        a_f, shift = momentum_rate(pairs, fl, v_visc, rho, p, mass, params), None
    return Forces(acc=jnp.zeros_like(v_visc).at[fl].set(a_f + params.body_force), rho=rho, p=p, v_visc=v_visc,
                  mass=mass, shift=shift)


def make_terms(static: Static):
    """The three pieces of a step, as pure functions of arrays:

    geometry(r, idx, params) -> (fluid-row pairs, wall-row pairs) (``fluid.Pairs``);
    continuity(geo, v, rho, mass, params) -> d rho / dt of the fluid particles;
    forces(geo, v, rho, mass, params) -> Forces (walls extrapolated first; with particle shifting
    the same pass gives its displacement).
    """
    kernel = get_kernel(static.kernel)
    # "wall" rows here are all solid particles: walls and colloid members alike
    fl, wl = static.fluid_slice, static.solid_slice
    has_walls = static.n > static.n_fluid

    def geometry(r, idx, params):
        rows = lambda s: Pairs(r[s], r, idx[s], tuple(static.box), static.cutoff, kernel, params.h, static.n)
        return rows(fl), (rows(wl) if has_walls else None)

    vol0 = static.dx**static.dim

    def wall_mass(rho, mass):
        # wall particles keep their lattice volume dx^d: m_w = rho_w dx^d
        return mass.at[wl].set(rho[wl] * vol0) if has_walls else mass

    def continuity(geo, v, rho, mass, params):
        return continuity_rate(geo[0], fl, v, rho, wall_mass(rho, mass), params, static)

    def forces(geo, v, rho, mass, params) -> Forces:
        geo_f, geo_w = geo
        p = tait_pressure(rho, params)
        v_visc, mass_in = v, mass
        if has_walls:
            wall = wall_extrapolation(geo_w, v[wl], v, rho, p, params, static)
            p = p.at[wl].set(wall.p)
            rho = rho.at[wl].set(wall.rho)
            v_visc = v.at[wl].set(wall.v_ghost)
            mass = wall_mass(rho, mass)
        return fluid_forces(static, geo_f, v_visc, rho, p, mass, mass_in, params)

    return geometry, continuity, forces


def make_step(static: Static):
    """step(state, nbrs, params, dt) -> (state, nbrs): one KDK step (pure, jit-able)."""
    geometry, continuity, forces = make_terms(static)
    nf = static.n_fluid

    def step(state: SimState, nbrs, params: Params, dt):
        P = state.particles
        box = jnp.asarray(static.box, P.r.dtype)
        is_fluid = (jnp.arange(P.r.shape[0]) < nf)[:, None]
        v_half = jnp.where(is_fluid, P.v + 0.5 * dt * P.acc, P.v)
        r_new = jnp.mod(P.r + dt * v_half, box)
        nbrs = neighbors.update(nbrs, r_new)
        geo = geometry(r_new, nbrs.idx, params)
        rho = P.rho.at[:nf].add(dt * continuity(geo, v_half, P.rho, P.mass, params))
        if static.conserve_volume:
            rho = rho.at[:nf].set(conserve_volume(P.rho[:nf], rho[:nf], P.mass[:nf]))
        f = forces(geo, v_half, rho, P.mass, params)
        v_new = jnp.where(is_fluid, v_half + 0.5 * dt * f.acc, P.v)
        if f.shift is not None:
            r_new = jnp.mod(r_new.at[:nf].add(f.shift), box)
        P = P._replace(r=r_new, v=v_new, rho=f.rho, acc=f.acc)
        return SimState(particles=P, t=state.t + dt, step=state.step + 1), nbrs

    return step


def make_prime(static: Static):
    """prime(state, nbrs, params) -> state with a_n and wall densities of the current state."""
    geometry, _, forces = make_terms(static)

    def prime(state: SimState, nbrs, params: Params):
        P = state.particles
        f = forces(geometry(P.r, nbrs.idx, params), P.v, P.rho, P.mass, params)
        return state._replace(particles=P._replace(acc=f.acc, rho=f.rho))

    return prime


def scan_steps(step, carry, n_steps: int, remat: bool | int = False):
    """``carry`` after ``n_steps`` of ``carry = step(carry)`` in ``lax.scan``, for reverse mode.

    ``remat`` says what the gradient stores: ``False`` every intermediate of every step (fastest,
    most memory); ``True`` one carry per step, each step recomputed in the backward pass; an int
    k > 1 one carry every k steps plus, while a segment of k steps is differentiated, one per step
    of it: about (n_steps / k + k) carries, for one more forward pass. The carry includes the
    neighbour list (N x width int32: 36 MB a step in the 40,768-particle roller scene), so for
    long rollouts of big scenes k ~ sqrt(n_steps) is what fits (benchmarks/bench_gradient.py).
    """
    def repeat(f, c, n):
        return jax.lax.scan(lambda c, _: (f(c), None), c, None, length=n)[0]

    if isinstance(remat, bool) or remat <= 1:
        return repeat(jax.checkpoint(step) if remat else step, carry, n_steps)
    k = int(remat)
    inner = jax.checkpoint(step)
    segment = jax.checkpoint(lambda c: repeat(inner, c, k))
    return repeat(inner, repeat(segment, carry, n_steps // k), n_steps % k)


def make_rollout(static: Static, n_steps: int, *, remat: bool | int = False):
    """rollout(state, nbrs, params, dt) -> (state, nbrs, overflow): n_steps in one lax.scan.

    Pure and differentiable (``jax.grad`` w.r.t. ``params``; ``jax.vmap`` over params).
    The state is primed (a_0 computed) first, which is idempotent. ``remat`` trades time for
    memory in reverse mode (``scan_steps``). The caller must check ``overflow``: with a too
    small neighbour capacity the result is wrong.
    """
    step = make_step(static)
    prime = make_prime(static)

    def rollout(state, nbrs, params, dt):
        state = prime(state, nbrs, params)
        state, nbrs = scan_steps(lambda c: step(*c, params, dt), (state, nbrs), n_steps, remat)
        return state, nbrs, nbrs.did_buffer_overflow

    return rollout


class ChunkStats(NamedTuple):
    first_bad: jnp.ndarray  # step index of the first unstable step, -1 if none
    bad_kind: jnp.ndarray  # 1: non-finite values, 2: density out of bounds
    n_rebuilds: jnp.ndarray  # neighbour-list rebuilds inside the chunk
    max_speed: jnp.ndarray
    max_density_error: jnp.ndarray  # max |rho/rho0 - 1| over fluid at the chunk end


class Simulator:
    """Host-side driver: chunks of steps in one jitted scan, overflow handled.

    >>> sim = Simulator(scene.static, scene.params, dt)
    >>> nbrs = sim.allocate(scene.state)
    >>> state, nbrs, info = sim.advance(scene.state, nbrs, 100)
    """

    def __init__(self, static: Static, params: Params, dt: float, *, settings=None,
                 max_reallocations: int = neighbors.MAX_REALLOCATIONS):
        self.static = static
        self.params = params
        self.dt = dt
        self.settings = settings or neighbors.default_settings(static)
        self.neighbor_fn = neighbors.make_neighbor_fn(static, self.settings)
        self.max_reallocations = max_reallocations
        self.extra_capacity = 0
        self.n_reallocations = 0
        step = make_step(static)
        prime = make_prime(static)
        lo, hi = static.density_bounds
        nf = static.n_fluid

        def chunk(state, nbrs, params, dt, n_steps):
            def body(carry, _):
                s, nb, first_bad, bad_kind, n_rebuilds = carry
                ref = nb.reference_position
                s, nb = step(s, nb, params, dt)
                rho = s.particles.rho[:nf] / params.rho0
                nonfinite = ~(jnp.all(jnp.isfinite(s.particles.r)) & jnp.all(jnp.isfinite(s.particles.v))
                              & jnp.all(jnp.isfinite(rho)))
                out = jnp.any((rho < lo) | (rho > hi))
                bad = nonfinite | out
                new_bad = (first_bad < 0) & bad
                first_bad = jnp.where(new_bad, s.step, first_bad)
                bad_kind = jnp.where(new_bad, jnp.where(nonfinite, 1, 2), bad_kind)
                n_rebuilds = n_rebuilds + jnp.any(nb.reference_position != ref).astype(jnp.int32)
                return (s, nb, first_bad, bad_kind, n_rebuilds), None

            init = (state, nbrs, jnp.int32(-1), jnp.int32(0), jnp.int32(0))
            (state, nbrs, first_bad, bad_kind, n_rebuilds), _ = jax.lax.scan(body, init, None, length=n_steps)
            v = state.particles.v[:nf]
            stats = ChunkStats(first_bad, bad_kind, n_rebuilds,
                               jnp.sqrt(jnp.max(jnp.sum(v * v, -1))),
                               jnp.max(jnp.abs(state.particles.rho[:nf] / params.rho0 - 1.0)))
            return state, nbrs, stats

        self._chunk = jax.jit(chunk, static_argnames=("n_steps",))
        self._prime = jax.jit(prime)

    def allocate(self, state: SimState):
        return neighbors.allocate(self.neighbor_fn, state.particles.r, self.extra_capacity)

    def prime(self, state: SimState, nbrs) -> SimState:
        """Compute a_n (and wall densities) for a state that has not been stepped yet."""
        return self._prime(state, nbrs, self.params)

    def advance(self, state: SimState, nbrs, n_steps: int):
        """Run ``n_steps``; returns (state, nbrs, info). Redoes the chunk on overflow."""
        fresh = int(state.step) == 0
        tries = 0
        while True:
            # priming uses the list too, so it is redone with every reallocated list
            start = self.prime(state, nbrs) if fresh else state
            new_state, new_nbrs, stats = self._chunk(start, nbrs, self.params, self.dt, n_steps)
            if not bool(new_nbrs.did_buffer_overflow):
                break
            tries += 1
            if tries > self.max_reallocations:
                raise UnstableRunError(
                    f"neighbour list still overflows after {tries - 1} reallocations in the chunk "
                    f"starting at step {int(state.step)}; particles are clumping (likely unstable run)",
                    int(state.step))
            self.extra_capacity = neighbors.grown_extra_capacity(nbrs.idx.shape[1], self.extra_capacity)
            self.n_reallocations += 1
            nbrs = self.allocate(state)
        first_bad = int(stats.first_bad)
        if first_bad >= 0:
            cause = ("non-finite positions/velocities/densities" if int(stats.bad_kind) == 1 else
                     f"fluid density outside {self.static.density_bounds} x rho0")
            raise UnstableRunError(
                f"run went unstable at step {first_bad} (t = {first_bad * self.dt:.4g} s): {cause}; "
                f"likely cause: dt too large for the CFL limit, sound speed c0 too low for the flow "
                f"speed, or particles penetrating a wall", first_bad)
        info = {"n_rebuilds": int(stats.n_rebuilds), "n_reallocations": self.n_reallocations,
                "max_speed": float(stats.max_speed), "max_density_error": float(stats.max_density_error),
                "capacity": int(new_nbrs.idx.shape[1])}
        return new_state, new_nbrs, info
