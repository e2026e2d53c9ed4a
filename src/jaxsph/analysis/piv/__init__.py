"""PIV input in SI units (m, m/s, s): readers for the files experimentalists have.

  field  PIVField, RadialProfile, Calibration, units, time_average
  text   read_text (OpenPIV, PIVlab ASCII, CSV), read_profile / write_profile
  mat    read_mat (PIVlab, MatPIV .mat, v5 and v7.3)
  hdf5   read_hdf5 / write_hdf5 (jaxsph PIV layout)

``read_field`` picks the reader by extension. Malformed input raises
``jaxsph.errors.InputError`` with one line naming the file, the culprit and what is allowed.
"""

from __future__ import annotations

from pathlib import Path

from jaxsph.analysis.piv.field import (LENGTH_UNITS, TIME_UNITS, VELOCITY_UNITS, Calibration, PIVField, RadialProfile,
                                       length_factor, time_average, time_factor, velocity_factor)
from jaxsph.analysis.piv.hdf5 import HDF5_FORMAT, HDF5_VERSION, read_hdf5, write_hdf5
from jaxsph.analysis.piv.mat import read_mat
from jaxsph.analysis.piv.text import read_profile, read_text, write_profile

__all__ = [
    "PIVField", "RadialProfile", "Calibration", "read_text", "read_mat", "read_hdf5",
    "write_hdf5", "read_profile", "write_profile", "read_field", "time_average",
    "LENGTH_UNITS", "VELOCITY_UNITS", "TIME_UNITS",
]


def read_field(path, **kwargs) -> PIVField:
    """Read a PIV field choosing the reader by extension (.mat, .h5/.hdf5, else text)."""
    ext = Path(path).suffix.lower()
    if ext == ".mat":
        return read_mat(path, **kwargs)
    if ext in (".h5", ".hdf5"):
        return read_hdf5(path, **kwargs)
    return read_text(path, **kwargs)
