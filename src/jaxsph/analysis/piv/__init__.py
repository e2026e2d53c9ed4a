"""PIV input in SI units (m, m/s, s): readers for the files experimentalists have.

  field    PIVField, RadialProfile, Calibration, units, time_average, flip_y, stack_frames
  series   read_field: a file, a glob or a list, format detected, y axis turned up
  openpiv  OpenPIV tools.save text        pivlab   PIVlab ASCII, .mat export and session
  mat      .mat files (PIVlab, MatPIV)    davis    DaVis text, CSV and .vc7 (lvpyio)
  tecplot  Tecplot ASCII .dat zones       text     generic tables, read_profile / write_profile
  hdf5     read_hdf5 / write_hdf5 (jaxsph PIV layout)
  profile  centre_from_file, field_profiles (V_theta, V_r about a centre, spread over frames)
  cli      jaxsph piv inspect / profile

Validity, one policy for every format: invalid vectors (masked, flagged, disabled, NaN) are
NaN with mask False and stay out of fits; vectors the tool interpolated or replaced are
excluded unless ``accept_interpolated=True``. Malformed input raises
``jaxsph.errors.InputError`` with one line naming the file, the culprit and what is allowed.
docs/piv.md describes each format.
"""

from __future__ import annotations

from jaxsph.analysis.piv.davis import read_davis_text, read_vc7
from jaxsph.analysis.piv.field import (LENGTH_UNITS, TIME_UNITS, VELOCITY_UNITS, Calibration, PIVField, RadialProfile,
                                       flip_y, length_factor, stack_frames, time_average, time_factor,
                                       velocity_factor)
from jaxsph.analysis.piv.hdf5 import HDF5_FORMAT, HDF5_VERSION, read_hdf5, write_hdf5
from jaxsph.analysis.piv.mat import read_mat
from jaxsph.analysis.piv.openpiv import read_openpiv
from jaxsph.analysis.piv.pivlab import read_pivlab_ascii
from jaxsph.analysis.piv.series import FORMATS, Y_AXES, detect_format, expand_paths, natural_key, read_field
from jaxsph.analysis.piv.tecplot import read_tecplot
from jaxsph.analysis.piv.text import read_profile, read_text, write_profile

__all__ = [
    "PIVField", "RadialProfile", "Calibration", "read_field", "read_text", "read_openpiv",
    "read_pivlab_ascii", "read_mat", "read_davis_text", "read_vc7", "read_tecplot", "read_hdf5",
    "write_hdf5", "read_profile", "write_profile", "time_average", "flip_y", "stack_frames",
    "detect_format", "expand_paths", "natural_key", "FORMATS", "Y_AXES", "LENGTH_UNITS",
    "VELOCITY_UNITS", "TIME_UNITS", "HDF5_FORMAT", "HDF5_VERSION", "length_factor",
    "velocity_factor", "time_factor",
]
