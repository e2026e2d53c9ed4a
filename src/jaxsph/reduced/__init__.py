"""Reduced (drag-equivalent) model of magnetic rollers and spinners (DESIGN.md Sec. 2).

Hydrodynamics is replaced by drag coefficients and, for rollers, a slipping factor; the
magnetic, steric and confinement forces are those of :mod:`jaxsph.colloids.magnetics`. SI units.

Public API (what calibration and sweeps call)
=============================================

    state0, params, static = rollers_scene(n=220, f=40.0, h0_oe=50.0, seed=0)
    final, traj = simulate(state0, params, static)        # pure, jit-able, differentiable
    r_mean, v_mean = window_average(traj, n_last=10)       # (N, 2) [m], (N, 2) [m/s]
    r_mean, v_mean = simulate_window_average(state0, params, static, n_last=10)

* ``state0`` -- :class:`RollerState` or :class:`SpinnerState` (array leaves, a pytree).
* ``params`` -- :class:`ReducedParams`: every physical parameter is a scalar array leaf
  (alpha_s, alpha_t, alpha_r, f, b0, moment, radius, mass, inertia, kappa, noise), so
  ``jax.grad(loss)(params)`` and ``jax.vmap(simulate, in_axes=(None, 0, None))`` work.
  Build with :func:`make_params` (SI) or the scene builders (lab units in, SI out).
* ``static`` -- :class:`ReducedStatic`, frozen/hashable: kind ("rollers"/"spinners"),
  n, time step (``dt`` [s] or ``steps_per_period``), n_steps, record_every,
  rotational sub-steps, overdamped flag, checkpointing. Pass it as a static argument:
  ``jax.jit(simulate, static_argnums=2)``.
* ``traj`` -- :class:`Trajectory` recorded every ``record_every`` steps: t (K,), r (K, N, 2),
  v (K, N, 2) = displacement over the last record interval / its duration (so the fast
  back-and-forth within a field period averages out), u (K, N, 3 or 2) moment directions,
  omega (K, N, 3) or (K, N) instantaneous angular velocities, spin (K, N) (spinners; None
  for rollers) = rotation over the last record interval / its duration (analyse this one:
  instantaneous samples alias the rocking). K = n_steps // record_every.

Equations
=========
Rollers (3D moment u_i, angular velocity Omega_i, centre at height a above the wall,
in-plane position r_i, vertical field B_ext(t) = b0 sin(2 pi f t) z):

    I dOmega_i/dt = m u_i x (B_ext(t) + sum_j B_dip,j(r_i)) - alpha_r Omega_i
    du_i/dt       = Omega_i x u_i                     (+ rotational noise on u, D_r = noise)
    dr_i/dt       = alpha_s a (Omega_i x z)_par + F_i,par / alpha_t
    F_i           = dipole + steric + confinement (-2 kappa r_i) forces

Optional wall hydrodynamics (``static.hydrodynamics``, strength c_h = ``params.hydro``; off by
default): each roller is a point rotlet of torque 8 pi mu a^3 Omega_j at height a above the
no-slip wall (Blake's image system; ``roller_wall_flow`` gives the flow u_i and vorticity w_i at
the other centres in closed form). Its far field is parallel to the wall and decays as 1/rho^3,
u = 6 a^4 rhat (rhat . (Omega_j x z))/rho^3 (along the rolling direction ahead of and behind the
roller, zero abeam; the viscosity cancels). Roller i is advected and turned with the fluid (Faxen):

    dr_i/dt      += c_h u_i                 (Omega_j averaged over the step, inside the implicit solve)
    du_i/dt       = (Omega_i + c_h w_i/2) x u_i   (w_i from the Omega_j at the start of the step)

so Omega_i is the rotation relative to the local fluid (it sets the drag and the rolling). The
spin about the wall normal and the stokeslet of the wall friction force (same far field as the
rotlet, ~0.45 of it for alpha_s = 0.3) are not separate terms: c_h absorbs them. Cost (one
O(N^2) pass per step, none per sub-step; 2 shared cores, n_sub = 10, 3 interleaved repeats):
N = 220 97-107 steps/s with the term against 123-136 without (-20 %), N = 64 820-845 against
950-1070 (-17 %).

Spinners (2D, moment angle phi_i, in-plane field B_ext(t) = b0 sin(2 pi f t) x, paper
eqs. 4-5 with the drag terms of Kokot et al.):

    M d^2 r_i/dt^2   = F_i - alpha_t (dr_i/dt - V(r_i, t))
    I d^2 phi_i/dt^2 = T_i - alpha_r dphi_i/dt,        T_i = (m_i x B)_z

Known limits (measured, see the report of issue 4)
--------------------------------------------------
* A lone roller is a damped parametric pendulum, I theta'' = -m B0 sin(wt) sin(theta) -
  alpha_r theta', governed by Lambda = m B0/(I w^2) = (w0/w)^2 and w tau = I w/alpha_r.
  Overdamped (tau -> 0) theta = 0, pi are invariant, so the moment can never turn over,
  however large the rocking scale m B0/(alpha_r w) (15-440 over f = 10-60 Hz, H0 = 10-75 Oe,
  always >> pi: that criterion does not select rolling). With inertia, rolling locked at
  one turn per period from every start needs Lambda <~ 4 and w tau ~ 0.75-3 (measured map,
  12 starts, 80 periods: locked at (Lambda, w tau) = (1, 3), (2, 1.5-3), (4, 0.75-1), plus
  narrow resonance tongues, e.g. Lambda = 16 at w tau >= 1.5, 32-64 at w tau = 0.35-0.5).
  Table II particles in water (I = 1.16e-17 kg m^2, alpha_r = 5.43e-15 N m s, tau = 2.1 ms,
  w0 = sqrt(m B0/I) = 2.9e3 1/s at 50 Oe) sit at Lambda = 12-3300, w tau = 0.13-0.81 on the
  sweep grid; at the paper's 40 Hz, 50 Oe Lambda = 136, w tau = 0.54 and the roller rocks
  (tests/test_reduced.py::test_lone_roller_rolls_only_when_inertia_matters). Persistent
  rolling over the grid appears only in the tongues -- (20 Hz, 25 Oe), (30, 25), (40, 10) --
  with no frequency order, and robust rolling at 50 Oe would need f >~ 300 Hz. Rotational
  noise (D_r = 0.5-50 rad^2/s) does not help: it randomises the flip direction each half
  period (per-period speed ~0.6 alpha_s a w everywhere, no persistence). Putting the paper
  point at Lambda ~ 2, w tau ~ 1.5 would take I ~ 70x and alpha_r ~ 24x the values above,
  for which we have no physical basis (rotation-translation coupling through the slip
  adds ~alpha_s^2 m a^2 ~ 0.2 I; near-wall and Stokes-layer drag raise alpha_r and *lower*
  w tau). The 64-roller 4x4 sweep (100 periods, last 30) shows no gas -> flock -> vortex
  order: |phi_R| = 0.36, 0.24, 0.68, 0.54 at 10 Hz (H0 = 10, 25, 50, 75 Oe; at 50-75 Oe the
  dipole coupling makes the rollers roll at ~0.8 mm/s where a lone one rocks), 0.11 and
  0.13 at 40 and 60 Hz, 50 Oe. Doubling the steps per period (80) changes the mean speed by
  <~ 16 % where the rollers move (> 0.4 mm/s), except at (20 Hz, 25 Oe) and (40 Hz, 25 Oe)
  (factor 2-2.5; chaotic, one seed), and |phi_R| by up to ~0.2 (0.95 at 10 Hz, 10 Oe,
  where nothing moves: speed 1e-4 mm/s, phi_R of a drift is meaningless).
  tests/test_sweep.py::test_rollers_phase_order_4x4 is a strict xfail recording this.
  Effective parameters (``calibrate/sweep_rollers_phases.toml``: I x 55, alpha_r x 20, i.e.
  Lambda = 2.5, w tau = 1.5 at 40 Hz / 50 Oe) give a gas at 10-25 Hz and intermittent
  flocking near 40 Hz (phi_R swinging between -0.42 and +0.62 over 600 periods), but no vortex
  up to 60 Hz (max time-mean |phi_R| 0.28-0.39 for N = 64-128, several kappa and noise values;
  tests/test_sweep.py::test_rollers_phase_order_effective_4x4, strict xfail). Why: a roller's
  heading turns only through dipole torques between moments; these bind colliding rollers into
  polar doublets (the flocking) but nothing steers a heading tangentially in the trap, where a
  lone roller rolls out to R* = alpha_t alpha_s a w / (2 kappa) and stalls. A vortex would need
  (i) steering of the heading towards the velocity (wall friction or a hydrodynamic torque) and
  (ii) an interaction that picks a common sense of rotation (e.g. entrainment by the
  neighbours' flow); (i) alone was prototyped and is not enough (|phi_R| <= 0.46).
* The wall-rotlet hydrodynamic coupling (above) supplies both in principle -- in a ring of
  rollers circulating in either sense the w_z of the neighbours turns each heading inwards, as
  circulation needs, at ~10 c_h (a/d)^3 of the required rate v/R (far-field estimate, two
  nearest neighbours at spacing d, alpha_s = 0.3) -- but it does not
  make a lasting vortex. Measured (N = 64, effective I x 55, alpha_r x 20, 50 Oe, 120-250 periods):
  with the lens trap (kappa = 6.7e-7 N/m) c_h = 1 gives |phi_R| = 0.14, 0.09, 0.13, 0.10 at 10,
  25, 40, 60 Hz (calibrate/sweep_rollers_phases.toml + hydro = 1; c_h = 0: 0.09, 0.09, 0.33,
  0.11), and
  c_h = 2-5 lets flocks escape to 8-15 mm; with an effective trap (kappa x 10-30, rollers held at
  ~1 mm) c_h = 2-3 raises the time-mean |phi_R| at 40-45 Hz from ~0.2 to 0.4-0.55: vortices form
  but reverse their sense every few tens of periods (20-period means swing between -0.7 and
  +0.7), for N = 64, 128 and 220 and seeds 0-2. Rotational noise (isotropic, D_r = 0.3-30
  rad^2/s) lowers the order. At 60 Hz the effective-parameter rollers lose persistence (zig-zag
  tracks, |phi_R| ~0.1-0.2 with any c_h). The 4x4 sweep on calibrate/sweep_rollers_hydro.toml
  (c_h = 2, kappa = 2e-5 N/m): |phi_R|(50 Oe) = 0.69, 0.51, 0.61, 0.18 at 10, 25, 40, 60 Hz
  (speed 0.24, 0.30, 2.8, 5.5 mm/s), against 0.95, 0.25, 0.18, 0.09 with c_h = 0 -- the strong
  trap alone turns the slow 10 Hz cluster as a whole (tests/test_sweep.py::
  test_rollers_phase_order_hydro_4x4, strict xfail). Each part alone (advection only, w_z only,
  w_xy only, rotation without advection; c_h = 2, 40-45 Hz) gives |phi_R| 0.19-0.37: all
  contribute, none orders. Why (40 Hz, 50 Oe, N = 64, periods 50-200, per-period velocities of
  rollers faster than 0.3 mm/s): in the effective trap the rollers move mostly tangentially
  (|v_t|/|v| = 0.74 with c_h = 2, 0.63 without) but reverse their rolling direction (turn >
  120 deg between periods) in 9.6 % of periods (21 % without; median turn 30 vs 58 deg per
  period) -- collisions and the trap force knock the inertial rolling (Lambda = 2.5) over, and
  each reversal seeds an opposite flock; in the lens trap they roll persistently (1.5 % reversals,
  5 deg per period) but outwards (v_r/|v| = +0.48) and stall at the rim; a denser rim (N = 220,
  kappa x 1-3, c_h = 1-2, 150 periods) does not change that (|phi_R| = 0.10-0.22). Kaiser et al. (2017) report that hydrodynamic interactions do not
  change their phases qualitatively and name collisional velocity alignment and heading noise
  from particle imperfections as the ingredients; this model's collisions (central steric +
  dipole forces, no contact friction) have no velocity alignment. The optional contact friction
  (``static.contact_friction``, roller_contact_friction) adds sliding friction between touching
  rollers; measured there: it brakes co-rolling neighbours and arrests the clusters (|phi_R| up
  to ~1 at 60 Hz at 0.02-1 mm/s) rather than giving the gas -> flock -> vortex order.
* The phase order with heading alignment (``static.heading_alignment``, roller_heading_rate:
  each roller turns toward its neighbours' period-mean rolling and toward the lens force; the
  two missing ingredients (i) and (ii) above, as phenomenological terms). At the stated setting
  ``calibrate/sweep_rollers_heading.toml`` (I x 35, alpha_r x 13.3, heading noise 0.5 rad^2/s,
  align = selfalign = 1, lens trap; chosen by a short scan of 12 candidates over I, alpha_r and
  the two strengths at 10-60 Hz and 50 Oe, calibrate/heading_align_search_log.jsonl: a
  calibration, not a prediction) the 4x4 sweep (N = 64, 150 periods, last 50) at
  50 Oe gives |phi_R| = 0.08-0.10 at 10 Hz (gas: no neighbours closer than 4 a, 0.47 mm/s),
  ~0.05 at 25 Hz, 0.13-0.25 at 40 Hz with co-moving neighbours (flock_order 0.62-0.66: local
  flocks) and 0.84-0.99 at 60 Hz (vortex), seeds 0-3 (tests/test_sweep.py::
  test_rollers_phase_order_heading_4x4). Where this comes from: the lone roller's rolling
  direction persists over a period at 40-60 Hz only (period-to-period cos of the heading change
  ~0 at 10-25 Hz), and the alignment grows with the neighbours' speed. Caveats: the global
  polar order stays 0.1-0.2 at 40 Hz (the flocks point different ways); at 30 Oe slow clusters
  give |phi_R| up to 0.9 at 10 Hz; the vortex's sense is set by the seed; without the
  self-alignment there is no vortex, with self-alignment to the whole (dipole + steric) force
  instead of the trap force alone no order at all. The stroboscopic cos(theta) of a lone roller
  at this setting (50 Oe, 64 starts, ``benchmarks/roller_strobe_map.py``; fig11 samples it at the
  field's zero crossing): one band at -1 at 10 Hz (Lambda = 62: the moment flips with the
  field), one at -0.80 at 25 Hz (it rocks in place), chaotic at 20 and 30-35 Hz (no start
  phase-locked), two coexisting states at 40 Hz (swings of 1 and of 0.38 turn, forth and back in
  alternate periods: -1.00 / -0.35) and at 50 Hz (rolling at two lags: -0.70 / -0.50), and one
  rolling band at 60 Hz (-0.50). Rolling senses are mirror images with the same cos(theta), so
  bands are states, not senses (tests/test_reduced.py::
  test_lone_roller_stroboscopic_bands_match_the_pendulum checks 30, 40 and 60 Hz against an RK4
  of the pendulum). In the 220-roller ensemble (400 periods, seed 0) the rollers' dipole
  coupling smears the 40 Hz pair of states into one band with a tail, 0 % locked, |phi_R| 0.11
  (fig11). Kept only within 2.5 a it leaves two bands (2 % locked, |phi_R| 0.15); removed, the
  rollers lock 100 % into the two states (two sharp bands, half each). Those states are swings
  forth and back (persistence -1.00) that carry a roller nowhere, so there is no flock (|phi_R|
  0.06); with the coupling the rollers roll on for a few periods (persistence +0.26) and flock:
  here the flock needs the coupling that breaks the lock (``benchmarks/roller_flock_bands.py``).
* The dynamics are chaotic: d loss/d params through a window of P periods grows roughly
  10x per period at 10 Oe (8 rollers), and overflows float32 within ~10 periods for 220
  rollers. Calibrate on many short windows (a few periods each), not one long one.

Integrator and why (stiffness)
==============================
Two fast scales: the inertial time I/alpha_r (~2 ms for a 60 um nickel sphere in water)
and the magnetic alignment rate k = m B / alpha_r (~2e4 1/s at 50 Oe), against a field
period of 17-200 ms. **Inertia is kept by default**, because it is what makes a roller roll:
in the overdamped limit (I -> 0) a single moment in a uniaxial AC field obeys
d ln tan(theta/2)/dt = -k sin(wt) exactly, so theta is periodic, the moment swings back and
forth on the same side and the roller has no net motion (``tests/test_reduced.py`` checks
this). Persistent rolling is the inertia-assisted symmetry breaking of Kaiser et al. (2017):
the moment overshoots the field axis and keeps turning the same way.

The scheme per step of length dt (field at sub-step mid-points):
* drag: exponential Euler, Omega <- E Omega + (1 - E) T/alpha_r, E = exp(-alpha_r h/I), which
  is exact for a torque constant over the sub-step and stable for any h/tau; in the
  overdamped mode (``static.overdamped``) E = 0.
* rotation: u is turned by the rotation vector Omega h with Rodrigues' formula (stays unit).
* the magnetic torque is explicit, so the sub-step h must resolve 1/k: the rotational
  dynamics are sub-cycled ``n_sub`` times per step, positions frozen over the step and the
  dipole field of the other moments recomputed at every sub-step (the field is linear in
  the moment directions: its (2N x 2N) in-plane and (N x N) vertical matrices are built once
  per step, so a sub-step costs two matrix-vector products; the forces, the stiffness and
  the solve run once per step). ``static.frozen_dipole_field``
  restores the old multiple time stepping (field frozen over the step), which is wrong
  when a moment turns by ~1 rad or more within a step: sqrt(m B/I) dt = 1.8 at 40 Hz,
  50 Oe and 40 steps/period, ~10 at 10 Hz, 75 Oe; in the 64-roller sweep it changed
  |phi_R| and the mean speed at 10-20 Hz by factors of several between 40 and 160 steps
  per period (tests/test_reduced.py::test_dipole_field_follows_the_moments_within_a_step). With inertia the limiting rate is the pendulum
  frequency sqrt(m B/I) (~3e3 1/s at 50 Oe), overdamped it is k: ``required_n_sub`` gives
  the n_sub with rate * h <= 0.25 (the sweep applies it to every grid point).
* translation: rolling displacement D = alpha_s a (integral of Omega dt) x z accumulated over
  the sub-steps (exact for the sub-stepped Omega), and the force, in one linearly implicit
  step for dr/dt = D/dt + F(r)/alpha_t:
      (alpha_t + dt (L + 2 kappa)) dr = alpha_t D + dt F(r),
  F at the start of the step, L the (2N x 2N) pair-stiffness Laplacian of ``_pair_blocks``
  (per pair a radial steric + dipole stiffness bound and a tangential dipole one). The pair
  forces are stiff (F/alpha_t ~ 0.7 m/s at contact for Table II particles in water, a
  steric relaxation rate ~2e5 1/s, so dt K/alpha_t ~ 300 at contact for dt = 1/(40 x 40 Hz)).
  The implicit step keeps contacts stable at the field-sampling dt, leaves force balance
  unchanged (a roller driven into a neighbour stops where alpha_t D/dt + F = 0, at contact)
  and, because L acts on relative displacements only, leaves the motion of a pair or chain
  as a whole (a roller pushing its neighbour, a chain rolling) undamped; it slows only the
  relative modes faster than 1/dt. History (tests/test_reduced.py): the rolling displacement
  used to be added outside the implicit solve, and the stiffness was a per-particle
  (Jacobi) bound; a roller moved more than ~a/25 per step then rolled through its
  neighbour (overlaps down to 0.35 a, |Omega| ~ 1e6 1/s and NaN in a 64-roller sweep), and a
  Jacobi K would also slow a pushing pair by alpha_t/(alpha_t + dt K) (8x in the test).
  It is solved directly (dense Cholesky, fixed cost per step; a matrix-free CG needed
  9-223 iterations, which under vmap runs every member to the slowest one). On a CPU
  backend with several devices the batched LAPACK calls hung; there the factorisation runs
  unbatched, one LAPACK call per member on each device's shard (``seq_linalg``, chosen by
  ``_spd_solve_mode``; the CG stays available through ``JAXSPH_SPD_SOLVE=cg``). Spinners use the same
  Laplacian, in a linearly implicit trapezoidal step for their velocity,
  (M/dt + alpha_t/2 + dt/4 (L + 2 kappa)) dv = F + alpha_t (V - v_old) - dt/2 (L + 2 kappa) v_old
  (``spinner_step``: their contacts are underdamped, and the implicit Euler step used before
  made collisions numerically inelastic, so the translational speed depended on dt; the
  exponential Euler with a per-particle drag alpha_t + dt K before that let neighbours overlap
  to 0.67 of contact at 150 Hz, 25 Oe and go NaN).
"""

