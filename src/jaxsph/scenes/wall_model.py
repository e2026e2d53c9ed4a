"""The wall, contact and closure settings of a roller scene, as one typed value.

``WallModel()`` is the smooth sphere on a plain wall: no contact friction, the default
unresolved-gap film, no lid contact, no pressure closure, the fluid volume free to drift, no
background pressure. The roller builders of ``scenes.roller_cases`` take it as ``wall=``; a run
config gives it as the sub-table ``[scene.wall]`` (``jaxsph.config``). Example::

    from jaxsph.scenes import roller_cases
    from jaxsph.scenes.wall_model import WallModel
    sc = roller_cases.single_roller(wall=WallModel(wall_friction=0.94, friction_load_max=1.0))

Fields:

* ``lubrication``, ``h_res``: the unresolved-gap model of ``colloids.contact`` ('film' by
  default, up to h_res = a; 'stokes'; 'off' or False); h_res in units of a (0: the model's
  default, ``contact.FILM_H_RES`` / ``contact.STOKES_H_RES``).
* ``wall_friction``: zeta of the optional contact friction (``contact``, 3.; 0 = off), load
  factor 1 at the rest (or held) height; ``contact.friction_for_slip`` gives a first guess for
  a wanted slip. ``friction_load_max``: the cap of its load factor (None = no cap, else >= 1).
* ``lid_contact``: the lid pushes colloids back with the wall's contact law
  (``contact.Wall.z_top``).
* ``pressure_closure``: drop the roller's response to the uniform part of the fluid pressure
  (``rigid``, "Pressure closure").
* ``conserve_volume``: hold the fluid's SPH volume sum m / rho fixed each step
  (``fluid.conserve_volume``; the box is closed by wall and lid).
* ``background_pressure``: constant added to the Tait pressure, in units of rho0 c0^2 (>= 0).

Each value is checked when the ``WallModel`` is made, with the one-line ``ConfigError`` of the
scene options, named by the config key (``scene.wall.h_res = ...``; the friction values as
``contact.make_wall`` names them, ``contact wall friction = ...``).
"""

from __future__ import annotations

import dataclasses
import math

from jaxsph.errors import ConfigError

def _number(x):
    try:
        return None if isinstance(x, bool) else float(x)
    except (TypeError, ValueError):
        return None


@dataclasses.dataclass(frozen=True)
class WallModel:
    """Wall, contact and closure settings of a roller scene (module docstring); defaults: the smooth sphere."""

    lubrication: str = "film"
    h_res: float = 0.0
    wall_friction: float = 0.0
    friction_load_max: float | None = None
    lid_contact: bool = False
    pressure_closure: bool = False
    conserve_volume: bool = False
    background_pressure: float = 0.0

    def __post_init__(self):
        from jaxsph.colloids import contact
        from jaxsph.scenes.fluid_cases import _choice, _flag, _nonneg

        _choice("wall.lubrication", self.model, list(contact.LUBRICATION_MODELS))
        _nonneg("wall.h_res", self.h_res)
        if self.model == "stokes" and self.h_res > contact.STOKES_GAP_MAX:
            raise ConfigError(f"scene.wall.h_res = {self.h_res!r}: the stokes model is tabulated up to "
                              f"h_res = {contact.STOKES_GAP_MAX} a")
        zeta = _number(self.wall_friction)
        if zeta is None or not (math.isfinite(zeta) and zeta >= 0):
            raise ConfigError(f"contact wall friction = {self.wall_friction!r}: the friction coefficient zeta must "
                              "be a finite number >= 0 (0 = no contact friction)")
        cap = self.friction_load_max
        if cap is not None and (_number(cap) is None or not (math.isfinite(_number(cap)) and _number(cap) >= 1.0)):
            raise ConfigError(f"contact wall friction_load_max = {cap!r}: the largest load factor of the "
                              "contact friction must be a finite number >= 1 (1 = never above the rest load), or None")
        _flag("wall.lid_contact", self.lid_contact)
        _flag("wall.pressure_closure", self.pressure_closure), _flag("wall.conserve_volume", self.conserve_volume)
        _nonneg("wall.background_pressure", self.background_pressure)

    @property
    def model(self) -> str:
        """The gap model's name: lubrication with True / False read as 'film' / 'off'."""
        if isinstance(self.lubrication, bool):
            return "film" if self.lubrication else "off"
        return self.lubrication

    def kwargs(self) -> dict:
        """The fields as a dict, in declaration order."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


__all__ = ["WallModel"]
