"""jaxsph.schema: the one validator behind every TOML file (types, units, bounds, messages)."""

import math

import pytest

from jaxsph import schema as S
from jaxsph.errors import ConfigError

MODEL = S.Table("model", (
    S.Key("n", "int", 32, "rollers", low=1),
    S.Key("radius", "length", 60e-6, "roller radius", low=0.0, open_low=True),
    S.Key("H0", "field", S.REQUIRED, "field amplitude", low=0.0),
    S.Key("kind", "choice", "rollers", choices=("rollers", "spinners")),
    S.Key("f", "floats", [40.0], "grid of frequencies", low=0.0, open_low=True, unit="Hz"),
    S.Key("r_max", "float", math.inf, high=math.inf),
), required=True)


def test_quantities_read_to_si_with_units_or_bare_numbers():
    out = S.check_table(MODEL, {"radius": "60 um", "H0": 50})
    assert out["radius"] == pytest.approx(60e-6)
    assert out["H0"] == pytest.approx(50e-4)  # a bare field is in Oe; fields are read as B [T]
    assert S.check_table(MODEL, {"radius": 6e-5, "H0": "5 mT"})["H0"] == pytest.approx(5e-3)
    assert S.check_table(MODEL, {"H0": {"value": 50, "unit": "Oe"}})["H0"] == pytest.approx(5e-3)
    assert out["n"] == 32 and out["kind"] == "rollers" and out["r_max"] == math.inf


@pytest.mark.parametrize("given, message", [
    ({"H0": 50, "n": 0}, "model.n: must be >= 1, got 0"),
    ({"H0": 50, "n": 2.0}, "model.n: must be an integer, got float 2.0"),
    ({"H0": 50, "n": True}, "model.n: must be an integer, got boolean True"),
    ({"H0": 50, "radius": 0}, "model.radius: must be > 0 m, got 0.0"),
    ({"H0": 50, "radius": "60 furlongs"}, "model.radius: unknown length unit 'furlongs'"),
    ({"H0": 50, "radius": True}, "model.radius: must be a length"),
    ({}, "model.H0: missing required key (field"),
    ({"H0": 50, "kind": "wires"}, "model.kind: must be one of 'rollers', 'spinners', got 'wires'"),
    ({"H0": 50, "f": []}, "model.f: must be a non-empty array of floats"),
    ({"H0": 50, "f": [10, -1]}, "model.f[1]: must be > 0 Hz, got -1.0"),
    ({"H0": 50, "r_max": float("nan")}, "model.r_max: must be finite"),
    ({"H0": 50, "radius_um": 60.0}, "model.radius_um: unknown key; allowed: n, radius, H0, kind, f, r_max"),
])
def test_each_problem_is_one_line_naming_the_key(given, message):
    with pytest.raises(ConfigError) as err:
        S.check_table(MODEL, given)
    text = str(err.value)
    assert message in text and "\n" not in text


def test_renamed_keys_point_to_the_new_name():
    with pytest.raises(ConfigError, match=r"model.radius_um: renamed to model.radius \(length"):
        S.check_table(MODEL, {"radius_um": 60.0}, renamed={"radius_um": "radius"})


def test_document_tables_required_unknown_and_open():
    scene = S.Table("scene", open=True, required=True)
    out = S.check_document({"model": {"H0": 50}, "scene": {"name": "x", "n": 3}}, [MODEL, scene],
                           top_keys=[S.Key("name", "str", "campaign")])
    assert out["scene"] == {"name": "x", "n": 3} and out["name"] == "campaign"
    with pytest.raises(ConfigError, match=r"^extra: unknown table; allowed: name, model, scene$"):
        S.check_document({"model": {"H0": 1}, "scene": {}, "extra": {}}, [MODEL, scene],
                         top_keys=[S.Key("name", "str", "c")])
    with pytest.raises(ConfigError, match=r"^scene: missing required table \[scene\]$"):
        S.check_document({"model": {"H0": 1}}, [MODEL, scene])
    with pytest.raises(ConfigError, match=r"^model: must be a table \[model\], got integer$"):
        S.check_document({"model": 3, "scene": {}}, [MODEL, scene])