from __future__ import annotations

import dataclasses
import math
import os

from typing import Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp
import jax.scipy.linalg  # noqa: F401  (cho_factor, cho_solve)
import jax.scipy.sparse.linalg  # noqa: F401  (cg, the multi-device CPU fallback)
import numpy as np
from jax.ad_checkpoint import checkpoint_name

from jaxsph.colloids import magnetics as mag
from jaxsph import units
from jaxsph.errors import ConfigError

KINDS = ("rollers", "spinners")
FRICTION_MODES = ("full", "alignment")  # ReducedStatic.friction_mode
NOISE_MODES = ("isotropic", "heading")  # ReducedStatic.noise_mode


# ============================================================================ pytrees
class RollerState(NamedTuple):
    """Rollers: r (N, 2) [m], u (N, 3) unit moments, omega (N, 3) [rad/s], t () [s], key (2,).

    vbar (N, 2) [m/s]: the rolling velocity averaged over about the last field period (an
    exponential average, see ``roller_heading_rate``); carried only with
    ``ReducedStatic.heading_alignment`` (None otherwise; ``simulate`` starts it at zero).
    """

    r: jax.Array
    u: jax.Array
    omega: jax.Array
    t: jax.Array
    key: jax.Array
    vbar: Optional[jax.Array] = None


class SpinnerState(NamedTuple):
    """Spinners: r, v (N, 2) [m, m/s], phi, omega (N,) [rad, rad/s], t () [s], key (2,)."""

    r: jax.Array
    v: jax.Array
    phi: jax.Array
    omega: jax.Array
    t: jax.Array
    key: jax.Array


class ReducedParams(NamedTuple):
    """Differentiable parameters, all scalar array leaves (SI).

    alpha_s  slipping factor of a roller [-] (rolling speed = alpha_s a |Omega|)
    alpha_t  translational drag coefficient [N s/m]      (Stokes: 6 pi mu a)
    alpha_r  rotational drag coefficient [N m s]         (Stokes: 8 pi mu a^3)
    f        field frequency [Hz]
    b0       field amplitude as flux density [T]         (units.oe_to_tesla(H0))
    moment   magnetic moment |m| [A m^2]                 (units.emu_to_Am2)
    radius   particle radius a [m]
    mass     particle mass [kg]   (spinner translational inertia)
    inertia  moment of inertia [kg m^2] (2/5 mass a^2)
    kappa    harmonic confinement U = kappa |r|^2 [N/m]
    noise    rotational diffusion coefficient of the moment direction D_r [rad^2/s]
    hydro    strength of the rollers' wall-rotlet hydrodynamic coupling [-] (0 = none;
             1 = point rotlet of torque 8 pi mu a^3 Omega at height a above a no-slip wall,
             see roller_wall_flow); used only with ReducedStatic.hydrodynamics
    friction tangential contact friction between touching rollers, gamma_c / alpha_t [-]
             (0 = none; see roller_contact_friction); used only with
             ReducedStatic.contact_friction
    lubrication  viscosity of the squeeze film between approaching spinners [Pa s] (0 = none;
             spinners_scene sets the fluid viscosity; see spinner_lubrication); spinners only
    align    rollers: strength of the heading alignment with the neighbours' rolling [-]
             (0 = none; see roller_heading_rate); used only with ReducedStatic.heading_alignment
    selfalign  rollers: strength of the turn of the rolling direction toward the confinement
             force [-] (0 = none; see roller_heading_rate); used only with
             ReducedStatic.heading_alignment
    """

    alpha_s: jax.Array
    alpha_t: jax.Array
    alpha_r: jax.Array
    f: jax.Array
    b0: jax.Array
    moment: jax.Array
    radius: jax.Array
    mass: jax.Array
    inertia: jax.Array
    kappa: jax.Array
    noise: jax.Array
    hydro: jax.Array
    friction: jax.Array
    lubrication: jax.Array
    align: jax.Array
    selfalign: jax.Array


@dataclasses.dataclass(frozen=True)
class ReducedStatic:
    """Hashable run settings (a change recompiles).

    kind: "rollers" or "spinners"; n: number of particles.
    dt: step [s], or steps_per_period: dt = 1/(f * steps_per_period) (then dt follows the
      traced frequency, so a sweep over f simulates the same number of periods). Give one.
    n_steps: total steps; record_every: steps between recorded frames (divides n_steps).
    n_sub: rotational sub-steps per step (see module docstring).
    overdamped: drop rotational (and spinner translational) inertia.
    checkpoint: wrap each record interval in ``jax.checkpoint`` (reverse-mode memory ~
      one interval of steps instead of all of them).
    checkpoint_steps: with ``checkpoint``, also wrap each step (nested remat): inside an
      interval reverse mode then keeps only the step states and the implicit step's Cholesky
      factor, not every step's (N, N) pair planes and field matrices (several MB per step at
      N = 220), at the cost of one more forward pass less the factorisation. Measured (N = 220,
      25-step intervals, 2 shared cores, load ~3): gradient 10.0 ms a step against 14.1 ms with the interval
      checkpoint alone (storing and re-reading those residuals costs more than recomputing
      them) and 12.5 ms with the factor recomputed too; the forward step is 2.5 ms.
    dipole_cutoff: optional pair cutoff [m] for dipole sums (None = all pairs).
    flow: optional V(r, t) -> (N, 2) fluid velocity for spinners (hashable callable).
    frozen_dipole_field: True freezes the other particles' dipole field over
      a step (one O(N^2) field pass per step, the old scheme), False (default)
      recomputes it at every rotational sub-step.
    rotational_noise: draw the rotational noise of strength params.noise (default True).
      False skips the random numbers (params.noise is then ignored): the same result as
      noise = 0 at a fraction of the cost (drawing the noise took ~40 % of a vmapped
      64-roller step). The scene builders set it to ``noise > 0``.
    noise_mode: rollers only (spinners take "isotropic"; anything else is a ConfigError); how
      the rotational noise of strength params.noise turns the moment: "isotropic" (default,
      a random rotation vector about all three axes, which also kicks the moment over or back
      at the field reversals) or "heading" (a random rotation
      about the wall normal z only: the azimuth of the rocking plane, i.e. the rolling
      direction, diffuses with D_r = params.noise while the rocking itself is untouched; the
      "random particle reorientations due to shape imperfections" of Kaiser et al. 2017). Like
      the isotropic kick it turns the moment, not the angular velocity: the rocking re-aligns
      with the turned moment within the inertial time I/alpha_r.
    hydrodynamics: rollers only; True adds the wall-rotlet coupling of strength
      params.hydro (advection by the neighbours' flow and rotation by half its vorticity,
      see roller_wall_flow); False (default) skips it at no cost (params.hydro ignored).
    contact_friction: rollers only; True adds the tangential contact friction of strength
      params.friction (roller_contact_friction); False (default) skips it (params.friction
      ignored).
    friction_mode: which contact friction ``contact_friction`` adds: "full" (default, the
      whole tangential friction of roller_contact_friction) or "alignment" (only its
      rolling-alignment part, with the roller translation it drives; roller_alignment_friction).
    heading_alignment: rollers only; True turns each roller's rocking plane about the wall
      normal at the rate of ``roller_heading_rate`` (strengths params.align, params.selfalign)
      and carries the period-averaged rolling velocity ``RollerState.vbar`` it needs; False
      (default) skips it at no cost.
    """

    kind: str
    n: int
    n_steps: int
    dt: Optional[float] = None
    steps_per_period: Optional[int] = None
    record_every: int = 0
    n_sub: int = 1
    overdamped: bool = False
    checkpoint: bool = False
    checkpoint_steps: bool = False
    dipole_cutoff: Optional[float] = None
    flow: Optional[Callable] = None
    frozen_dipole_field: bool = False
    rotational_noise: bool = True
    hydrodynamics: bool = False
    contact_friction: bool = False
    friction_mode: str = "full"
    noise_mode: str = "isotropic"
    heading_alignment: bool = False

    def __post_init__(self):
        if self.noise_mode not in NOISE_MODES:
            raise ConfigError(f"noise_mode: {self.noise_mode!r}; allowed: {', '.join(NOISE_MODES)}")
        if self.friction_mode not in FRICTION_MODES:
            raise ConfigError(f"friction_mode: {self.friction_mode!r}; allowed: {', '.join(FRICTION_MODES)}")
        if self.kind not in KINDS:
            raise ConfigError(f"kind: {self.kind!r} is not a model; allowed: {', '.join(KINDS)}")
        if self.kind == "spinners" and self.heading_alignment:
            raise ConfigError("heading_alignment: a rollers option (spinners have no rolling direction)")
        if self.kind == "spinners" and self.noise_mode != "isotropic":
            raise ConfigError(f"noise_mode: {self.noise_mode!r} is a rollers option; spinners take 'isotropic'")
        if (self.dt is None) == (self.steps_per_period is None):
            raise ConfigError("time step: give exactly one of dt [s] or steps_per_period")
        if self.dt is not None and not (self.dt > 0):
            raise ConfigError(f"dt: must be > 0 s, got {self.dt}")
        if self.steps_per_period is not None and self.steps_per_period < 1:
            raise ConfigError(f"steps_per_period: must be >= 1, got {self.steps_per_period}")
        if self.n < 1 or self.n_steps < 1 or self.n_sub < 1:
            raise ConfigError("n, n_steps and n_sub must be >= 1")
        rec = self.record_every or self.n_steps
        if self.n_steps % rec:
            raise ConfigError(f"record_every: {rec} must divide n_steps = {self.n_steps}")

    @property
    def every(self) -> int:
        return self.record_every or self.n_steps

    @property
    def n_records(self) -> int:
        return self.n_steps // self.every

    def step_size(self, f):
        """Time step [s] (a traced value when steps_per_period is used)."""
        if self.dt is not None:
            return jnp.asarray(self.dt, dtype=jnp.asarray(f).dtype)
        return 1.0 / (f * self.steps_per_period)


