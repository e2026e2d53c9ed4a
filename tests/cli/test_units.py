"""Unit conversions and lab-unit config parsing."""

import math

import pytest

from jaxsph import units
from jaxsph.errors import ConfigError


def test_constants():
    assert units.oe_to_tesla(50.0) == pytest.approx(5e-3, rel=1e-12)
    assert units.oe_to_A_per_m(1.0) == pytest.approx(79.5774715, rel=1e-8)
    # B = mu0 H: 1 Oe as H in A/m times mu0 is 1e-4 T
    assert units.MU0 * units.oe_to_A_per_m(1.0) == pytest.approx(1e-4, rel=1e-12)
    assert units.emu_to_Am2(2e-5) == pytest.approx(2e-8, rel=1e-12)
    assert units.Am2_to_emu(units.emu_to_Am2(3.3)) == pytest.approx(3.3)
    assert units.tesla_to_oe(units.oe_to_tesla(75.0)) == pytest.approx(75.0)
    assert units.um_to_m(60.0) == pytest.approx(6e-5)
    assert units.mm_per_s_to_m_per_s(5.0) == pytest.approx(5e-3)
    assert units.hz_to_rad_per_s(40.0) == pytest.approx(2 * math.pi * 40.0)


@pytest.mark.parametrize("q", [{"value": 50, "unit": "Oe"}, (50, "Oe"), "50 Oe", "5 mT"])
def test_parse_field_forms(q):
    assert units.parse_quantity(q, "field", "H0") == pytest.approx(5e-3, rel=1e-12)


def test_parse_other_kinds():
    assert units.parse_quantity("60 um", "length") == pytest.approx(6e-5)
    assert units.parse_quantity("2e-5 emu", "moment") == pytest.approx(2e-8)
    assert units.parse_quantity((5, "mm/s"), "speed") == pytest.approx(5e-3)


def test_unknown_unit_is_one_line_and_lists_allowed():
    with pytest.raises(ConfigError) as e:
        units.parse_quantity("50 gauss", "field", "scene.H0")
    msg = str(e.value)
    assert "\n" not in msg and "scene.H0" in msg and "'gauss'" in msg and "Oe" in msg and "mT" in msg


@pytest.mark.parametrize("bad", ["fifty Oe", "50", {"value": 1}, 3.0, ("x", "Oe"), "inf Oe"])
def test_malformed_quantities(bad):
    with pytest.raises(ConfigError):
        units.parse_quantity(bad, "field", "H0")


def test_unknown_kind():
    with pytest.raises(ConfigError, match="allowed"):
        units.parse_quantity("1 m", "colour")
