"""The weakly compressible SPH fluid.

  state       pytrees: Particles, SimState, Params (differentiable leaves), Static (hashable)
  kernels     smoothing kernels (cubic spline, quintic, Wendland C2) in 2D and 3D
  fluid       Tait equation of state, continuity, pressure and viscous (Morris) forces
  boundaries  no-slip wall particles (generalized wall condition)
  neighbors   jax-md neighbour lists with a Verlet skin; overflow checks between chunks
  integrate   one kick-drift-kick step and lax.scan rollouts in chunks
  timestep    acoustic, viscous and body-force time-step limits
"""

from jaxsph.sph import boundaries, fluid, integrate, kernels, neighbors, state, timestep

__all__ = ["boundaries", "fluid", "integrate", "kernels", "neighbors", "state", "timestep"]