class Trajectory(NamedTuple):
    """Frames recorded every ``static.record_every`` steps (see module docstring).

    ``omega`` is the instantaneous angular velocity at the frame (what a restart needs);
    ``spin`` (spinners only, (K, N) [rad/s], None for rollers) is the rotation of the moment
    over the last record interval / its duration, the spin rate to analyse. Averaging
    instantaneous omega samples instead aliases the fast rocking within a period: a lone
    spinner locked at one turn per period (50 Hz, 25 Oe) read 1.51 x 2 pi f from 8 samples
    per period (tests/test_reduced.py::test_spinner_spin_is_the_interval_mean_rotation).
    """

    t: jax.Array
    r: jax.Array
    v: jax.Array
    u: jax.Array
    omega: jax.Array
    spin: Optional[jax.Array] = None


def make_params(*, alpha_s, alpha_t, alpha_r, f, b0, moment, radius, mass, inertia, kappa=0.0,
                noise=0.0, hydro=0.0, friction=0.0, lubrication=0.0, align=0.0, selfalign=0.0,
                dtype=None) -> ReducedParams:
    """Build :class:`ReducedParams` from SI numbers, every leaf an array of ``dtype``."""
    dtype = dtype or jnp.zeros(()).dtype
    vals = dict(alpha_s=alpha_s, alpha_t=alpha_t, alpha_r=alpha_r, f=f, b0=b0, moment=moment,
                radius=radius, mass=mass, inertia=inertia, kappa=kappa, noise=noise, hydro=hydro,
                friction=friction, lubrication=lubrication, align=align, selfalign=selfalign)
    for k, v in vals.items():
        if not np.all(np.isfinite(np.asarray(v, dtype=float))):
            raise ConfigError(f"{k}: must be finite, got {v}")
    for k, unit in (("lubrication", " Pa s"), ("align", ""), ("selfalign", "")):
        if np.any(np.asarray(vals[k], dtype=float) < 0):
            raise ConfigError(f"{k}: must be >= 0{unit}, got {vals[k]}")
    for k in ("alpha_t", "alpha_r", "radius", "moment", "f"):
        if np.any(np.asarray(vals[k], dtype=float) <= 0):
            raise ConfigError(f"{k}: must be > 0, got {vals[k]}")
    return ReducedParams(**{k: jnp.asarray(v, dtype) for k, v in vals.items()})


# ============================================================================ helpers
def _rotate(u, phi):
    """Rotate vectors u (N, 3) by rotation vectors phi (N, 3) (Rodrigues), NaN-free at phi = 0."""
    th2 = jnp.sum(phi * phi, axis=-1, keepdims=True)
    small = th2 < 1e-12
    th2s = jnp.where(small, 1.0, th2)
    th = jnp.sqrt(th2s)
    sinc = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)
    cosc = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / th2s)
    cos = jnp.where(small, 1.0 - 0.5 * th2, jnp.cos(th))
    pu = jnp.sum(phi * u, axis=-1, keepdims=True)
    out = u * cos + sinc * jnp.cross(phi, u) + cosc * pu * phi
    return out / jnp.linalg.norm(out, axis=-1, keepdims=True)


def _decay(params, h, overdamped):
    """E = exp(-alpha_r h / I), or 0 in the overdamped mode."""
    if overdamped:
        return jnp.zeros_like(params.alpha_r)
    return jnp.exp(-params.alpha_r * h / params.inertia)


_Z = jnp.array([0.0, 0.0, 1.0])


def roller_positions3(r, radius):
    """Centres (N, 3) at height ``radius`` above the wall z = 0."""
    return jnp.concatenate([r, jnp.full(r.shape[:-1] + (1,), radius, r.dtype)], axis=-1)


class _Pairs(NamedTuple):
    """Pair geometry of the rollers' in-plane centres, computed once per step.

    rv[i, j] = r_j - r_i (N, N, 2), rhat its unit vector, inv = 1/|rv| (N, N), mask the
    interacting pairs (i != j), dmask those within the dipole cutoff (= mask without one).
    All centres are at the same height, so these are also the 3D pair vectors.
    """

    rv: jax.Array
    rhat: jax.Array
    inv: jax.Array
    mask: jax.Array
    dmask: jax.Array


def _roller_pairs(r, cutoff=None) -> _Pairs:
    rv, dist, inv, mask = mag.pair_vectors(r)
    dmask = mask if cutoff is None else mask & (dist < cutoff)
    return _Pairs(rv=rv, rhat=rv * inv[..., None], inv=inv, mask=mask, dmask=dmask)


def _dot2(a, b):
    """a . b over a last axis of length 2, elementwise (no dot_general: batches well on CPU)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]


class _RollerPass(NamedTuple):
    """What one step of the rollers needs from the pair geometry, from one pass over the pairs.

    force (N, 2) [N]: in-plane dipole + steric + confinement forces.
    t_xy (2N, 2N), w_z (N, N): dipole-field matrices, B_xy = t_xy [u_x; u_y] (components in
      blocks, x of all rollers then y), B_z = w_z u_z (see ``_dipole_field_matrices``, whose
      t_xy interleaves the components instead).
    k_xx, k_xy, k_yy (N, N) [N/m]: the pair-stiffness tensors of ``_pair_blocks`` as planes
      (k_ij = [[k_xx, k_xy], [k_xy, k_yy]]_ij).
    """

    force: jax.Array
    t_xy: jax.Array
    w_z: jax.Array
    k_xx: jax.Array
    k_xy: jax.Array
    k_yy: jax.Array


def _roller_pass(r, u, params, cutoff=None, power=24) -> _RollerPass:
    """Forces, dipole-field matrices and pair stiffness of rollers in one pass over the pairs.

    Same quantities as ``roller_inplane_forces``, ``_dipole_field_matrices`` and
    ``_pair_blocks`` (tests/test_reduced_pass.py checks them against those and magnetics in
    float64), computed from the in-plane separations as separate (N, N) x and y planes with
    shared powers of 1/r: no (N, N, 2) or (N, N, 2, 2) intermediates, transposes or
    interleaving reshapes, and the pair geometry is formed once per step. On CPU that took a
    220-roller step from ~4.8 to ~2.4 ms (2 shared cores; benchmarks/README.md).

    Force on i from j, e = (r_j - r_i)/|r_j - r_i|, a = e . u_i, b = e . u_j (in-plane parts),
    F_ij = -3 mu0 m^2/(4 pi r^4) [b u_i + a u_j + (u_i . u_j - 5 a b) e] - p U_H(r)/r e
    (magnetics.dipole_forces and steric_forces with the roles of i and j swapped).
    """
    n = r.shape[0]
    x, y = r[:, 0], r[:, 1]
    dx = x[None, :] - x[:, None]  # (i, j): r_j - r_i
    dy = y[None, :] - y[:, None]
    eye = jnp.eye(n, dtype=bool)
    r2 = jnp.where(eye, 1.0, dx * dx + dy * dy)  # no 1/0 (and no NaN gradient) on the diagonal
    inv = jnp.where(eye, 0.0, 1.0 / jnp.sqrt(r2))  # zero for i = j: every pair term below vanishes there
    ex, ey = dx * inv, dy * inv
    inv2 = inv * inv
    km = units.MU0 / (4.0 * math.pi)
    w = km * params.moment * inv2 * inv  # field scale mu0 m/(4 pi r^3)
    wd = w if cutoff is None else jnp.where(r2 < cutoff * cutoff, w, 0.0)
    u_h = mag.steric_energy_scale(params.moment, params.radius) * (2.0 * params.radius * inv) ** power
    ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
    a = ex * ux[:, None] + ey * uy[:, None]
    b = ex * ux[None, :] + ey * uy[None, :]
    uiuj = ux[:, None] * ux[None, :] + uy[:, None] * uy[None, :] + uz[:, None] * uz[None, :]
    pref = 3.0 * params.moment * wd * inv  # 3 mu0 m^2/(4 pi r^4)
    radial = pref * (uiuj - 5.0 * a * b) + power * u_h * inv
    fx = -jnp.sum(pref * (b * ux[:, None] + a * ux[None, :]) + radial * ex, axis=1)
    fy = -jnp.sum(pref * (b * uy[:, None] + a * uy[None, :]) + radial * ey, axis=1)
    force = jnp.stack([fx, fy], axis=-1) + mag.confinement_forces(r, params.kappa)
    # field of moment i at j: w (3 e e^T - 1) u_i, symmetric in (i, j)
    t_xx, t_xy, t_yy = wd * (3.0 * ex * ex - 1.0), 3.0 * wd * ex * ey, wd * (3.0 * ey * ey - 1.0)
    t = jnp.concatenate([jnp.concatenate([t_xx, t_xy], axis=1), jnp.concatenate([t_xy, t_yy], axis=1)], axis=0)
    # stiffness k_tan (1 - e e^T) + k_rad e e^T (see _pair_blocks); the dipole part ignores the cutoff there too
    k_tan = 12.0 * km * params.moment**2 * inv2 * inv2 * inv
    k_d = power * (power + 1) * u_h * inv2 + k_tan  # k_rad - k_tan
    return _RollerPass(force=force, t_xy=t, w_z=-wd, k_xx=k_tan + k_d * ex * ex, k_xy=k_d * ex * ey,
                       k_yy=k_tan + k_d * ey * ey)


def _apply_field_blocks(t_xy, w_z, u):
    """Dipole field (N, 3) [T] at the rollers from moment directions u (N, 3), ``_RollerPass`` matrices."""
    n = u.shape[0]
    b_xy = t_xy @ jnp.concatenate([u[:, 0], u[:, 1]])
    return jnp.stack([b_xy[:n], b_xy[n:], w_z @ u[:, 2]], axis=-1)


def roller_inplane_forces(r, u, params, static):
    """Dipole + steric + confinement forces on rollers, in-plane part (N, 2) [N]."""
    return _roller_pass(r, u, params, static.dipole_cutoff).force


def spinner_forces(r, m, params, static):
    """Dipole + steric + confinement forces on spinners (N, 2) [N]."""
    f = mag.dipole_forces(r, m, static.dipole_cutoff) + mag.steric_forces(r, params.moment, params.radius)
    return f + mag.confinement_forces(r, params.kappa)


def _pair_blocks(pairs: _Pairs, params, power=24):
    """Pair stiffness tensors k_ij (N, N, 2, 2) [N/m] (zero for i = j and non-interacting pairs).

    k_ij = k_rad rhat rhat^T + k_tan (1 - rhat rhat^T) with
    k_rad = p (p + 1) U_H(r)/r^2 + 24 mu0 m^2/(4 pi r^5) (radial steric stiffness plus the
    bound of the radial derivative of the dipole force, head to tail 6 mu0 m^2/(4 pi r^4));
    k_tan = 12 mu0 m^2/(4 pi r^5) (twice the largest dipole force 6 mu0 m^2/(4 pi r^4) over r:
    the angular stiffness scale of the dipole force; the steric force is central).
    """
    rhat, inv, mask = pairs.rhat, pairs.inv, pairs.mask
    d = 2.0 * params.radius
    km2 = (units.MU0 / (4.0 * math.pi)) * params.moment**2
    u = mag.steric_energy_scale(params.moment, params.radius) * (d * inv) ** power
    k_tan = jnp.where(mask, 12.0 * km2 * inv**5, 0.0)
    k_rad = jnp.where(mask, power * (power + 1) * u * inv**2, 0.0) + 2.0 * k_tan
    proj = rhat[..., :, None] * rhat[..., None, :]
    eye2 = jnp.eye(2, dtype=inv.dtype)
    return k_tan[..., None, None] * eye2 + (k_rad - k_tan)[..., None, None] * proj


def _implicit_displacement(pairs: _Pairs, params, dt, rhs, drag=None):
    """Solve (alpha_t + dt (L + 2 kappa)) dr = rhs for dr (N, 2): the linearly implicit step.

    ``drag`` replaces alpha_t on the diagonal (spinners: M/dt + alpha_t, the unknown then
    being the new velocity; see ``spinner_step``).

    L is the pair-stiffness graph Laplacian: each pair adds k_ij to the blocks (i, i), (j, j)
    and -k_ij to (i, j), (j, i), so it resists only the *relative* motion of the pair (a
    roller pushing its neighbour moves the pair freely). The system is symmetric positive
    definite; it is assembled as a dense (2N x 2N) matrix and solved by Cholesky
    (jax.scipy.linalg.cho_factor / cho_solve): a fixed cost per step, ~N^3 (8/3) flops.
    History: a matrix-free CG (tolerance 1e-6, Jacobi start) needed 9-223 iterations per
    step on the 4x4 sweep grid of 64 rollers (condition numbers 3-2700, worst at low f and
    weak field, where dt is long); under vmap a ``while_loop`` runs every grid point to the
    slowest point's count, so the batched sweep ran at 0.6x the speed of a Python loop.
    The Cholesky solve is 4x faster than that CG even for one point and agrees with it to
    7e-6 relative (float32). Numbers scaled to O(1) (matrix / alpha_t, displacement / a).
    """
    blocks = _pair_blocks(pairs, params)
    return _implicit_solve((blocks[..., 0, 0], blocks[..., 0, 1], blocks[..., 1, 1]), params, dt, rhs, drag)


def _implicit_solve(k, params, dt, rhs, drag=None, extra=None):
    """``_implicit_displacement`` with the pair stiffness given as planes k = (k_xx, k_xy, k_yy) (N, N).

    The (2N x 2N) matrix is assembled with the components in blocks (x of all particles, then
    y), from the planes directly; the solution is the same as with interleaved components.
    """
    k_xx, k_xy, k_yy = k
    n, dtype = rhs.shape[0], rhs.dtype
    drag = params.alpha_t if drag is None else drag
    c = dt / drag
    d0 = 1.0 + 2.0 * c * params.kappa
    d_xx, d_xy, d_yy = d0 + c * jnp.sum(k_xx, axis=1), c * jnp.sum(k_xy, axis=1), d0 + c * jnp.sum(k_yy, axis=1)
    eye = jnp.eye(n, dtype=bool)
    a_xx = jnp.where(eye, d_xx[:, None], -c * k_xx)  # k_ii = 0: the diagonal holds the row sums
    a_xy = jnp.where(eye, d_xy[:, None], -c * k_xy)
    a_yy = jnp.where(eye, d_yy[:, None], -c * k_yy)
    a = jnp.concatenate([jnp.concatenate([a_xx, a_xy], axis=1), jnp.concatenate([a_xy, a_yy], axis=1)], axis=0)
    if extra is not None:  # an added drag matrix (2N x 2N, same block layout) [N s/m]
        a = a + extra / drag
    bb = rhs / (drag * params.radius)
    b = jnp.concatenate([bb[:, 0], bb[:, 1]])
    if _spd_solve_mode() == "cg":
        det = d_xx * d_yy - d_xy * d_xy  # Jacobi start: the 2 x 2 diagonal block of each particle
        x0 = jnp.concatenate([(d_yy * bb[:, 0] - d_xy * bb[:, 1]) / det, (d_xx * bb[:, 1] - d_xy * bb[:, 0]) / det])
        x, _ = jax.scipy.sparse.linalg.cg(lambda v: a @ v, b, x0=x0, tol=1e-6, maxiter=500)
    else:
        x = _spd_solve(a, b)
    return jnp.stack([x[:n], x[n:]], axis=-1) * params.radius


def _spd_solve_mode():
    """What replaces jaxlib's batched LAPACK Cholesky: None (nothing), "sequential" or "cg".

    Decided at trace time. Default: "sequential" on the CPU backend with several devices
    (--xla_force_host_platform_device_count), None otherwise. There the batched kernels hang:
    jaxlib's batched LAPACK kernels split the batch over XLA's intra-op pool and block their
    pool thread (BlockingCounter::Wait) until the pieces are done (gdb, in the one-device case
    where two factorisations ran at once, see roller_step); with two host devices the sharded
    sweep hung every time (benchmarks/sweep_devices.py: N = 32, 4 x 2 grid, 2 / 2 runs killed
    at 60 s) and a 50-step scan of 128 x 128 solves after 3 repetitions. "sequential": the
    factor and solve stay unbatched under vmap (jaxsph.reduced.seq_linalg: one LAPACK call per member
    in a lax.map, each device mapping over its own shard of the batch), so no kernel waits on
    the pool: the same sweep finished 10 / 10 (~3.4 s each), the sharded alignment-friction
    run 5 / 5, and the 4 x 4, N = 64 sweep on 2 devices matched 1 device to 1.5e-8 in |phi_R|.
    That sweep (400 steps) took 0.65 s on 2 devices against 1.37 s batched on 1 device and
    8.4 s with the CG on 2 devices at load ~1; with 1-2 other jobs on the 2 cores, 1.24 s,
    1.35-1.60 s and 2.9-3.0 s. On one device the unbatched form was 3 % slower (quiet) to
    16 % faster (loaded) than the batched one, so the batched kernel stays the default there.
    "cg": the earlier fallback, a matrix-free CG without LAPACK (``_implicit_solve``:
    tolerance 1e-6, Jacobi start; ``_spd_solver``: 1e-8). The environment variable
    JAXSPH_SPD_SOLVE = auto | batched | sequential | cg picks one on any backend and device
    count (unset: auto, the default above). It is read when a function is traced: set it before
    the first run (a function jitted already keeps the solve it was traced with).
    """
    mode = os.environ.get("JAXSPH_SPD_SOLVE", "auto").strip().lower() or "auto"
    if mode == "auto":
        return "sequential" if jax.default_backend() == "cpu" and jax.device_count() > 1 else None
    if mode not in ("batched", "sequential", "cg"):
        raise ConfigError(f"JAXSPH_SPD_SOLVE={mode!r}: allowed values are auto, batched, sequential, cg")
    return None if mode == "batched" else mode


IMPLICIT_FACTOR = "reduced_implicit_factor"  # checkpoint_name of the implicit step's Cholesky factor


def _spd_solve(a, b):
    """x = a^-1 b for a symmetric positive definite ``a`` (Cholesky), implicitly differentiated.

    ``_spd_solver`` with the factor named IMPLICIT_FACTOR (kept by simulate's per-step remat
    policy). ``_implicit_solve`` handles the CG case (JAXSPH_SPD_SOLVE=cg) itself.
    """
    return _spd_solver(a, name=IMPLICIT_FACTOR)(b)


def _dipole_field_matrices(pairs: _Pairs, params):
    """Matrices of the dipole field at the rollers' centres, linear in the moment directions.

    All centres sit at the same height, so rhat_ij lies in the plane and the field of
    moment m_i = m u_i at r_j, B = mu0/(4 pi) (3 rhat (rhat . m_i) - m_i)/r^3, splits into
    an in-plane part from the in-plane components of u and a z part from u_z alone:
    B_xy = T_xy u_xy with T_xy (2N x 2N), B_z = W u_z with W (N x N). Built once per step
    (positions are frozen over the rotational sub-steps) and applied at every sub-step by
    ``_apply_dipole_field`` (two matrix-vector products instead of the pair loop of
    magnetics.dipole_fields; same result to float round-off, tests/test_reduced.py).
    """
    rhat, inv = pairs.rhat, pairs.inv  # rhat[i, j] along r_j - r_i
    n = inv.shape[0]
    w = jnp.where(pairs.dmask, (units.MU0 / (4.0 * math.pi)) * params.moment * inv**3, 0.0)  # (N_i, N_j)
    txy = w[..., None, None] * (3.0 * rhat[..., :, None] * rhat[..., None, :] - jnp.eye(2, dtype=inv.dtype))
    # B_xy[j, a] = sum_i txy[i, j, a, b] u_xy[i, b]  -> matrix rows (j, a), columns (i, b)
    t_xy = jnp.transpose(txy, (1, 2, 0, 3)).reshape(2 * n, 2 * n)
    return t_xy, -w.T


def _apply_dipole_field(t_xy, w_z, u):
    """Dipole field (N, 3) [T] at the rollers from moment directions u (N, 3)."""
    b_xy = (t_xy @ u[:, :2].reshape(-1)).reshape(-1, 2)
    return jnp.concatenate([b_xy, (w_z @ u[:, 2])[:, None]], axis=-1)


# ============================================================================ wall hydrodynamics
class _RotletKernels(NamedTuple):
    """Pair kernels of the wall-rotlet flow at the rollers' centres (per unit a^3 Omega_j).

    rho[i, j] = r_i - r_j (N, N, 2) [m]; c_u = 6 h / R^5, c_a = (7 rho^2 - 20 h^2)/R^5 - 1/rho^3,
    c_b = 3/rho^3 - 9 rho^2/R^5 (N, N) with R^2 = rho^2 + 4 h^2 (R: distance to the image of
    the source in the wall), h = a; zero for i = j.
    """

    rho: jax.Array
    rhat: jax.Array
    c_u: jax.Array
    c_a: jax.Array
    c_b: jax.Array


def _rotlet_kernels(pairs: _Pairs, radius) -> _RotletKernels:
    rho = -pairs.rv
    inv = pairs.inv
    r2 = 1.0 / jnp.where(pairs.mask, inv, 1.0) ** 2
    h = radius
    big2 = r2 + 4.0 * h * h
    inv5 = jnp.where(pairs.mask, big2 ** -2.5, 0.0)
    inv3 = jnp.where(pairs.mask, inv**3, 0.0)
    return _RotletKernels(rho=rho, rhat=-pairs.rhat, c_u=6.0 * h * inv5,
                          c_a=(7.0 * r2 - 20.0 * h * h) * inv5 - inv3, c_b=3.0 * inv3 - 9.0 * r2 * inv5)


def _rotlet_velocity(k: _RotletKernels, omega, radius):
    """In-plane fluid velocity (N, 2) [m/s] at each roller centre from the others' rotation."""
    lx, ly = omega[None, :, 0], omega[None, :, 1]  # source j along axis 1
    rq = k.rho[..., 0] * ly - k.rho[..., 1] * lx  # rho . (Omega_j x z)
    return radius**3 * jnp.sum((k.c_u * rq)[..., None] * k.rho, axis=1)


