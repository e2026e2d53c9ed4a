"""Reduced (drag-equivalent) model of magnetic rollers and spinners, SI units.

Hydrodynamics is replaced by drag coefficients and, for rollers, a slipping factor; the
magnetic, steric and confinement forces are those of :mod:`jaxsph.colloids.magnetics`.
Equations, integrator and terms: docs/model_reduced.md.

    state0, params, static = rollers_scene(n=220, f=40.0, h0_oe=50.0, seed=0)
    final, traj = simulate(state0, params, static)        # pure, jit-able, differentiable
    r_mean, v_mean = window_average(traj, n_last=10)       # (N, 2) [m], (N, 2) [m/s]

Modules: ``params`` (states, ReducedParams, ReducedStatic, Trajectory, make_params),
``pairs`` (the per-step pair pass: forces, dipole-field matrices, pair stiffness),
``solve`` (the implicit translation solve), ``rollers`` and ``spinners`` (one step each),
``terms`` (heading alignment and heading noise, term objects in ``ReducedParams.terms``),
``timestep`` (sub-step bound), ``rollout`` (simulate, window averages), ``scenes``
(rollers_scene, spinners_scene), ``seq_linalg`` (unbatched Cholesky for multi-device CPU runs).
"""

from jaxsph.reduced.pairs import (PairPass, apply_field, pair_pass, roller_inplane_forces, roller_positions3,
                                  spinner_forces)
from jaxsph.reduced.params import (KINDS, ReducedParams, ReducedStatic, RollerState, SpinnerState,
                                   Trajectory, make_params)
from jaxsph.reduced.rollers import roller_step
from jaxsph.reduced.rollout import simulate, simulate_jit, simulate_window_average, step, window_average
from jaxsph.reduced.scenes import (RHO_NICKEL, RHO_WATER, WATER_VISCOSITY, random_disc_positions, rollers_scene,
                                   spinners_scene)
from jaxsph.reduced.solve import IMPLICIT_FACTOR, implicit_solve, spd_solver
from jaxsph.reduced.spinners import LUBRICATION_CUTOFF, LUBRICATION_GAP_FLOOR, spinner_lubrication, spinner_step
from jaxsph.reduced.terms import (HEADING_RANGE, HeadingAlignment, HeadingNoise, heading_alignment, heading_noise,
                                  roller_heading_rate, turn_about_z)
from jaxsph.reduced.timestep import ROTATION_STEP_TARGET, required_n_sub, resolve_n_sub, rotation_rate

__all__ = [
    "KINDS", "RollerState", "SpinnerState", "ReducedParams", "ReducedStatic", "Trajectory",
    "make_params", "PairPass", "pair_pass", "apply_field", "roller_positions3", "roller_inplane_forces",
    "spinner_forces", "IMPLICIT_FACTOR", "implicit_solve", "spd_solver", "roller_step", "spinner_step",
    "spinner_lubrication", "LUBRICATION_GAP_FLOOR", "LUBRICATION_CUTOFF", "HEADING_RANGE", "HeadingAlignment", "HeadingNoise",
    "heading_alignment", "heading_noise", "roller_heading_rate",
    "turn_about_z", "ROTATION_STEP_TARGET", "rotation_rate", "required_n_sub", "resolve_n_sub", "step", "simulate", "simulate_jit",
    "window_average", "simulate_window_average", "WATER_VISCOSITY", "RHO_NICKEL", "RHO_WATER",
    "random_disc_positions", "rollers_scene", "spinners_scene",
]
