"""Magnetic colloids in the SPH fluid.

  magnetics   dipole fields, forces and torques, the AC drive, steric repulsion, confinement
  rigid       rigid clusters of SPH particles two-way coupled to the fluid
  contact     the wall contact and unresolved-film lubrication of rollers
  wall_flow   Stokes flow of point forces and torques above a no-slip wall (Blake images)
"""

from jaxsph.colloids import contact, magnetics, rigid, wall_flow

__all__ = ["contact", "magnetics", "rigid", "wall_flow"]
