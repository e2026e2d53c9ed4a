"""jaxsph: a differentiable JAX simulator of magnetic colloidal spinners and rollers.

Two models share the magnetics and the scene geometry:

* the **full model** -- weakly compressible SPH fluid (``jaxsph.sph``) two-way coupled to
  rigid magnetic colloids (``jaxsph.colloids``);
* the **reduced model** -- drag-equivalent rollers and spinners (``jaxsph.reduced``), what
  ``jaxsph.calibration`` fits to PIV data and ``jaxsph.sweep`` maps over (f, H0).

Subpackages and modules (each is imported on first use, so ``import jaxsph`` is cheap and
changes no process state; see ``jaxsph.process`` for the settings the command applies):

  sph/          state pytrees, kernels, WCSPH terms, walls, neighbour lists, integrator, time step
  colloids/     magnetic dipoles, rigid bodies, wall contact, Stokes flow above a wall
  reduced/      the drag-equivalent model of rollers and spinners
  scenes/       builders of validation cases and paper scenes
  analysis/     observables, PIV fields and profiles, the observation operator, run analysis
  calibration   fitting model parameters to PIV data with optax
  sweep         vmapped (f, H0) sweeps of the reduced model
  validation/   validation cases against analytic or published references
  reproduce     the paper's figures, with a report
  config, io, driver, cli, units, errors, process
"""

import importlib as _importlib

__version__ = "0.1.0"

_SUBMODULES = ("analysis", "calibration", "cli", "colloids", "config", "driver", "errors", "io", "process",
               "reduced", "reproduce", "scenes", "sph", "sweep", "units", "validation")

__all__ = ["__version__", *_SUBMODULES]


def __getattr__(name):
    if name in _SUBMODULES:
        return _importlib.import_module(f"jaxsph.{name}")
    raise AttributeError(f"module 'jaxsph' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
