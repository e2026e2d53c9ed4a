"""From simulations and measurements to numbers.

  observables  order parameters, correlations, spectra, stroboscopic bands
  piv          PIV fields and profiles: readers and time averages
  observe      the observation operator: a rollout seen as a PIV field or a radial velocity profile
  ensemble     analysis of a full-model roller-ensemble run's output
"""

from jaxsph.analysis import ensemble, observables, observe, piv

__all__ = ["ensemble", "observables", "observe", "piv"]