def _rotlet_vorticity(k: _RotletKernels, omega, radius):
    """Fluid vorticity (N, 3) [1/s] at each roller centre from the others' rotation."""
    l_h = omega[None, :, :2]
    ldr = _dot2(k.rhat, l_h)  # rhat . Omega_j
    w_h = jnp.sum(k.c_a[..., None] * l_h + (k.c_b * ldr)[..., None] * k.rhat, axis=1)
    w_z = jnp.sum(k.c_u * _dot2(k.rho, l_h), axis=1)
    return radius**3 * jnp.concatenate([w_h, w_z[:, None]], axis=-1)


def roller_wall_flow(r, omega, radius):
    """Flow (u (N, 2) [m/s], vorticity (N, 3) [1/s]) at the rollers' centres from the others' rotation.

    Each roller j (centre at height h = a above the no-slip wall z = 0, angular velocity
    Omega_j) is represented by a point rotlet of torque L_j = 8 pi mu a^3 Omega_j,h (its
    bulk-Stokes torque on the fluid; the spin about the wall normal, whose wall-bounded flow
    decays faster, is left out) with Blake's image system for a no-slip plane (Blake 1971;
    rotlet images: Blake & Chwang 1974). Evaluated at the height h of the other centres,
    rho = r_i - r_j, R^2 = rho^2 + 4 h^2, q_j = Omega_j x z (the direction roller j rolls):

        u_i   = a^3 sum_j 6 h rho (rho . q_j) / R^5
        w_z,i = a^3 sum_j 6 h (rho . Omega_j) / R^5
        w_h,i = a^3 sum_j [((7 rho^2 - 20 h^2)/R^5 - 1/rho^3) Omega_j
                            + (3/rho^3 - 9 rho^2/R^5)(rhat . Omega_j) rhat]

    (exact for point singularities; derived symbolically from the Blake tensor and checked
    in float64 against it by tests/test_reduced_hydro.py). Far field (rho >> h): the flow is
    parallel to the wall, u = 6 a^3 h rhat (rhat . q_j)/rho^3 -- 1/rho^3 decay, along the
    rolling direction ahead of and behind the roller, zero abeam; the viscosity cancels.
    The free-space rotlet would decay as 1/rho^2 and circulate; the wall image cancels it.
    """
    pairs = _roller_pairs(r)
    k = _rotlet_kernels(pairs, radius)
    return _rotlet_velocity(k, omega, radius), _rotlet_vorticity(k, omega, radius)


# ============================================================================ contact friction
CONTACT_POWER = 24  # contact weight w_ij = (2a/d_ij)^CONTACT_POWER, the steric force's shape


def _contact_friction(pairs: _Pairs, omega, params, wall_coupling=True):
    """Tangential contact friction between rollers: (force (N, 3) [N], torque (N, 3) [N m]).

    See ``roller_contact_friction``; ``pairs`` from ``_roller_pairs`` (positions), omega (N, 3).
    The torque includes the rolling torque alpha_s a z x F_h of the friction force.
    """
    n = jnp.concatenate([pairs.rhat, jnp.zeros_like(pairs.rhat[..., :1])], axis=-1)  # (i, j): i -> j
    arm = 0.5 / jnp.where(pairs.mask, pairs.inv, 1.0)  # d_ij / 2: centre -> contact point (midpoint)
    w = jnp.where(pairs.mask, (2.0 * params.radius * pairs.inv) ** CONTACT_POWER, 0.0)
    gamma = params.friction * params.alpha_t * w  # (N, N) [N s/m]
    roll = params.alpha_s * params.radius * jnp.cross(omega, _Z)  # rolling velocities (N, 3), z = 0
    spin_sum = omega[:, None, :] + omega[None, :, :]
    slip = roll[:, None, :] - roll[None, :, :] + arm[..., None] * jnp.cross(spin_sum, n)
    slip_t = slip - jnp.sum(slip * n, axis=-1, keepdims=True) * n  # tangential to the contact
    f_ij = -gamma[..., None] * slip_t  # on i, at the contact point, from j
    force = jnp.sum(f_ij, axis=1)
    torque = jnp.sum(arm[..., None] * jnp.cross(n, f_ij), axis=1)
    if wall_coupling:
        torque = torque + params.alpha_s * params.radius * jnp.cross(_Z, force)  # z x F: in-plane F only
    return force, torque


def _friction_matrix(pairs: _Pairs, params):
    """The friction as a linear map of the angular velocities: K (3N x 3N) [N m s].

    The generalised force of the friction on the rotations (contact torques plus the wall
    coupling, ``_contact_friction``'s torque) is -K Omega. With g_ij = D_ij Omega_i - D_ji Omega_j,
    D_ij = alpha_s a [.] x z + (d_ij/2) [.] x n_ij (3 x 3), and gamma_ij P_ij the friction of the
    contact (P = 1 - n n), K = sum over pairs of C^T gamma P C with C = [D_ij, -D_ji]:

        K_ii = sum_j gamma_ij D_ij^T P_ij D_ij,     K_ij = -gamma_ij D_ij^T P_ij D_ji,

    symmetric positive semi-definite: the friction's power -Omega.K.Omega = -sum gamma |P g|^2
    is the dissipation at the contacts. (Without the wall coupling K would not be symmetric:
    that coupling is the reciprocal partner of the rolling, as the docstring of
    roller_contact_friction explains.)
    """
    n_rows = pairs.inv.shape[0]
    dtype = pairs.inv.dtype
    nx, ny = pairs.rhat[..., 0], pairs.rhat[..., 1]
    arm = 0.5 / jnp.where(pairs.mask, pairs.inv, 1.0)
    w = jnp.where(pairs.mask, (2.0 * params.radius * pairs.inv) ** CONTACT_POWER, 0.0)
    gamma = params.friction * params.alpha_t * w
    zero = jnp.zeros_like(nx)
    # B w = arm (w x n) = -arm [n]x w, [n]x = [[0, 0, ny], [0, 0, -nx], [-ny, nx, 0]] (n_z = 0)
    b = -arm[..., None, None] * jnp.stack([jnp.stack([zero, zero, ny], -1), jnp.stack([zero, zero, -nx], -1),
                                           jnp.stack([-ny, nx, zero], -1)], -2)
    # A w = alpha_s a (w x z) = alpha_s a (w_y, -w_x, 0)
    a_mat = params.alpha_s * params.radius * jnp.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 0.0]], dtype)
    n3 = jnp.stack([nx, ny, zero], -1)
    proj = jnp.eye(3, dtype=dtype) - n3[..., :, None] * n3[..., None, :]
    d_ij = a_mat + b  # D_ij
    d_ji = a_mat - b  # D_ji (n_ji = -n_ij)
    gp = gamma[..., None, None] * proj
    diag = jnp.sum(jnp.einsum("ijba,ijbc,ijcd->ijad", d_ij, gp, d_ij), axis=1)  # (N, 3, 3)
    off = -jnp.einsum("ijba,ijbc,ijcd->ijad", d_ij, gp, d_ji)  # (N, N, 3, 3), zero for i = j
    k = off + jnp.eye(n_rows, dtype=dtype)[:, :, None, None] * diag[:, None, :, :]
    return jnp.transpose(k, (0, 2, 1, 3)).reshape(3 * n_rows, 3 * n_rows)


