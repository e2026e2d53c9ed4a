"""Run-config validation: every malformed config is refused with one line naming the key.

The bad configs go through the real command (``jaxsph.cli.main(["run", ...])``) and must
exit with status 2 and a single stderr line that names the culprit.
"""

import json
import tomllib
from typing import Literal

import pytest

from jaxsph import cli
from jaxsph.config import parse_config, scene_schema, to_toml
from jaxsph.errors import ConfigError
from jaxsph.scenes import REGISTRY

GOOD = """
[scene]
name = "taylor_green"
n = 16
[time]
t_end = 0.01
[output]
snapshot_every = 10
checkpoint_every = 20
"""


def run_cli(argv):
    return cli.main(argv)


def _edit(text, old, new):
    assert old in text
    return text.replace(old, new)


BAD = [
    # (id, config text, what the one-line message must contain)
    ("unknown-table", GOOD + "[solver]\nfoo = 1\n", "solver"),
    ("unknown-scene-key", _edit(GOOD, "n = 16", "n = 16\nwibble = 3"), "scene.wibble"),
    ("int-given-float", _edit(GOOD, "n = 16", "n = 16.0"), "scene.n"),
    ("bool-given-int", _edit(GOOD, "n = 16", "n = true"), "scene.n"),
    ("string-given-float", _edit(GOOD, "t_end = 0.01", 't_end = "0.01"'), "time.t_end"),
    ("negative-t_end", _edit(GOOD, "t_end = 0.01", "t_end = -1.0"), "time.t_end"),
    ("negative-dt", _edit(GOOD, "t_end = 0.01", "t_end = 0.01\ndt = -1e-4"), "time.dt"),
    ("zero-snapshot_every", _edit(GOOD, "snapshot_every = 10", "snapshot_every = 0"), "output.snapshot_every"),
    ("checkpoint-not-multiple", _edit(GOOD, "checkpoint_every = 20", "checkpoint_every = 25"),
     "output.checkpoint_every"),
    ("unknown-scene", _edit(GOOD, 'name = "taylor_green"', 'name = "taylor_grene"'), "scene.name"),
    ("missing-t_end", _edit(GOOD, "t_end = 0.01", ""), "time.t_end"),
    ("missing-scene-name", _edit(GOOD, 'name = "taylor_green"', ""), "scene.name"),
    ("missing-time-table", GOOD.split("[time]")[0], "time"),
    ("unknown-time-key", _edit(GOOD, "t_end = 0.01", "t_end = 0.01\ntend = 1.0"), "time.tend"),
    ("malformed-toml", _edit(GOOD, "n = 16", "n = = 16"), "malformed TOML"),
    ("unphysical-scene-value", _edit(GOOD, "n = 16", "n = 16\nre = -5.0"), "scene.re"),
    ("force_dt-without-dt", _edit(GOOD, "t_end = 0.01", "t_end = 0.01\nforce_dt = true"), "time.force_dt"),
    ("dt-above-stability-limit", _edit(GOOD, "t_end = 0.01", "t_end = 0.01\ndt = 0.005"), "time.dt"),
    ("dt-unknown-string", _edit(GOOD, "t_end = 0.01", "t_end = 0.01\ndt = 'fast'"),
     "time.dt: must be number or \"auto\", got string 'fast'"),
    ("dt-longer-than-t_end", _edit(GOOD, "t_end = 0.01", "t_end = 0.01\ndt = 0.5"), "time.dt"),
    ("checkpoint-zero", _edit(GOOD, "checkpoint_every = 20", "checkpoint_every = 0"), "output.checkpoint_every"),
    ("scene-not-a-table", 'scene = "taylor_green"\n[time]\nt_end = 0.01\n', "scene: must be a table"),
    ("empty-file", "", "the file is empty"),
]


