"""Rollouts of the reduced model: ``simulate`` and window averages of its trajectory."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsph.errors import ConfigError
from jaxsph.reduced import terms
from jaxsph.reduced.params import ReducedParams, ReducedStatic, RollerState, SpinnerState, Trajectory
from jaxsph.reduced.rollers import roller_step
from jaxsph.reduced.solve import IMPLICIT_FACTOR
from jaxsph.reduced.spinners import spinner_step


def step(state, params, static):
    """One step of the model selected by ``static.kind``."""
    if static.kind == "rollers":
        return roller_step(state, params, static)
    return spinner_step(state, params, static)


def _moment_dirs(state):
    if isinstance(state, RollerState):
        return state.u
    return jnp.stack([jnp.cos(state.phi), jnp.sin(state.phi)], axis=-1)


def simulate(state0, params: ReducedParams, static: ReducedStatic):
    """Run ``static.n_steps`` steps from ``state0``; returns (final_state, Trajectory).

    Pure in (state0, params): jit with ``static`` static (``simulate_jit``), differentiate
    with respect to any leaf of ``params``, vmap over params and/or states. One frame every
    ``static.record_every`` steps. ``static.checkpoint`` rematerialises each record interval
    in reverse mode; ``checkpoint_steps`` also each step, keeping the implicit step's Cholesky
    factor. The clock after step k is t0 + k dt (t0 = state0.t): on the step grid, so
    once-per-period frames stay at the field's zero crossing over long float32 runs.
    """
    every = static.every
    if static.kind == "spinners" and params.terms:
        raise ConfigError("terms: heading alignment and heading noise are rollers terms (spinners have no "
                          "rolling direction)")
    if terms.find(params.terms, terms.HeadingAlignment) is not None and state0.vbar is None:
        state0 = state0._replace(vbar=jnp.zeros_like(state0.r))
    one_step = lambda s: step(s, params, static)
    if static.checkpoint and static.checkpoint_steps:
        one_step = jax.checkpoint(one_step, policy=jax.checkpoint_policies.save_only_these_names(IMPLICIT_FACTOR))

    dt = static.step_size(params.f)
    t0 = state0.t

    def interval(state, i):
        start = state

        def advance(s, j):
            k = (i * every + j + 1).astype(t0.dtype)
            return one_step(s)._replace(t=t0 + k * dt), None

        state, _ = jax.lax.scan(advance, state, jnp.arange(every))
        duration = state.t - start.t
        v = (state.r - start.r) / duration
        spin = (state.phi - start.phi) / duration if isinstance(state, SpinnerState) else None  # phi is unwrapped
        frame = Trajectory(t=state.t, r=state.r, v=v, u=_moment_dirs(state), omega=state.omega, spin=spin)
        return state, frame

    if static.checkpoint:
        interval = jax.checkpoint(interval)
    return jax.lax.scan(interval, state0, jnp.arange(static.n_records))


def window_average(traj: Trajectory, n_last: int):
    """Mean positions and velocities over the last ``n_last`` frames: (r (..., N, 2) [m], v (..., N, 2) [m/s]).

    Each frame's v is its interval's mean velocity, so v is the mean velocity over the last
    n_last * record_every steps. Leading batch axes (vmapped trajectories) are kept.
    """
    if n_last < 1 or n_last > traj.t.shape[-1]:
        raise ConfigError(f"n_last: must be in 1..{traj.t.shape[-1]} recorded frames, got {n_last}")
    return jnp.mean(traj.r[..., -n_last:, :, :], axis=-3), jnp.mean(traj.v[..., -n_last:, :, :], axis=-3)


def simulate_window_average(state0, params, static, n_last: int):
    """``simulate`` then ``window_average``: (r_mean (N, 2) [m], v_mean (N, 2) [m/s])."""
    _, traj = simulate(state0, params, static)
    return window_average(traj, n_last)


simulate_jit = jax.jit(simulate, static_argnums=2)
