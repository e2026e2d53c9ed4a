"""jaxsph: differentiable SPH simulator of magnetic colloidal spinners and rollers.

Where the physics lives:
  kernels.py     SPH smoothing kernels (cubic, quintic, Wendland C2; 2D and 3D)
  fluid.py       WCSPH terms: Tait equation of state, continuity, pressure and viscous forces
  boundaries.py  no-slip wall particles (Adami, Hu & Adams 2012 generalized wall condition)
  neighbors.py   jax-md neighbour lists with a Verlet skin, our cell-search rebuild; overflow
  integrate.py   one time step (kick-drift-kick) and lax.scan rollouts in chunks
  timestep.py    acoustic / viscous / body-force time-step limits
  state.py       pytrees: Particles, SimState, Params (differentiable) and Static (hashable)
  scenes/        builders for validation cases and paper scenes
  allocator.py   glibc malloc settings applied on import (XLA's per-step CPU buffers; 1.2-1.4x for colloid runs)
"""

from jaxsph.allocator import tune_malloc as _tune_malloc

__version__ = "0.1.0"
_tune_malloc()