def _spd_solver(a, name=None):
    """b -> a^-1 b for a symmetric positive definite ``a``, factored once, implicitly differentiated.

    The factor is taken of stop_gradient(a) and jax.lax.custom_linear_solve supplies the
    derivatives (d x = a^-1 (d b - d a x), reverse mode by one more solve with the same
    factor), as jnp.linalg.solve does for LU. Differentiating through cho_factor instead
    made the gradient of a 64 x 64 solve ~700x its forward cost on CPU. ``name``: a
    checkpoint_name for the factor. With several CPU devices (``_spd_solve_mode``) the
    factor and solve are the unbatched ones of jaxsph.reduced.seq_linalg (same LAPACK routines, one
    call per vmapped member; the implicit derivative is unchanged), or a matrix-free CG
    (tolerance 1e-8) when JAXSPH_SPD_SOLVE=cg.
    """
    mode = _spd_solve_mode()
    if mode == "cg":
        return lambda b: jax.scipy.sparse.linalg.cg(lambda v: a @ v, b, x0=b, tol=1e-8, maxiter=500)[0]
    if mode == "sequential":
        from jaxsph.reduced import seq_linalg

        factor_of, solve_with = seq_linalg.cho_factor, seq_linalg.cho_solve
    else:
        factor_of = lambda m: jax.scipy.linalg.cho_factor(m, lower=True)[0]
        solve_with = lambda c, x: jax.scipy.linalg.cho_solve((c, True), x)
    c = factor_of(jax.lax.stop_gradient(a))
    c = c if name is None else checkpoint_name(c, name)
    return lambda b: jax.lax.custom_linear_solve(lambda x: a @ x, b, symmetric=True,
                                                 solve=lambda _, x: solve_with(c, x))


def roller_contact_friction(r, omega, params, wall_coupling=True):
    """Contact friction between touching rollers: (force (N, 3) [N], torque (N, 3) [N m]).

    Two spheres touching at the midpoint c = (r_i + r_j)/2 of their centres (both at height a;
    n_ij = (r_j - r_i)/d_ij, lever arm d_ij/2) slide against each other with the relative
    surface velocity

        g_ij = V_i - V_j + (d_ij/2) (Omega_i + Omega_j) x n_ij,    V_i = alpha_s a Omega_i x z,

    V_i the rolling velocity (the slow translation by the forces, F/alpha_t, is left out). A
    viscous tangential friction opposes it at the contact:

        F_ij = -gamma_c w_ij (1 - n n) g_ij,  gamma_c = params.friction * alpha_t,
        w_ij = (2a/d_ij)^24 (1 at contact, 0.10 at d = 2.2 a: the steric force's shape),

    F_ji = -F_ij (Newton's third law), acting on i at c, so the contact torque on each sphere
    is (d_ij/2) n_ij x F_ij -- the *same* torque on i and on j -- and the pair conserves the
    total (orbital + spin) angular momentum exactly, for any d_ij. Parts:
    * in-plane sliding (V_i - V_j across n) gives F in the plane and equal torques about z:
      both headings turn by the same amount, their relative angle does not change;
    * the vertical slip of co-rotating spheres (Omega_i + Omega_j along z x n) gives a vertical
      F and equal horizontal torques that brake the co-rotation -- gear-like: two rollers
      rolling the same way one behind the other are braked, counter-rolling ones are not;
    * ``wall_coupling`` (default True): the force F_i = sum_j F_ij on a roller at the wall also
      makes it roll along F. The model's rolling v = alpha_s a Omega x z is a rotation ->
      translation mobility (alpha_s a/alpha_r) T x z; by the symmetry of the Stokes mobility
      (Lorentz reciprocity) a force F then turns the roller at (alpha_s a/alpha_r) z x F,
      i.e. an effective torque alpha_s a z x F_h. For neighbours side by side this relaxes
      the components of Omega_i and Omega_j along n_ij towards each other,
      T_i = alpha_s^2 a^2 gamma_c w (n n)(Omega_j - Omega_i): the only part that aligns
      rolling directions (velocity alignment; the wall takes up its angular momentum). The
      model's other forces do not carry this coupling.
    The in-plane force is added to the pair forces in the translation step. Returned torque
    includes the wall coupling when it is on.

    In ``roller_step`` the friction torque is linear in Omega, -K Omega (``_friction_matrix``,
    symmetric positive semi-definite), and is taken implicitly in each rotational sub-step,
    (1 + (1 - E) K/alpha_r) Omega_new = E Omega + (1 - E) T_mag/alpha_r, with K factored once
    per step (positions frozen): stable for any coefficient. Taken explicitly, as first
    written, 64-roller sweeps (effective I x 55, alpha_r x 20, 50 Oe) went NaN for
    params.friction >= 300 (the contact rate gamma (d/2)^2/I exceeded the sub-step).

    Measured (issue 4/5; N = 64, 150 periods, last 50, 50 Oe, f = 10, 25, 40, 60 Hz): no gas ->
    flock -> vortex order for any coefficient tried. On calibrate/sweep_rollers_hydro.toml
    (|phi_R| = 0.53, 0.32, 0.38, 0.18 at 0.2-5.3 mm/s without friction) friction = 3 changes
    little; 7-30 give |phi_R| 0.7-1.0 at 60 Hz (seeds 0-2, also over 300 periods) but the
    rollers nearly stop, 0.02-1.0 mm/s against 5.3 without friction: the braking of co-rolling
    neighbours in contact (second part above) arrests the clusters, which then turn slowly as a
    whole; 10 Hz is never a gas (|phi_R| 0.37-0.64). At 60-75 Oe and friction 10 the rollers
    keep moving and do not order (|phi_R| 0.17-0.35); at 60 Oe and friction 30 |phi_R| rises
    with f (0.39, 0.64, 0.78, 0.93) but at 0.14-0.49 mm/s. On
    calibrate/sweep_rollers_phases.toml (lens trap, no hydrodynamics) friction 30-1000 raises
    the polar order (0.3-0.8) but cuts the speed from ~2 to 0.07-1.3 mm/s, no vortex (|phi_R| <=
    0.59). Exploratory variants (not in the code): without the vertical sliding the speed is
    kept but order appears at 10-25 Hz only (|phi_R| 0.56-0.95) and not at 40-60 Hz (0.15-0.48);
    with the rolling-velocity (wall coupling) part alone, |phi_R| <= 0.57 at 40-60 Hz, 50 Oe.
    That part alone, with the translation it drives, is ReducedStatic.friction_mode =
    "alignment" (roller_alignment_friction, measured there).
    The 4x4 grid of calibrate/sweep_rollers_alignment.toml (friction 10):
    tests/test_reduced_alignment.py::test_rollers_phase_order_alignment_4x4 (strict xfail).
    """
    return _contact_friction(_roller_pairs(r), omega, params, wall_coupling)


def _tangential_laplacian(pairs: _Pairs, params):
    """L (2N x 2N) [N s/m], components in blocks (x of all rollers, then y) as in _implicit_solve:
    the in-plane tangential contact friction F_i = -sum_j gamma_ij t t (v_i - v_j) = -(L v)_i,
    t_ij = z x n_ij, gamma_ij = params.friction alpha_t w_ij (roller_contact_friction's)."""
    nx, ny = pairs.rhat[..., 0], pairs.rhat[..., 1]
    w = jnp.where(pairs.mask, (2.0 * params.radius * pairs.inv) ** CONTACT_POWER, 0.0)
    gamma = params.friction * params.alpha_t * w
    n = gamma.shape[0]
    eye = jnp.eye(n, dtype=gamma.dtype)

    def lap(k):  # graph Laplacian of the pair blocks k (N, N), k_ii = 0
        return eye * jnp.sum(k, axis=1)[:, None] - k

    l_xx, l_xy, l_yy = lap(gamma * ny * ny), lap(-gamma * nx * ny), lap(gamma * nx * nx)
    return jnp.concatenate([jnp.concatenate([l_xx, l_xy], axis=1), jnp.concatenate([l_xy, l_yy], axis=1)], axis=0)


def _alignment_matrix(lap, params):
    """The alignment friction as a linear map of the angular velocities: K (3N x 3N) [N m s].

    With the rolling velocities V = c Omega x z (c = alpha_s a) as the only drive, the rollers
    translate at v = (alpha_t + L)^-1 alpha_t V, so the friction force is F = -G V with
    G = L (1 + L/alpha_t)^-1 (symmetric PSD, bounded by alpha_t), and its wall-coupling torque
    c z x F = -K Omega with K = M^T G M, M Omega = V: symmetric PSD, acting on Omega_x, Omega_y.
    """
    n2 = lap.shape[0]
    n = n2 // 2
    eye = jnp.eye(n2, dtype=lap.dtype)
    g = lap @ _spd_solver(eye + lap / params.alpha_t)(eye)  # Cholesky (or CG), as the other implicit solves
    g = 0.5 * (g + g.T)
    c2 = (params.alpha_s * params.radius) ** 2
    g_xx, g_xy, g_yx, g_yy = g[:n, :n], g[:n, n:], g[n:, :n], g[n:, n:]
    zero = jnp.zeros_like(g_xx)
    # torque_x = c (G V)_y, torque_y = -c (G V)_x, V_x = c Omega_y, V_y = -c Omega_x
    rows = [[g_yy, -g_yx, zero], [-g_xy, g_xx, zero], [zero, zero, zero]]  # K[a][b] (N, N) / c^2
    k = jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)  # (N, N, 3, 3): [i, j, a, b]
    return c2 * jnp.transpose(k, (0, 2, 1, 3)).reshape(3 * n, 3 * n)


def roller_alignment_friction(r, omega, params):
    """Alignment-only contact friction (ReducedStatic.friction_mode = "alignment"):
    (force (N, 3) [N], torque (N, 3) [N m]) for the rolling velocities alone.

    Of roller_contact_friction's tangential friction this keeps one part: the in-plane
    friction of the *rolling* velocities across the contact,

        F_ij = -gamma_c w_ij t t (V_i - V_j),  t = z x n_ij,  V_i = alpha_s a Omega_i x z,

    and its wall coupling, the torque alpha_s a z x F_i on each roller (the reciprocal
    partner of the rolling, see roller_contact_friction). t.(V_i - V_j) = -n.(Omega_i - Omega_j),
    so for a side-by-side pair the torque T_i = alpha_s^2 a^2 gamma_c w (n n)(Omega_j - Omega_i)
    relaxes the components of the two angular velocities along n towards each other:
    neighbours side by side come to roll the same way; the force and torque vanish for a
    head-to-tail co-rolling pair. Dropped: (i) the spin part (d/2)(Omega_i + Omega_j) x n of the
    slip, i.e. the vertical sliding of co-rolling spheres that brakes them (gear-like) and the
    in-plane sliding of spins about z, (ii) the contact-lever torques (d/2) n x F, and (iii) the
    normal component of the slip. This is an effective model, not a derivation: the full
    friction (all of the above at one coefficient) arrests co-rolling clusters in this model,
    whose rotational drag and inertia are themselves effective (alpha_r x 20, I x 55 in the
    sweep configs); a real contact between rollers separated by a lubricating film need not
    brake co-rolling as a dry gear does, while the wall-mediated alignment is the part that
    gives velocity alignment. The relative weight of the parts is not known from the paper.

    The returned force and torque leave out the translation by the forces (as
    roller_contact_friction does). In ``roller_step`` the translation is kept: the slip is
    that of the full in-plane velocities v_i (rolling + translation), F = -L v with L the
    tangential contact Laplacian (``_tangential_laplacian``), taken inside the implicit
    translation solve, (alpha_t + dt L_stiff + L) dr = alpha_t roll + dt F_other; and the
    torque of the rolling-driven force, -K Omega with K = M^T L (1 + L/alpha_t)^-1 M
    (``_alignment_matrix``), implicit in each rotational sub-step. Both are stable for any
    coefficient: the effective pair friction saturates at gamma_c/(1 + 2 gamma_c/alpha_t) -> alpha_t/2
    (the pair then slides no more: tangential velocities equal), so params.friction >> 1 means
    "no relative tangential sliding at contact" rather than an ever stronger torque. The
    torque is then at most ~alpha_s^2 a^2 alpha_t/2 per contact, 1.7e-3 alpha_r with the sweep
    configs' alpha_r x 20: a weak alignment. (An exploratory form that left the translation out
    of the slip and added the force explicitly has an unbounded torque ~ params.friction, but a
    roller pushed by it moves params.friction times faster than the slip it opposes; it went
    NaN at params.friction = 300.)

    Measured (calibrate/sweep_rollers_hydro.toml with friction_mode = "alignment", N = 64, 150
    periods, last 50; f = 10, 25, 40, 60 Hz): no gas -> flock -> vortex order.
    friction 0.3: 50 Oe |phi_R| 0.56, 0.43, 0.40, 0.16 at 0.09, 0.52, 2.5, 5.3 mm/s;
                  75 Oe 0.38, 0.20, 0.24, 0.53 at 0.18, 1.9, 3.0, 4.7 mm/s;
    friction 3:   50 Oe 0.82, 0.42, 0.48, 0.17 at 0.44, 0.72, 2.7, 5.4 mm/s;
                  75 Oe 0.38, 0.21, 0.54, 0.50 at 0.20, 1.9, 3.6, 4.3 mm/s;
                  seed 1: 50 Oe 0.61, 0.39, 0.79, 0.17 at 0.17, 0.60, 3.9, 5.4 mm/s,
                  75 Oe 0.33, 0.21, 0.28, 0.36;
    friction 30:  50 Oe 0.34, 0.25, 0.46, 0.13 at 0.06, 0.76, 2.9, 5.0 mm/s;
                  75 Oe 0.33, 0.23, 0.25, 0.53 at 0.20, 1.9, 3.5, 4.0 mm/s
    (without friction, 50 Oe: 0.53, 0.32, 0.38, 0.18): the speeds are kept, the order barely moves.
    """
    pairs = _roller_pairs(r)
    lap = _tangential_laplacian(pairs, params)
    c = params.alpha_s * params.radius
    v = c * jnp.cross(omega, _Z)[:, :2]
    f = -(lap @ jnp.concatenate([v[:, 0], v[:, 1]]))
    n = r.shape[0]
    force = jnp.stack([f[:n], f[n:], jnp.zeros_like(f[:n])], axis=-1)
    return force, c * jnp.cross(_Z, force)


# ============================================================================ heading alignment
HEADING_RANGE = 20.0  # radii: centre distance beyond which rollers do not align their headings