@pytest.mark.parametrize("text,culprit", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_config_one_line_exit_2(tmp_path, capsys, text, culprit):
    cfg = tmp_path / "cfg.toml"
    cfg.write_text(text)
    out = tmp_path / "out.h5"
    rc = run_cli(["run", str(cfg), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1, err
    assert culprit in lines[0], lines[0]
    assert not out.exists() and not (tmp_path / "out.h5.partial").exists()


def test_missing_config_file(tmp_path, capsys):
    rc = run_cli(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o.h5")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "nope.toml" in err[0]


@pytest.mark.parametrize("setup, message", [
    (lambda p: p.mkdir(), "is a directory"),
    (lambda p: p.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe"), "not a text file"),
])
def test_unreadable_config_file_one_line_exit_2(tmp_path, capsys, setup, message):
    cfg = tmp_path / "cfg.toml"
    setup(cfg)
    rc = run_cli(["run", str(cfg), "--out", str(tmp_path / "o.h5"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and message in err[0], err


def test_resolved_config_fills_defaults_and_round_trips():
    cfg = parse_config(GOOD)
    res = cfg.resolved
    assert set(res) == {"scene", "time", "output"}
    # every builder argument is present, with the builder's default where not given
    schema = scene_schema(REGISTRY["taylor_green"])
    assert set(res["scene"]) == {"name", *schema}
    assert res["scene"]["n"] == 16 and res["scene"]["re"] == schema["re"][1]
    assert res["time"] == {"t_end": 0.01, "dt": "auto", "force_dt": False}
    # TOML and JSON serialisations load back to the same config
    assert parse_config(cfg.to_toml()).resolved == res
    assert json.loads(cfg.to_json()) == res
    assert tomllib.loads(cfg.to_toml()) == res


def test_ints_accepted_for_floats_and_kept_as_floats():
    cfg = parse_config(_edit(GOOD, "t_end = 0.01", "t_end = 1"))
    assert cfg.t_end == 1.0 and isinstance(cfg.t_end, float)
    cfg = parse_config(_edit(GOOD, "n = 16", "n = 16\nre = 50"))
    assert isinstance(cfg.resolved["scene"]["re"], float)


def test_checkpoint_default_is_multiple_of_snapshot():
    cfg = parse_config(_edit(GOOD, "checkpoint_every = 20", ""))
    assert cfg.checkpoint_every == 10 * cfg.snapshot_every


def test_schema_from_builder_signature():
    """Literal, tuple and required arguments of a builder become config rules."""

    def builder(*, size: int, kernel: Literal["cubic", "quintic"] = "cubic",
                origin: tuple[float, ...] = (0.0, 0.0), flag: bool = False):
        raise AssertionError("validation must not call the builder")

    reg = {"toy": builder}
    base = '[scene]\nname = "toy"\n{}\n[time]\nt_end = 1.0\n'
    cfg = parse_config(base.format("size = 3"), registry=reg)
    assert cfg.resolved["scene"] == {"name": "toy", "size": 3, "kernel": "cubic",
                                     "origin": [0.0, 0.0], "flag": False}
    assert cfg.scene_kwargs["origin"] == (0.0, 0.0)  # arrays reach the builder as tuples
    assert parse_config(to_toml(cfg.resolved), registry=reg).resolved == cfg.resolved
    for body, key in [("", "scene.size"), ("size = 3\nkernel = 'wendland'", "scene.kernel"),
                      ("size = 3\norigin = [0, 'a']", "scene.origin[1]"),
                      ("size = 3\nflag = 0", "scene.flag")]:
        with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")) as exc:
            parse_config(base.format(body), registry=reg)
        assert "\n" not in str(exc.value)


def test_toml_writer_escapes_strings():
    res = {"scene": {"name": 'we"ird\nname\\'}, "time": {"t_end": 1e-5, "x": float("inf")}}
    assert tomllib.loads(to_toml(res)) == res
    assert to_toml(res).count("\n") == 6  # two tables, a blank line between


ROLLER_WALL = """
[scene]
name = "single_roller"
pair = true

[scene.wall]
wall_friction = 0.94
friction_load_max = 1
pressure_closure = true
background_pressure = 0

[time]
t_end = 1.0
"""


def test_scene_wall_sub_table_round_trips_and_reaches_the_builder_as_a_wall_model():
    """A dataclass-typed builder argument (``wall``: a WallModel) is the sub-table [scene.wall]:
    typed like other keys (ints for floats), defaults filled in from the argument's default,
    written back as [scene.wall] by to_toml / to_json, and built into a WallModel."""
    from jaxsph.scenes.wall_model import WallModel

    cfg = parse_config(ROLLER_WALL)
    wall = cfg.resolved["scene"]["wall"]
    assert wall == {**WallModel().kwargs(), "wall_friction": 0.94, "friction_load_max": 1.0,
                    "pressure_closure": True, "background_pressure": 0.0}
    assert isinstance(wall["friction_load_max"], float) and isinstance(wall["background_pressure"], float)
    assert cfg.scene_kwargs["wall"] == WallModel(wall_friction=0.94, friction_load_max=1.0, pressure_closure=True)
    text = cfg.to_toml()
    assert "\n[scene.wall]\n" in text and tomllib.loads(text)["scene"]["wall"] == wall
    again = parse_config(text)
    assert again.resolved == cfg.resolved and again.scene_kwargs == cfg.scene_kwargs
    assert json.loads(cfg.to_json())["scene"]["wall"] == wall
    # an unset cap is left out of the TOML and comes back unset; roller_ensemble's default lid contact is on
    ens = parse_config('[scene]\nname = "roller_ensemble"\n[time]\nt_end = 1.0\n')
    assert ens.resolved["scene"]["wall"]["lid_contact"] is True and ens.scene_kwargs["wall"].lid_contact is True
    assert "friction_load_max" not in ens.to_toml() and parse_config(ens.to_toml()).resolved == ens.resolved
    # the stored JSON writes the unset cap as null; validating it again (analysis of a run) keeps it unset
    from jaxsph.config import validate
    assert validate(json.loads(ens.to_json())).resolved == ens.resolved


@pytest.mark.parametrize("wall,message", [
    ("foo = 1", "scene.wall.foo: unknown key; allowed: lubrication, h_res, wall_friction, friction_load_max, "
                "lid_contact, pressure_closure, conserve_volume, background_pressure"),
    ('wall_friction = "0.9"', "scene.wall.wall_friction: must be a float (an integer is accepted), got string '0.9'"),
    ("conserve_volume = 1", "scene.wall.conserve_volume: must be a boolean (true or false), got integer 1"),
    ("h_res = -1", "scene.wall.h_res = -1.0: must be a finite number >= 0"),
    ('lubrication = "grease"', "scene.wall.lubrication = 'grease': allowed values are off, film, stokes"),
    ("wall_friction = -1", "contact wall friction = -1.0: the friction coefficient zeta must be a finite number >= 0"),
])
def test_bad_scene_wall_values_are_one_line_errors(tmp_path, capsys, wall, message):
    text = ROLLER_WALL.replace("wall_friction = 0.94", wall)
    with pytest.raises(ConfigError) as e:
        parse_config(text)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)
    p = tmp_path / "run.toml"
    p.write_text(text)
    assert cli.main(["run", str(p), "--out", str(tmp_path / "o.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    with pytest.raises(ConfigError, match=r"^scene\.wall: must be a table"):
        parse_config('[scene]\nname = "single_roller"\nwall = 3\n[time]\nt_end = 1.0\n')