@pytest.mark.parametrize("setup, message", [
    (lambda p: None, "config file not found"),
    (lambda p: p.mkdir(), "is a directory"),
    (lambda p: p.write_text("  \n"), "the file is empty"),
    (lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe"), "not a text file"),
    (lambda p: p.write_text("[scene\nname = 1"), "malformed TOML"),
])
def test_read_toml_names_what_is_wrong_with_the_file(tmp_path, setup, message):
    p = tmp_path / "x.toml"
    setup(p)
    with pytest.raises(ConfigError, match=message) as err:
        S.read_toml(p, "config")
    assert "\n" not in str(err.value)


def test_read_toml_special_file():
    with pytest.raises(ConfigError, match="not a regular file"):
        S.read_toml("/dev/null", "campaign")


def test_reference_lists_every_key_with_bounds_and_default():
    md = S.reference_markdown([("Example", "An example file.", [MODEL], [S.Key("name", "str", "c", "its name")])])
    assert "## Example" in md and "### `[model]` (required)" in md
    row = next(line for line in md.splitlines() if line.startswith("| `radius`"))
    assert '"60 um"' in row and "> 0" in row and "6e-05" in row
    assert "| `H0` |" in md and "required" in md.split("| `H0` |")[1].splitlines()[0]


def test_accepted_strings_bounds_and_missing_key_summary():
    dt = S.Key("dt", "float", "auto", "time step", low=0.0, open_low=True, unit="s", accept=("auto",))
    assert dt.check("time.dt", "auto") == "auto" and dt.check("time.dt", 1) == 1.0
    with pytest.raises(ConfigError, match=r"^time.dt: must be number or \"auto\", got string 'fast'$"):
        dt.check("time.dt", "fast")
    with pytest.raises(ConfigError, match=r"^time.dt: must be > 0 s, got -1.0$"):
        dt.check("time.dt", -1.0)
    phi = S.Key("phi_R", "float", None, low=-1.0, high=1.0)
    with pytest.raises(ConfigError, match=r"^data.phi_R: must be >= -1 and <= 1, got 1.5$"):
        phi.check("data.phi_R", 1.5)
    time = S.Table("time", (S.Key("t_end", "float", S.REQUIRED, "simulated end time", low=0.0,
                                  open_low=True, unit="s"),))
    with pytest.raises(ConfigError, match=r"^time.t_end: missing required key \(number > 0 s; simulated end time\)$"):
        S.check_table(time, {})


def test_unknown_key_scope_and_renamed_through_a_document():
    track = S.Table("model", (S.Key("lam", "float", 2.0),), scope=" for data.kind = 'track'")
    with pytest.raises(ConfigError, match=r"^model.n: unknown key for data.kind = 'track'; allowed: lam$"):
        S.check_table(track, {"n": 4})
    with pytest.raises(ConfigError, match=r"^model.h0_oe: renamed to model.H0 \(field"):
        S.check_document({"model": {"h0_oe": 50.0}}, [MODEL], renamed={"model": {"h0_oe": "H0"}})


def test_infinite_bound_quantity_and_default_shown_in_its_unit():
    r_max = S.Key("r_max", "length", math.inf, low=0.0, high=math.inf)
    assert r_max.check("data.r_max", math.inf) == math.inf and r_max.check("data.r_max", "2 mm") == pytest.approx(2e-3)
    md = S.reference_markdown([("E", "e", [S.Table("model", (S.Key("H0", "field", 5e-3, "amplitude"),))], ())])
    assert '`"50 Oe"`' in md


def test_committed_reference_is_the_generated_one():
    """docs/config_reference.md is ``python -m jaxsph.schema`` output: regenerate it after
    changing a declaration (or a scene builder's signature)."""
    from pathlib import Path

    committed = (Path(__file__).resolve().parents[2] / S.REFERENCE_PATH).read_text(encoding="utf-8")
    assert committed == S.config_reference(), "regenerate: python -m jaxsph.schema > docs/config_reference.md"