def _turn_about_z(v, angle):
    """Vectors v (N, 3) turned about the wall normal z by angle (N,) [rad]."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=-1)


def roller_heading_rate(r, vbar, params):
    """Turning rate of each roller's rolling direction about the wall normal (N,) [rad/s].

    A phenomenological, drag-equivalent stand-in for the two effects that the paper's full
    model resolves and the plain reduced model lacks (tests/test_sweep.py's phase-order
    record: nothing there turns a roller's heading toward its neighbours or along the trap):

        dpsi_i/dt = (c_a / a) sum_j w(r_ij) (e_i x vbar_j) . z  +  c_s / (alpha_t a) (e_i x F_c,i) . z

    * e_i = vbar_i/|vbar_i|, vbar_i the rolling velocity alpha_s a (Omega_i x z) averaged over
      about one field period (``RollerState.vbar``, an exponential average with time constant
      1/f updated every step; the per-step rolling velocity reverses within a period while the
      moment rocks, so only its period mean is a heading).
    * Alignment with the neighbours (c_a = ``params.align``): roller i turns toward the rolling
      velocity of roller j at a rate |vbar_j| sin(psi_j - psi_i)/a weighted by
      w = (2a/r_ij)^3 (contact: 1) for r_ij < HEADING_RANGE a and 0 beyond, the decay of a
      roller's wall-bounded far flow (1/r^3, see ``roller_wall_flow``). A faster neighbour
      turns it faster, so the alignment grows with the field frequency at fixed noise. It is
      polar (a roller aligns with, not against, its neighbour) in the spirit of the
      hydrodynamic alignment of Quincke rollers (Bricard et al. 2013), with a strength to be
      calibrated, not derived.
    * Self-alignment with the confinement (c_s = ``params.selfalign``): the confinement force
      F_c = -2 kappa r (the lens slope) turns the rolling direction toward itself at the rate
      |F_c|/(alpha_t a) sin(angle from e_i to F_c), i.e. by the angle its drift F_c/alpha_t
      sweeps over one radius of rolling. Without it, a roller rolling outward climbs the trap
      until the force balances its rolling, r = V alpha_t/(2 kappa), and stalls there (the
      heading has no reason to turn); with it, the lens turns the heading back inward and the
      roller keeps rolling through the trap (a lone one swings through the centre rather than
      orbiting; tests/test_reduced_heading.py), and aligned groups are bent along the trap
      into a vortex. Only the steady trap
      force enters: the dipole and steric forces swing with the moments within each period,
      and self-aligning to them (measured, 64 rollers, 40 Hz) randomised the headings (no order
      at c_a up to 10).

    The turn is applied as a rotation of u and Omega about z at the end of each step, so the
    rocking plane (and with it the rolling direction) turns while the rocking itself is
    untouched. Cost: one O(N^2) pass per step. Measured: see ``calibrate/sweep_rollers_heading.toml``.
    """
    a = params.radius
    pairs = _roller_pairs(r, HEADING_RANGE * a)  # dmask: i != j within the range
    w = jnp.where(pairs.dmask, (2.0 * a * pairs.inv) ** 3, 0.0)
    speed = jnp.sqrt(jnp.sum(vbar * vbar, axis=-1) + 1e-18)  # floor 1 nm/s: finite derivative at rest
    e = vbar / speed[:, None]  # (0, 0) while vbar = 0: no turn
    toward_j = e[:, 0:1] * vbar[None, :, 1] - e[:, 1:2] * vbar[None, :, 0]  # (e_i x vbar_j) . z
    f_c = mag.confinement_forces(r, params.kappa)
    toward_trap = e[:, 0] * f_c[:, 1] - e[:, 1] * f_c[:, 0]
    return (params.align * jnp.sum(w * toward_j, axis=1) + params.selfalign * toward_trap / params.alpha_t) / a


# ============================================================================ step-size bound
ROTATION_STEP_TARGET = 0.25  # max (fastest rotational rate) x (sub-step h), see required_n_sub


def rotation_rate(moment, b0, inertia, alpha_r, radius, overdamped=False):
    """Fastest rotational rate [1/s] the explicit magnetic torque must resolve (floats or arrays).

    The field a moment feels peaks at b0 plus the field of one neighbour at contact, head to
    tail, B_c = mu0/(4 pi) 2 m/(2a)^3 (2.3 mT for Table II particles, about half of 50 Oe).
    With inertia the moment is a pendulum of frequency sqrt(m B/I) about the field axis (the
    damping is exact in the exponential Euler step, so this is the rate that limits the
    semi-implicit rotation update); overdamped, it relaxes at k = m B/alpha_r.
    """
    b = b0 + 2.0e-7 * moment / (2.0 * radius) ** 3
    if overdamped:
        return moment * b / alpha_r
    return np.sqrt(moment * b / inertia)


def required_n_sub(params, static, f, b0, target=ROTATION_STEP_TARGET):
    """Smallest n_sub with rotation_rate * h <= target at field (f [Hz], b0 [T]) (python int).

    h = dt/n_sub, dt = static.dt or 1/(f steps_per_period). Measured (lone roller, Table II,
    10 Hz, 75 Oe, 60 periods, 8 starts): with 40 x 10 sub-steps per period (the old sweep
    default; sqrt(m b0/I) h = 0.90) it locks into spurious persistent rolling from every
    start, while 40 x 20, 80 x 20 and 160 x 40 (sqrt(m b0/I) h = 0.45, 0.22, 0.06) all give
    rocking without net motion (tests/test_reduced.py::test_substep_bound_removes_spurious_rolling).
    The target 0.25 (contact field included) keeps a factor ~2 margin.
    """
    rate = rotation_rate(float(params.moment), float(b0), float(params.inertia), float(params.alpha_r),
                         float(params.radius), static.overdamped)
    dt = static.dt if static.dt is not None else 1.0 / (float(f) * static.steps_per_period)
    return max(1, int(math.ceil(rate * dt / target)))


# ============================================================================ one step
def _rotational_scan(t_xy, w_z, u0, omega0, noise, spin_flow, t0, h, e, b0, f, moment, alpha_r, extra=None,
                     b_fixed=None, friction_solve=None):
    """The rollers' ``n_sub`` rotational sub-steps (see ``roller_step``).

    Returns ((u, omega, theta), us): the final moment directions and angular velocities, the
    rotation theta = sum of omega h over the sub-steps, and us (n_sub, N, 3) the directions
    each sub-step's torque acted on. ``extra`` (n_sub, N, 3) is added to the dipole field of
    each sub-step (the derivative rule of ``_rotational_substeps``), ``b_fixed`` replaces it
    (frozen field), ``friction_solve`` applies the implicit contact friction to omega.
    """
    def sub(carry, xs):
        u, omega, theta_acc, j = carry
        x, db = xs
        b_dip = _apply_field_blocks(t_xy, w_z, u) if b_fixed is None else b_fixed
        if db is not None:
            b_dip = b_dip + db
        b = b_dip + mag.ac_field(t0 + (j + 0.5) * h, b0, f, _Z)
        torque = moment * jnp.cross(u, b)
        omega = e * omega + (1.0 - e) * torque / alpha_r
        if friction_solve is not None:  # friction torque -K Omega_new, implicit (roller_contact_friction)
            omega = friction_solve(omega.reshape(-1)).reshape(omega.shape)
        u_new = _rotate(u, (omega + spin_flow) * h + x)
        return (u_new, omega, theta_acc + omega * h, j + 1), u

    init = (u0, omega0, jnp.zeros_like(omega0), jnp.zeros((), t0.dtype))
    (u, omega, theta, _), us = jax.lax.scan(sub, init, (noise, extra))
    return (u, omega, theta), us


@jax.custom_jvp
def _rotational_substeps(t_xy, w_z, u0, omega0, noise, spin_flow, t0, h, e, b0, f, moment, alpha_r):
    """``_rotational_scan`` (field matrices applied at every sub-step) with a derivative rule
    that keeps the field matrices out of the sub-step loop's derivative.

    Differentiated as a plain scan, reverse mode accumulates the cotangent of the loop-constant
    (2N x 2N) and (N x N) matrices inside the loop, one outer product per sub-step; at N = 220,
    n_sub = 10 that was about a third of a step's backward pass. Here the field's derivative
    with respect to the matrices, dB_s = dT u_s, is formed for all sub-steps at once from the
    primal directions u_s (one matrix product) and enters the tangent loop as an added field, so
    its transpose is again one matrix product. Same derivative (tests/test_reduced_pass.py, float64,
    forward and reverse mode); the price is a second primal pass over the cheap sub-steps.
    """
    return _rotational_scan(t_xy, w_z, u0, omega0, noise, spin_flow, t0, h, e, b0, f, moment, alpha_r)[0]


@_rotational_substeps.defjvp
def _rotational_substeps_jvp(primals, tangents):
    t_xy, w_z, *rest = primals
    dt_xy, dw_z, *drest = tangents
    _, us = _rotational_scan(t_xy, w_z, *rest)
    n = us.shape[-2]
    db_xy = jnp.concatenate([us[..., 0], us[..., 1]], axis=-1) @ dt_xy.T  # (n_sub, 2N): rows (dT u_s)^T
    db = jnp.stack([db_xy[:, :n], db_xy[:, n:], us[..., 2] @ dw_z.T], axis=-1)
    inner = lambda extra, *a: _rotational_scan(t_xy, w_z, *a, extra=extra)[0]
    return jax.jvp(inner, (jnp.zeros_like(db), *rest), (db, *drest))


def roller_step(state: RollerState, params: ReducedParams, static: ReducedStatic):
    """Advance rollers by one step; returns the new state."""
    dt = static.step_size(params.f)
    h = dt / static.n_sub
    key, k_noise = jax.random.split(state.key)
    # positions are frozen over the step: forces, field matrices and stiffness once per step
    pp = _roller_pass(state.r, state.u, params, static.dipole_cutoff)
    force = pp.force
    b_dip0 = _apply_field_blocks(pp.t_xy, pp.w_z, state.u) if static.frozen_dipole_field else None
    if static.hydrodynamics or static.contact_friction:
        pairs = _roller_pairs(state.r, static.dipole_cutoff)
    e = _decay(params, h, static.overdamped)
    if static.hydrodynamics:
        kern = _rotlet_kernels(pairs, params.radius)
        # the moments turn with the fluid at half the local vorticity (Faxen), from the
        # neighbours' rotation at the start of the step (frozen over the sub-steps)
        spin_flow = 0.5 * params.hydro * _rotlet_vorticity(kern, state.omega, params.radius)
    else:
        spin_flow = jnp.zeros_like(state.omega)
    align = static.contact_friction and static.friction_mode == "alignment"
    if static.contact_friction:  # (1 + (1 - E) K/alpha_r), factored once per step
        if align:
            lap_t = _tangential_laplacian(pairs, params)
            k_fr = _alignment_matrix(lap_t, params) * ((1.0 - e) / params.alpha_r)
        else:
            k_fr = _friction_matrix(pairs, params) * ((1.0 - e) / params.alpha_r)
        friction_solve = _spd_solver(k_fr + jnp.eye(k_fr.shape[0], dtype=k_fr.dtype))
    if static.rotational_noise and static.noise_mode == "heading":  # rotation about z only
        kick = jnp.sqrt(2.0 * params.noise * h) * jax.random.normal(
            k_noise, (static.n_sub, state.u.shape[0], 1), state.u.dtype)
        noise = kick * _Z
    elif static.rotational_noise:
        noise = jnp.sqrt(2.0 * params.noise * h) * jax.random.normal(
            k_noise, (static.n_sub,) + state.u.shape, state.u.dtype)
    else:
        noise = jnp.zeros((static.n_sub,) + state.u.shape, state.u.dtype)

    args = (pp.t_xy, pp.w_z, state.u, state.omega, noise, spin_flow, state.t, h, e, params.b0, params.f,
            params.moment, params.alpha_r)
    if static.contact_friction or static.frozen_dipole_field:
        (u, omega, theta), _ = _rotational_scan(*args, b_fixed=b_dip0,
                                                friction_solve=friction_solve if static.contact_friction else None)
    else:
        u, omega, theta = _rotational_substeps(*args)
    k_planes = (pp.k_xx, pp.k_xy, pp.k_yy)
    if static.contact_friction:
        # Two Cholesky factorisations per step (friction, translation) that XLA may run at the
        # same time; under vmap jaxlib's batched LAPACK kernel blocks its pool thread waiting for
        # sub-tasks on the same pool, so two at once on 2 threads hung the run (gdb: both in
        # lapack_spotrf_ffi / ParallelBatchMap, every other thread idle). Adding 0 * sum(theta)
        # makes the translation matrix wait for the rotational sub-steps, i.e. for the friction
        # solves: a data dependency XLA keeps (0 * x is not folded for floats; the values are
        # unchanged for finite theta), where lax.optimization_barrier is removed by its CPU pipeline.
        tie = 0.0 * jnp.sum(theta)
        k_planes = tuple(k + tie for k in k_planes)
    roll = params.alpha_s * params.radius * jnp.cross(theta, _Z)[:, :2]
    vbar = state.vbar
    if static.heading_alignment:  # turn the rocking planes for the next step (roller_heading_rate)
        vbar = vbar + (roll / dt - vbar) * (1.0 - jnp.exp(-dt * params.f))
        turn = dt * roller_heading_rate(state.r, vbar, params)
        u, omega = _turn_about_z(u, turn), _turn_about_z(omega, turn)
    if static.contact_friction and not align:  # friction force of the mean Omega over the step (linear in Omega)
        force = force + _contact_friction(pairs, theta / dt, params)[0][:, :2]
    if static.hydrodynamics:  # advection by the neighbours' flow over the step (mean Omega_j)
        roll = roll + params.hydro * dt * _rotlet_velocity(kern, theta / dt, params.radius)
    # linearly implicit in r for the whole velocity dr/dt = roll/dt + F(r)/alpha_t:
    # alpha_t dr = alpha_t roll + dt (F - L dr), L the pair-stiffness Laplacian. Adding the
    # roll outside the implicit solve (as before) let a roller displaced by more than ~a/25
    # per step pass through its neighbour; a per-particle (Jacobi) K instead of L would
    # also damp the free motion of a pushing pair by alpha_t/(alpha_t + dt K).
    # alignment friction: F = -L dr/dt on the whole step displacement, inside the solve
    r = state.r + _implicit_solve(k_planes, params, dt, params.alpha_t * roll + dt * force,
                                  extra=lap_t if align else None)
    return RollerState(r=r, u=u, omega=omega, t=state.t + dt, key=key, vbar=vbar)


LUBRICATION_GAP_FLOOR = 0.01  # smooth floor of the gap the squeeze-film drag sees, in radii
LUBRICATION_CUTOFF = 1.0  # gap [radii] beyond which the squeeze-film drag is zero


def spinner_lubrication(pairs: _Pairs, params):
    """Normal squeeze-film (lubrication) pair drag of spinners, as pair blocks (N, N, 2, 2) [N s/m].

    Two equal spheres of radius a whose surfaces are a gap h apart and approach (or separate)
    along their line of centres n at the relative normal speed v_n = n . (v_j - v_i) feel
    the leading-order lubrication force F_i = -F_j = zeta(h) v_n n with
    zeta(h) = 6 pi mu (a/2)^2 / h = (3/2) pi mu a^2 / h (reduced radius a/2; Jeffrey & Onishi 1984,
    Kim & Karrila ch. 9); mu = params.lubrication. Here
        zeta(h) = (3/2) pi mu a^2 (1/h_f - 1/h_c)  for h < h_c, 0 beyond,
        h_f = h_min (1 + softplus((h - h_min)/h_min)),
    a smooth floor: h_f = h to 0.4 % for h > 5 h_min, h_f -> h_min for h -> -inf, with
    h_min = LUBRICATION_GAP_FLOOR a = 0.01 a. The steric repulsion is soft and lets surfaces
    overlap slightly (h < 0; -0.016 a in a 4-spinner 50 Hz, 25 Oe run); the floor keeps the matrix
    finite there (zeta <= 25 alpha_t), and being smooth it keeps the trajectory differentiable
    (a hard max(h, h_min) put a kink in it that a finite-difference gradient check tripped
    on). A head-on collision of the default scene stops at h = 0.04 a. The cutoff is h_c =
    LUBRICATION_CUTOFF a = a, the 1/h_c shift making zeta continuous there (the bulk drag
    alpha_t already carries the far field). Only the normal term: the tangential (shear)
    resistance grows as log(a/h) only and is left out. The blocks zeta n n^T form, like the
    pair stiffness, a graph Laplacian Z (symmetric positive semidefinite) acting on relative
    velocities only: a rigidly translating group feels nothing.
    """
    a = params.radius
    dist = 1.0 / jnp.where(pairs.mask, pairs.inv, 1.0)
    h_c = LUBRICATION_CUTOFF * a
    h_min = LUBRICATION_GAP_FLOOR * a
    gap = h_min * (1.0 + jax.nn.softplus((dist - 2.0 * a - h_min) / h_min))
    near = pairs.mask & (dist - 2.0 * a < h_c)
    zeta = jnp.where(near, 1.5 * math.pi * params.lubrication * a * a * (1.0 / gap - 1.0 / h_c), 0.0)
    return zeta[..., None, None] * (pairs.rhat[..., :, None] * pairs.rhat[..., None, :])


def spinner_step(state: SpinnerState, params: ReducedParams, static: ReducedStatic):
    """Advance 2D spinners by one step; returns the new state."""
    dt = static.step_size(params.f)
    h = dt / static.n_sub
    key, k_noise = jax.random.split(state.key)
    m_vec = params.moment * jnp.stack([jnp.cos(state.phi), jnp.sin(state.phi)], axis=-1)
    pairs = _roller_pairs(state.r, static.dipole_cutoff)  # in-plane pair geometry (stiffness, field)
    # the in-plane field of the other moments is linear in their directions: B = T_xy u, the
    # rollers' matrix (positions are frozen over the step), re-applied at every sub-step
    t_xy, _ = _dipole_field_matrices(pairs, params)
    field_of = lambda phi: (t_xy @ jnp.stack([jnp.cos(phi), jnp.sin(phi)], axis=-1).reshape(-1)).reshape(-1, 2)
    b_dip0 = field_of(state.phi)
    force = spinner_forces(state.r, m_vec, params, static)
    e = _decay(params, h, static.overdamped)
    if static.rotational_noise:
        noise = jnp.sqrt(2.0 * params.noise * h) * jax.random.normal(
            k_noise, (static.n_sub,) + state.phi.shape, state.phi.dtype)
    else:
        noise = jnp.zeros((static.n_sub,) + state.phi.shape, state.phi.dtype)
    axis = jnp.array([1.0, 0.0])

    def sub(carry, xs):
        phi, omega, j = carry
        # Freezing the neighbours' field over the step (the old scheme) is wrong once a moment
        # turns by ~1 rad per step: at 50 Hz, 25 Oe, 40 steps per period, 48 spinners then span
        # at a mean 1.87 x 2 pi f (0.18-0.20 at 160 steps per period, where it no longer matters);
        # tests/test_reduced.py::test_spinner_spin_does_not_depend_on_the_step
        b_dip = b_dip0 if static.frozen_dipole_field else field_of(phi)
        b = b_dip + mag.ac_field(state.t + (j + 0.5) * h, params.b0, params.f, axis)
        torque = params.moment * (jnp.cos(phi) * b[:, 1] - jnp.sin(phi) * b[:, 0])
        omega = e * omega + (1.0 - e) * torque / params.alpha_r
        return (phi + omega * h + xs, omega, j + 1), None

    (phi, omega, _), _ = jax.lax.scan(sub, (state.phi, state.omega, jnp.zeros((), state.t.dtype)), noise)
    v_fluid = jnp.zeros_like(state.v) if static.flow is None else static.flow(state.r, state.t)
    # Translation, M dv/dt = F(r) - alpha_t (v - V): linearly implicit trapezoidal rule with
    # F(r + dr) ~ F(r) - (L + 2 kappa) dr, L the pair-stiffness Laplacian (as for rollers),
    # dr = dt (v_old + v)/2, i.e. for dv = v - v_old
    #     (M/dt + alpha_t/2 + dt/4 (L + 2 kappa)) dv = F + alpha_t (V - v_old) - dt/2 (L + 2 kappa) v_old.
    # For a linear spring this is the trapezoidal rule, which conserves the oscillator's energy
    # at any dt; the linearly implicit Euler step used before, (M/dt + alpha_t + dt (L + 2
    # kappa)) v = (M/dt) v_old + alpha_t V + F, damps a contact oscillation of frequency w by
    # 1/sqrt(1 + (w dt)^2) per step. Contacts are underdamped here (M/alpha_t = 4 ms; steric
    # w = sqrt(2 k/M) ~ 2.6e3 1/s at contact for the default scene), so Euler made every
    # collision numerically inelastic: the rebound/approach speed of a head-on collision was
    # 0.15 / 0.30 / 0.46 / 0.60 / 0.69 at 40 / 80 / 160 / 320 / 640 steps per period at 50 Hz
    # (converged 0.80-0.81), against 0.57 / 0.70 / 0.75 / 0.79 / 0.80 with this rule (no squeeze film)
    # (tests/test_reduced.py::test_spinner_collision_restitution_is_resolved); the ensemble's
    # translational speed followed (see spinners_scene). L acts on relative motion only, so a
    # cluster advected (uniform V) or pulled as a whole is not slowed; at rest (v_old = dv = 0)
    # F = -alpha_t V for any dt (test_spinner_pair_at_rest_in_a_converging_flow). The former
    # exponential-Euler form with a Jacobi drag alpha_t + dt K_i let 150 Hz, 25 Oe runs go NaN
    # (test_spinner_contacts_hold_at_150_hz). Overdamped (M = 0) the implicit Euler step is
    # kept: alpha_t dr/dt = F + alpha_t V has no velocity state to carry.
    # Lubrication (spinner_lubrication): the squeeze-film pair drag Z joins the bulk drag in
    # the same trapezoidal average, Z (v_old + v)/2, i.e. with D = alpha_t + Z
    #     (M/dt + D/2 + dt/4 (L + 2 kappa)) dv = F + alpha_t V - D v_old - dt/2 (L + 2 kappa) v_old,
    # and since Z is a pair Laplacian like L it enters as the extra pair blocks 2 Z/dt of L
    # (overdamped: (alpha_t + Z + dt (L + 2 kappa)) v = F + alpha_t V, blocks Z/dt). Without it a
    # head-on collision keeps 0.8 of its speed (the bulk drag being the only loss); with the
    # fluid's viscosity it keeps ~0.1 at any dt (tests/test_reduced.py::
    # test_spinner_lubrication_damps_the_rebound). Z is evaluated at the start of the step.
    blocks = _pair_blocks(pairs, params)  # (N, N, 2, 2)
    lub = spinner_lubrication(pairs, params)
    if static.overdamped:
        rhs = params.alpha_t * v_fluid + force
        kb = blocks + lub / dt
        v = _implicit_solve((kb[..., 0, 0], kb[..., 0, 1], kb[..., 1, 1]), params, dt, rhs, drag=params.alpha_t)
        r = state.r + v * dt
    else:
        kb = blocks + (2.0 / dt) * lub  # L v_old = sum_j k_ij (v_i - v_j)
        lap_v = (jnp.einsum("ijab,ib->ia", kb, state.v) - jnp.einsum("ijab,jb->ia", kb, state.v)
                 + 2.0 * params.kappa * state.v)
        rhs = force + params.alpha_t * (v_fluid - state.v) - 0.5 * dt * lap_v
        dv = _implicit_solve((kb[..., 0, 0], kb[..., 0, 1], kb[..., 1, 1]), params, 0.25 * dt, rhs,
                             drag=params.mass / dt + 0.5 * params.alpha_t)
        v = state.v + dv
        r = state.r + 0.5 * dt * (state.v + v)
    return SpinnerState(r=r, v=v, phi=phi, omega=omega, t=state.t + dt, key=key)


def step(state, params, static):
    """One step of the model selected by ``static.kind``."""
    if static.kind == "rollers":
        return roller_step(state, params, static)
    return spinner_step(state, params, static)


def _moment_dirs(state):
    if isinstance(state, RollerState):
        return state.u
    return jnp.stack([jnp.cos(state.phi), jnp.sin(state.phi)], axis=-1)


# ============================================================================ rollout
def simulate(state0, params: ReducedParams, static: ReducedStatic):
    """Run ``static.n_steps`` steps from ``state0``; returns (final_state, Trajectory).

    Pure function of (state0, params): jit it with ``static`` static
    (``jax.jit(simulate, static_argnums=2)``), differentiate with respect to ``params``
    (every leaf), vmap over params and/or states. One frame is recorded every
    ``static.record_every`` steps (default: only the end). With ``static.checkpoint`` each
    record interval is rematerialised in reverse mode (memory ~ one interval). The clock after
    step k is t0 + k dt (t0 = state0.t), exact to float rounding however long the run.
    """
    every = static.every
    if static.heading_alignment and state0.vbar is None:
        state0 = state0._replace(vbar=jnp.zeros_like(state0.r))
    one_step = lambda s: step(s, params, static)
    if static.checkpoint and static.checkpoint_steps:
        # keep the Cholesky factor of the implicit step (N = 220: 0.8 MB a step, ~1 ms to
        # recompute); everything else of the step is recomputed in its backward pass
        one_step = jax.checkpoint(one_step, policy=jax.checkpoint_policies.save_only_these_names(IMPLICIT_FACTOR))

    dt = static.step_size(params.f)
    t0 = state0.t

    def interval(state, i):
        start = state

        def advance(s, j):
            # the clock is put on the step grid, t0 + k dt: summing t += dt in float32 drifted
            # by ~0.14 field period over 32,000 steps, so once-per-period frames left the
            # field's zero crossing (stroboscopic fig11)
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
    """Mean in-plane positions and velocities over the last ``n_last`` recorded frames.

    Returns (r_mean (..., N, 2) [m], v_mean (..., N, 2) [m/s]). Since each frame's v is the
    displacement over its record interval divided by its duration, v_mean is the mean
    velocity over the last n_last * record_every steps. Works on vmapped trajectories
    (leading batch axes).
    """
    if n_last < 1 or n_last > traj.t.shape[-1]:
        raise ConfigError(f"n_last: must be in 1..{traj.t.shape[-1]} recorded frames, got {n_last}")
    return jnp.mean(traj.r[..., -n_last:, :, :], axis=-3), jnp.mean(traj.v[..., -n_last:, :, :], axis=-3)


def simulate_window_average(state0, params, static, n_last: int):
    """``simulate`` then ``window_average``: (r_mean (N, 2) [m], v_mean (N, 2) [m/s])."""
    _, traj = simulate(state0, params, static)
    return window_average(traj, n_last)


simulate_jit = jax.jit(simulate, static_argnums=2)


# ============================================================================ scenes
WATER_VISCOSITY = 1.0e-3  # [Pa s]
RHO_NICKEL = 8900.0  # [kg/m^3]
RHO_WATER = 1000.0


def random_disc_positions(n, disc_radius, min_dist, seed=0, max_tries=200000):
    """n points uniformly in a disc of radius ``disc_radius`` [m], pairwise >= min_dist apart.

    Seeded rejection sampling in numpy (host side). Raises ConfigError if they do not fit.
    """
    rng = np.random.default_rng(seed)
    pts = np.zeros((0, 2))
    tries = 0
    while len(pts) < n:
        tries += 1
        if tries > max_tries:
            raise ConfigError(f"disc_radius: {n} particles {min_dist:g} m apart do not fit in a disc "
                              f"of radius {disc_radius:g} m; enlarge it")
        rr = disc_radius * math.sqrt(rng.uniform())
        th = rng.uniform(0, 2 * math.pi)
        p = np.array([rr * math.cos(th), rr * math.sin(th)])
        if len(pts) == 0 or np.min(np.sum((pts - p) ** 2, axis=1)) >= min_dist**2:
            pts = np.vstack([pts, p])
    return pts


def _random_unit(rng, n, dim):
    v = rng.normal(size=(n, dim))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def rollers_scene(n=220, *, f=40.0, h0_oe=50.0, radius_um=60.0, moment_emu=2e-5, alpha_s=0.3,
                  viscosity=WATER_VISCOSITY, alpha_t=None, alpha_r=None, kappa=None,
                  noise=0.0, disc_radius=None, seed=0, steps_per_period=40, n_sub=10,
                  n_periods=20, record_every=None, dtype=None):
    """Rollers on a flat wall in a harmonic trap, vertical AC field (paper Table II defaults).

    Lab units in (Hz, Oe, um, emu), SI out. Defaults: a = 60 um radius, m = 2e-5 emu, nickel
    (8900 kg/m^3) in water; alpha_t = 6 pi mu a, alpha_r = 8 pi mu a^3 (bulk Stokes values,
    calibration targets); kappa from the lens (R_c = 52 mm, buoyant weight) unless given;
    moments tilted randomly from the vertical (seeded), positions random without overlap in
    a disc (default radius: 12 a sqrt(n/220) * ... chosen for an area fraction ~ 0.1).
    Returns (RollerState, ReducedParams, ReducedStatic).
    """
    a = units.um_to_m(radius_um)
    m = units.emu_to_Am2(moment_emu)
    mass = float(mag.sphere_mass(a, RHO_NICKEL))
    alpha_t = 6 * math.pi * viscosity * a if alpha_t is None else alpha_t
    alpha_r = 8 * math.pi * viscosity * a**3 if alpha_r is None else alpha_r
    if kappa is None:
        kappa = float(mag.kappa_from_lens(a, RHO_NICKEL, RHO_WATER, 52e-3))
    if disc_radius is None:
        disc_radius = a * math.sqrt(n / 0.1)  # area fraction n a^2 / R^2 = 0.1
    params = make_params(alpha_s=alpha_s, alpha_t=alpha_t, alpha_r=alpha_r, f=f,
                         b0=units.oe_to_tesla(h0_oe), moment=m, radius=a, mass=mass,
                         inertia=0.4 * mass * a**2, kappa=kappa, noise=noise, dtype=dtype)
    rng = np.random.default_rng(seed + 1)
    dtype = params.f.dtype
    state = RollerState(
        r=jnp.asarray(random_disc_positions(n, disc_radius, 2.2 * a, seed), dtype),
        u=jnp.asarray(_random_unit(rng, n, 3), dtype),
        omega=jnp.zeros((n, 3), dtype), t=jnp.zeros((), dtype), key=jax.random.PRNGKey(seed))
    n_steps = n_periods * steps_per_period
    static = ReducedStatic(kind="rollers", n=n, n_steps=n_steps, steps_per_period=steps_per_period,
                           record_every=record_every or steps_per_period, n_sub=n_sub,
                           rotational_noise=bool(noise > 0))
    return state, params, static


def spinners_scene(n=200, *, f=50.0, h0_oe=25.0, radius_um=45.0, moment_emu=2e-6,
                   viscosity=WATER_VISCOSITY, alpha_t=None, alpha_r=None, kappa=0.0, noise=0.0,
                   lubrication=True, disc_radius=None, seed=0, steps_per_period=320, n_sub=10, n_periods=20,
                   record_every=None, dtype=None, initial_moments="random"):
    """2D spinners at an interface, in-plane AC field along x (paper Table I defaults).

    ``initial_moments``: "random" (default; uniform in-plane angles) or "aligned" (all along +x,
    phi = 0: the state a DC pre-alignment or the switched-on field leaves; the wires below need it).

    Table I gives a = 75-100 um as a *diameter*; default radius 45 um (90 um particles of the
    experiments). Table I's moment entry is garbled in the text ("2 x ... 200 uemu", read as
    2-200 uemu); the default is its low end, 2e-6 emu, for which the field of a neighbour at
    contact, mu0 2m/(4 pi d^3), is 0.22 of the 25 Oe drive (the rollers of Table II, 2e-5 emu
    at d = 120 um: 0.46 of 50 Oe). With 2e-5 emu it is 2.2x the drive: the moments lock into clusters and, measured
    (48 spinners, 50 Hz, 25 Oe, 150 periods), 2 % of them spin, against 99 % (mean spin 0.96
    x 2 pi f, <I> = -0.14) at 2e-6 emu.

    Resolution: 320 steps per period by default (was 40). The contacts are underdamped: the
    Stokes time M/alpha_t = 4.0 ms is a fifth of a 50 Hz period, while the steric contact
    oscillates at w = sqrt(2 k/M) ~ 2.6e3 1/s (k = 0.012 N/m at contact), i.e. w dt = 1.3 /
    0.33 / 0.16 at 40 / 160 / 320 steps per period of 50 Hz. The pair's dipole force changes
    sign as the moments turn (side by side repulsive, head to tail attractive), so contacting
    spinners rattle, and how much energy a collision keeps sets the translational speed. The
    linearly implicit Euler translation used before damped a contact oscillation by
    1/sqrt(1 + (w dt)^2) per step: a head-on collision kept 0.15 / 0.46 / 0.60 of its speed at
    40 / 160 / 320 steps per period (converged 0.80), so the ensemble speed rose with the
    resolution; the trapezoidal step now used keeps 0.57 / 0.75 / 0.79 (see ``spinner_step``;
    without the squeeze film, see below).
    Measured (48 spinners, 50 Hz, 25 Oe, periods 50-100, seeds 0-3, mean |period-mean
    velocity|, mean of the 4 seeds, seed spread +-20 %): trapezoidal 399 / 824 / 822 / 1049 /
    1031 um/s at 40 / 80 / 160 / 320 / 640 steps per period (320 with 2 sub-steps: 1063);
    the old Euler step (seeds 0-1) 307 / 342 / 752 / 963 / 1018 / 1026 at 40 ... 1280. The
    speed is therefore converged to ~5 % at 320 (the seed spread dominates), not at 40-160.
    Averaging the dipole force over the rotational sub-steps, or sub-stepping the rotation
    8x finer, changed nothing (within the seed noise); the spin rate moves less (mean
    |period-mean spin| 0.94-0.98 x 2 pi f at 40, 0.85-0.91 at 320 and 640, seeds 0-3). A
    lone pair shows the mode: two spinners at contact (50 Hz, 25 Oe) stay bound and still
    (0.3-2 um/s) with Euler at 40-160 steps per period but rattle to 1.3-2.7 x contact
    (300-430 um/s) at 320-640. (All of the above without the squeeze film.) Missing physics,
    not numerics: the converged rebound (0.81) had only the bulk drag to lose speed to; real
    colloids in water at Stokes numbers M v/(alpha_t a) ~ 0.1-1 hardly rebound (lubrication:
    no rebound below St ~ 10; Davis, Serayssol & Hinch 1986; Joseph et al. 2001). The scene
    therefore includes the normal squeeze-film pair drag (3/2) pi mu a^2 / h of the fluid's
    viscosity (``lubrication=True``, the default, sets params.lubrication = viscosity;
    ``spinner_lubrication``; ``lubrication=False`` switches it off): a head-on collision then
    keeps 0.10 / 0.087 / 0.087 of its speed at 40 / 320 / 5120 steps per period. With it the
    50 Hz ensemble is slower and its speed shows no trend with dt within the chaos/seed spread
    (45 um, seeds 0 / 1: 177 / 358, 466 / 240, 220 / 296, 495 / 338 um/s at 160 / 320 / 640 /
    1280 steps per period; spin 0.89-0.98 x 2 pi f).

    Spinners and wires (measured with the squeeze film, 320 steps per period, 48 spinners,
    100 periods, seeds 0 / 1, the quantities fig2 reports, here at the defaults (fig2 itself runs
    at the stated setting below): mean |spin|/(2 pi f), bond order <cos 2 theta>
    of pairs < 2.5 a, bonds per particle, last frame): 50 Hz 0.955 / 0.953, order 0.28 / 0.25,
    2.7 / 2.8 bonds, 470 / 240 um/s (rotating clusters); 150 Hz 0.98 / 0.99 (every particle
    spins), order 0.09 / 0.08, 3.1 / 2.6 bonds (no wires); 220 Hz 0.19 / 0.19 (rocking),
    order 0.41 / 0.85, 1.6 / 1.5 bonds, 2.6 / 2.5 mm/s (partly chains along the field; the runs
    are chaotic: a hard instead of a smooth floor of the film's gap moved seed 1 from 0.85 to
    0.52). Without the squeeze film: 50 Hz 0.86-0.91, order 0.63-0.69, 1.3-1.6 bonds; 150 Hz
    0.96-0.99, order 0.04-0.09, 2.5-2.7 bonds; 220 Hz 0.18-0.22, order 0.74-0.81, 1.1-1.3 bonds.
    ``benchmarks/spinner_dt_convergence.py`` re-measures all of these.
    A lone spinner in the uniaxial field spins (locked at one turn per period) only in a window,
    here 100-150 Hz from most starts (8 starts, 120 periods: spinning fraction 0 / 0 / 0.12 /
    0.75 / 1 / 1 / 0 at 25 / 50 / 75 / 100 / 125 / 150 / 175 Hz), the upper edge being where the
    co-rotating half of the field can no longer drive the drag, f_c = m B0/(4 pi alpha_r) =
    174 Hz (inertia: Lambda = m B0/(I w^2) = 2.0, w tau = 1.1 at 150 Hz); at 50 Hz only the
    neighbours' fields make them spin. The paper's wires at 150 Hz need f_c below 150 Hz. Within
    Table I that means the largest particles and the smallest moment: radius 50 um, 2e-6 emu,
    bulk drag gives f_c = 127 Hz (lone spinner: spinning fraction 1 / 1 / 0.75 / 1 at 25 / 50 / 75 /
    100 Hz, 0 at 125-250 Hz), but the
    ensemble then does not chain either: without the squeeze film 50 Hz spin 0.91-0.93
    (spinners), 150 Hz spin 0.19-0.20, 0.38 bonds per particle, a hot gas at 1.8-1.9 mm/s;
    200 Hz order 0.11-0.42; 250 Hz rocking (spin 0.001) but isotropic clusters (order
    0.15-0.33, 2 bonds). The squeeze film, which makes collisions nearly perfectly inelastic,
    does not cool that gas (seeds 0 / 1, 320 steps per period): 50 Hz spin 0.99 / 0.96, order
    0.46 / 0.45, 2.0 bonds (spinners); 150 Hz spin 0.20 / 0.20, 1.9 / 2.0 mm/s, 0.46 / 0.67
    bonds, order 0.45 / 0.31 (640 steps per period: 1.9 / 1.9 mm/s, 0.79 / 0.54 bonds, order
    0.07 / 0.41: converged, a gas); 200 Hz spin 0.14 / 0.19, 1.3 mm/s, order 0.06 / 0.36;
    250 Hz spin 0.001, 0.2 mm/s, order 0.15 / 0.39, 2 bonds. So the heat is not the collisions'
    elasticity: the drive feeds it through the rocking moments' dipole forces. At 150 Hz the
    moments swing widely and slip (alignment with the field axis <cos 2 phi> = 0.17 / 0.18), so
    the period-averaged dipole attraction is nearly isotropic; at 250 Hz they are locked along
    +-x (<cos 2 phi> = 0.98) but keep the random signs they start with: pairs of parallel
    moments chain head to tail along the field (bond order 0.99 / 0.97), antiparallel ones bind
    side by side (-1.00 / -0.99), and the overall order stays low (0.15 / 0.39). Half the bulk
    drag (a sphere half immersed at the interface) doubles f_c (348 Hz at 45 um, 254 Hz at 50 um), the wrong way
    (measured at 50 um, both drags halved: a lone spinner locks at 75-175 Hz, half the starts at
    200 Hz; 48 spinners at 150 Hz all spin, 1.00 x 2 pi f, order 0.07); a smaller
    radius raises it (300 Hz at 37.5 um). So no Table I setting gives wires at 150 Hz in this
    model; the defaults stay at the experiments' 90 um particles. Larger moments inside Table I
    make it worse at 320 steps per period (45 um, seed 0): 4e-6 and 8e-6 emu give a gas that
    flies apart (5-8 mm/s, < 0.5 bonds per particle at 50 and 150 Hz; their contact frequencies
    are 2-4x higher, so these runs are not resolved either). Drag:
    bulk Stokes values. Moments start at random in-plane angles (``initial_moments``), positions
    random in a disc (area fraction 0.2).

    A setting with both phases, found by a scan (a calibration: ``benchmarks/spinner_phases.py``; 48
    spinners, 100 periods, 320 steps per period, squeeze film on). Effective rotational drags alone
    do not give it: alpha_r = c x 8 pi mu a^3 with c = 1.5 / 2 / 2.5 (f_c = 116 / 87 / 69 Hz),
    random or aligned start, seeds 0 / 1: 150 Hz order 0.20-0.34 / -0.02-0.06 / -0.18-(-0.02), spin
    0.06-0.08 / <= 0.002 / <= 0.002 (640 steps per period, aligned, c = 1.5 / 2: within 0.04 of
    these); 50 Hz spin 0.93-0.96 / 0.71-0.76 / 0.33-0.38. Started aligned (c = 2), chains do form
    (order 0.84 at period 5) but then bind side by side and turn away from x (<cos 2 phi> 0.83 ->
    0.15 by period 99). Above f_c the moments rock, and the period-averaged torque that holds them
    along +-x is inertial (second-order averaging: -(m B0)^2 I sin 2 phi / (4 (I^2 w^2 +
    alpha_r^2)), zero when overdamped); relative to the neighbour's field at contact (0.22 x (m /
    2e-6 emu) of B0) it is ~2.98 / (c^2 + 1.28) at 150 Hz and 45 um, independent of m, so a larger
    drag weakens it, while f/f_c = 0.86 c (2e-6 emu / m). Measured setting: ``moment_emu=0.4e-6``
    (5x below Table I's low end as read above), ``alpha_r`` = 4 pi mu a^3 (half the bulk value: a
    sphere half immersed in a flat clean interface, rotating about its normal; alpha_t and the
    squeeze film stay bulk), ``initial_moments="aligned"``; f_c = 69 Hz (lone spinner: locked from 8
    / 8 starts at 50 Hz, rocking at 125-150 Hz). Seeds 0 / 1 / 2 / 3:

    f [Hz]   mean |spin| / (2 pi f)   bond order (last frame)    bonds per particle        speed [um/s]
    50       1.000 (all four)         0.31 / 0.41 / 0.39 / 0.35  2.04 / 1.83 / 1.83 / 2.00  30-39
    150      0.000 (all four)         0.81 / 0.95 / 0.98 / 0.89  1.46 / 1.38 / 1.38 / 1.67  70-85

    i.e. spinners (every particle locked at one turn per period, in clusters of ~2 bonds) at 50 Hz
    and chains along the field at 150 Hz (moments locked along +x, <cos 2 phi> = 1.00). 640 steps
    per period, seeds 0 / 1: 150 Hz order 0.81 / 0.95, 50 Hz spin 1.000, bonds 2.04 / 1.92. From a
    random start the 150 Hz moments lock along +-x with their initial signs: parallel chains bound
    side by side to antiparallel ones, order 0.18 / 0.31. Halving every drag (viscosity mu/2)
    instead of alpha_r alone: 150 Hz order 0.68 / 0.98 / 0.84 / 0.90. ``m = 0.8e-6`` emu with bulk
    drags (f_c = 69 Hz, aligned): 150 Hz order 0.69 / 0.90, 50 Hz spin 0.86 / 0.91; ``0.3e-6`` with
    alpha_r halved: 50 Hz spin 0.41 / 0.40 (no spinners).
    """
    if initial_moments not in ("random", "aligned"):
        raise ConfigError(f"initial_moments: {initial_moments!r}; allowed: random, aligned")
    a = units.um_to_m(radius_um)
    m = units.emu_to_Am2(moment_emu)
    mass = float(mag.sphere_mass(a, RHO_NICKEL))
    alpha_t = 6 * math.pi * viscosity * a if alpha_t is None else alpha_t
    alpha_r = 8 * math.pi * viscosity * a**3 if alpha_r is None else alpha_r
    if disc_radius is None:
        disc_radius = a * math.sqrt(n / 0.2)
    params = make_params(alpha_s=0.0, alpha_t=alpha_t, alpha_r=alpha_r, f=f,
                         b0=units.oe_to_tesla(h0_oe), moment=m, radius=a, mass=mass,
                         inertia=0.4 * mass * a**2, kappa=kappa, noise=noise,
                         lubrication=viscosity if lubrication else 0.0, dtype=dtype)
    rng = np.random.default_rng(seed + 1)
    dtype = params.f.dtype
    state = SpinnerState(
        r=jnp.asarray(random_disc_positions(n, disc_radius, 2.2 * a, seed), dtype),
        v=jnp.zeros((n, 2), dtype),
        phi=jnp.asarray(rng.uniform(0, 2 * np.pi, n) if initial_moments == "random" else np.zeros(n), dtype),
        omega=jnp.zeros((n,), dtype), t=jnp.zeros((), dtype), key=jax.random.PRNGKey(seed))
    static = ReducedStatic(kind="spinners", n=n, n_steps=n_periods * steps_per_period,
                           steps_per_period=steps_per_period,
                           record_every=record_every or steps_per_period, n_sub=n_sub,
                           rotational_noise=bool(noise > 0))
    return state, params, static
