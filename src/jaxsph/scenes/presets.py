"""Stated settings of the paper scenes: frozen keyword sets for the scene builders.

Each preset is a frozen dataclass whose fields are keyword arguments of a scene builder.
``preset.kwargs()`` (or ``dict(preset)``: a preset iterates as (keyword, value) pairs) gives
them as a dict; ``dataclasses.replace(preset, omega_tau=6.0)`` changes one; a field that is a
``WallModel`` is passed as it is (``wall=``), changed with ``preset.with_wall(wall_friction=1.24)``.
Example::

    from jaxsph.scenes import presets, roller_cases
    scene = roller_cases.single_roller(n_radius=3, **presets.FULL_ROLLER.kwargs())

These are calibrations, not predictions: each docstring says what a value was set for.
"""

from __future__ import annotations

import dataclasses

from jaxsph.scenes.wall_model import WallModel


class _Preset:
    """Mixin: a frozen dataclass of scene keywords that iterates as (keyword, value) pairs."""

    def kwargs(self) -> dict:
        """The fields as a dict of scene-builder keywords, in declaration order."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def __iter__(self):
        return iter(self.kwargs().items())


@dataclasses.dataclass(frozen=True)
class FullRollerSetting(_Preset):
    """Full SPH model, lone roller on the bottom wall: keywords of ``roller_cases.single_roller``.

    The setting of ``jaxsph reproduce fig4, fig8, fig9`` (nondimensional units a = rho0 = nu = 1).

    ``wall`` (a ``scenes.wall_model.WallModel``):

    * ``wall_friction`` zeta = 0.94: contact friction with the substrate (``colloids.contact``,
      3.), set for a slip V/(omega a) of 0.275 at 3 SPH spacings per radius by solving
      (f_tr + zeta) / (f_tt + zeta) = 0.275 with the SPH model's own wall resistances,
      f_tt = 3.47 and f_tr = 0.078 f_tt (from ``scenes.roller_cases.wall_rolling`` runs and the
      smooth lone roller's slip). Checked by ``jaxsph reproduce fig8 --scale paper``.
    * ``friction_load_max`` = 1.0: the friction's load factor is capped at the rest load, so a
      downward SPH force cannot raise the friction.
    * ``pressure_closure`` = True: the pressure's share over the wall gap, where no SPH fluid
      particle fits, is not read as a push into the wall (``colloids.rigid``).
    * ``conserve_volume`` = True and ``background_pressure`` = 0.0065 (x rho0 c0^2): the fluid
      volume is held fixed (``sph.fluid.conserve_volume``) and the background pressure is
      stated instead of drifting with the continuity equation's volume error; 0.65 % lies in
      the 0.4-0.8 % that drift went through (``experiments/rollers/roller_vertical_force.py``).

    The drive and geometry:

    * ``pair`` = True: two rollers turned 180 deg about z, so the periodic cell carries no net
      belt flow; ``heading`` = 0 deg: they roll along x on lanes 5 a apart.
    * ``box_z`` = 5.0: the lid 5 a above the wall.
    * ``omega_tau`` = 4.0, ``lam`` = 2.0: the drive, w tau and Lambda = m B0 / (I w^2); at w tau
      = 3 the friction's extra rotational drag makes Lambda = 2 lose the field.

    Background and numbers: docs/notes/2026-12-24-full-model-roller-setting.md.
    """

    wall: WallModel = WallModel(wall_friction=0.94, friction_load_max=1.0, pressure_closure=True,
                                conserve_volume=True, background_pressure=0.0065)
    pair: bool = True
    box_z: float = 5.0
    heading: float = 0.0
    omega_tau: float = 4.0
    lam: float = 2.0

    def with_wall(self, **changes) -> "FullRollerSetting":
        """The setting with some ``wall`` fields changed (``dataclasses.replace`` of the WallModel)."""
        return dataclasses.replace(self, wall=dataclasses.replace(self.wall, **changes))


@dataclasses.dataclass(frozen=True)
class SpinnerSetting(_Preset):
    """Reduced spinners of ``jaxsph reproduce fig2`` (spinners at 50 Hz, wires at 150 Hz, 25 Oe).

    * ``moment_emu`` = 0.4e-6 emu (Table I's low end is 2e-6);
    * ``alpha_r_factor`` = 0.5: the rotational drag of a sphere half immersed in a flat clean
      interface, half the bulk 8 pi mu a^3 (not a ``reduced.spinners_scene`` keyword: the
      reproduce runner multiplies the scene's alpha_r by it);
    * ``initial_moments`` = "aligned": all moments start along +x (as after a DC pre-alignment).

    Chosen by a scan of the reduced model (48 spinners, 100 periods, seeds 0-3) so that both
    phases appear; at the Table I defaults the 150 Hz particles spin and form no wires.
    """

    moment_emu: float = 0.4e-6
    alpha_r_factor: float = 0.5
    initial_moments: str = "aligned"


FULL_ROLLER = FullRollerSetting()
SPINNERS_FIG2 = SpinnerSetting()

__all__ = ["FULL_ROLLER", "FullRollerSetting", "SPINNERS_FIG2", "SpinnerSetting"]
