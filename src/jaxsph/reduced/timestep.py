"""Step-size helpers: the drag decay factor and the rotational sub-step bound."""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp
import numpy as np

ROTATION_STEP_TARGET = 0.25  # max (fastest rotational rate) x (sub-step h), see required_n_sub


def decay(params, h, overdamped):
    """E = exp(-alpha_r h / I) of the exponential-Euler drag update over h [s]; 0 if overdamped."""
    if overdamped:
        return jnp.zeros_like(params.alpha_r)
    return jnp.exp(-params.alpha_r * h / params.inertia)


def rotation_rate(moment, b0, inertia, alpha_r, radius, overdamped=False):
    """Fastest rotational rate [1/s] the explicit magnetic torque must resolve (floats or arrays).

    The field peaks at b0 plus that of one neighbour at contact, head to tail,
    B_c = mu0/(4 pi) 2 m/(2a)^3. With inertia the moment is a pendulum of frequency
    sqrt(m B/I); overdamped it relaxes at k = m B/alpha_r.
    """
    b = b0 + 2.0e-7 * moment / (2.0 * radius) ** 3
    if overdamped:
        return moment * b / alpha_r
    return np.sqrt(moment * b / inertia)


def required_n_sub(params, static, f, b0, target=ROTATION_STEP_TARGET):
    """Smallest n_sub with rotation_rate * h <= target at field (f [Hz], b0 [T]) (python int).

    h = dt/n_sub, dt = static.dt or 1/(f steps_per_period). Under-resolved sub-steps
    (rate * h ~ 0.9) made lone rollers lock into spurious persistent rolling; 0.25 keeps a
    factor ~2 margin (tests/reduced/test_reduced.py::test_substep_bound_removes_spurious_rolling).
    """
    rate = rotation_rate(float(params.moment), float(b0), float(params.inertia), float(params.alpha_r),
                         float(params.radius), static.overdamped)
    dt = static.dt if static.dt is not None else 1.0 / (float(f) * static.steps_per_period)
    return max(1, int(math.ceil(rate * dt / target)))


def resolve_n_sub(params, static, fields=None):
    """``static`` with n_sub raised to ``required_n_sub`` where the configured value is below it,
    at every (f [Hz], b0 [T]) of ``fields`` (default: the params' own f and b0).

    The commands (``jaxsph sweep``, ``calibrate``, ``reproduce``) treat a configured n_sub as a
    minimum. Below the bound the explicit sub-step is not only inaccurate but unstable: with 2
    sub-steps where 36 are needed (rate x h = 4.5; 12 rollers at 40 Hz, 50 Oe, 10 steps a period)
    the derivative of the positions with respect to alpha_s grew ~10x a step, to 4e4 m in one field
    period, and the rollers' mean speed after that period was 0.063 m/s (4 omega a) against
    0.0034 m/s with a resolved sub-step. The scene builders keep an explicit n_sub as given, for
    callers that study the sub-step itself.
    """
    fields = [(params.f, params.b0)] if fields is None else fields
    need = max(required_n_sub(params, static, f, b0) for f, b0 in fields)
    return dataclasses.replace(static, n_sub=need) if need > static.n_sub else static
