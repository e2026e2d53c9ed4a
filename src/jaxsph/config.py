"""Run configuration: load a TOML file, validate it strictly, fill in every default.

Schema (every table and key is checked; anything unknown is an error)::

    [scene]                 # required
    name = "taylor_green"   # required: a fluid scene of jaxsph.scenes.REGISTRY or a
                            #   colloid scene of jaxsph.scenes.COLLOID_SCENES
    n = 50                  # any keyword argument of that scene builder

    [time]                  # required
    t_end = 1.0             # required: simulated end time [s], > 0
    dt = "auto"             # optional: time step [s] (> 0), or "auto" (the default) for the
                            #   acoustic/viscous/force stability limit of the initial state
    force_dt = false        # optional: accept a dt above the stability limit

    [output]                # optional
    snapshot_every = 100    # steps between snapshots written to the output file, > 0
    checkpoint_every = 1000 # steps between checkpoints, > 0, a multiple of snapshot_every
                            #   (default: 10 x snapshot_every)

The ``[scene]`` keys other than ``name`` are not listed here: they are the keyword arguments
of the builder ``run_scenes()[name]``, read with ``inspect.signature``, so the
builder is the only place that schema lives. A builder argument's annotation gives its type
(``int``, ``float``, ``str``, ``bool``, ``typing.Literal[...]``, or a tuple/list of those);
without an annotation the type of its default is used; an argument without a default is a
required key.

Type rules: TOML integers are accepted where a float is expected (and stored as floats);
nothing else is converted (``50.0`` is not an int, ``1`` is not a bool, ``"1e-4"`` is not a
float). Physical ranges of scene arguments are checked by the builder itself, which raises
``ConfigError`` too.

``load_config`` returns a :class:`RunConfig`; its ``resolved`` dict holds every value, the
defaults filled in, and serialises back to TOML (``to_toml``) and JSON (``to_json``): that
text is what the output file stores, and loading it again gives the same config.

Every problem raises ``jaxsph.errors.ConfigError`` with a one-line message that starts with
the dotted key (``time.t_end: ...``) and says what is allowed.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import typing
from pathlib import Path

from jaxsph.errors import ConfigError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

TABLES = ("scene", "time", "output")
_TIME_KEYS = ("t_end", "dt", "force_dt")
_OUTPUT_KEYS = ("snapshot_every", "checkpoint_every")
DEFAULT_SNAPSHOT_EVERY = 100
CHECKPOINT_FACTOR = 10  # default checkpoint_every = CHECKPOINT_FACTOR * snapshot_every


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """A validated run configuration.

    resolved: {"scene": {...}, "time": {...}, "output": {...}} with every default filled in.
    source: the file it came from ("<string>" when parsed from text).
    """

    resolved: dict
    source: str = "<string>"

    @property
    def scene_name(self) -> str:
        return self.resolved["scene"]["name"]

    @property
    def scene_kwargs(self) -> dict:
        """Keyword arguments for the scene builder (TOML arrays passed as tuples)."""
        return {k: _as_tuple(v) for k, v in self.resolved["scene"].items() if k != "name"}

    @property
    def t_end(self) -> float:
        return self.resolved["time"]["t_end"]

    @property
    def dt(self) -> float | None:
        """The requested time step [s], or None for the automatic stability limit."""
        dt = self.resolved["time"]["dt"]
        return None if dt == "auto" else dt

    @property
    def force_dt(self) -> bool:
        return self.resolved["time"]["force_dt"]

    @property
    def snapshot_every(self) -> int:
        return self.resolved["output"]["snapshot_every"]

    @property
    def checkpoint_every(self) -> int:
        return self.resolved["output"]["checkpoint_every"]

    def to_toml(self) -> str:
        return to_toml(self.resolved)

    def to_json(self) -> str:
        return json.dumps(self.resolved, sort_keys=True)


# --------------------------------------------------------------------------- loading


def load_config(path, *, registry=None) -> RunConfig:
    """Read and validate the TOML run config at ``path``."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read config file {path}: {_one_line(exc)}") from None
    return parse_config(text, source=str(path), registry=registry)


def parse_config(text: str, *, source: str = "<string>", registry=None) -> RunConfig:
    """Validate TOML text (see the module docstring for the schema)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: malformed TOML: {_one_line(exc)}") from None
    return validate(raw, source=source, registry=registry)


def run_scenes() -> dict:
    """Scene name -> builder for ``jaxsph run``: the fluid scenes and the rigid-colloid scenes."""
    # imported here: jaxsph.scenes loads the SPH code and jax-md, which reading a config does not need
    from jaxsph.scenes import COLLOID_SCENES, REGISTRY

    return {**REGISTRY, **COLLOID_SCENES}


def validate(raw: dict, *, source: str = "<string>", registry=None) -> RunConfig:
    """Validate an already parsed config dict and fill in the defaults."""
    if registry is None:
        registry = run_scenes()
    if not isinstance(raw, dict):
        raise ConfigError("config: expected a TOML document with tables " + _alts(TABLES))
    for key, value in raw.items():
        if key not in TABLES:
            raise ConfigError(f"{key}: unknown table; allowed tables are " + _alts(TABLES))
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: must be a table [{key}], got {_tname(value)}")
    for key in ("scene", "time"):
        if key not in raw:
            raise ConfigError(f"{key}: missing required table [{key}]")
    resolved = {
        "scene": _validate_scene(raw["scene"], registry),
        "time": _validate_time(raw["time"]),
        "output": _validate_output(raw.get("output", {})),
    }
    return RunConfig(resolved=resolved, source=source)


def _validate_scene(table: dict, registry) -> dict:
    if "name" not in table:
        raise ConfigError("scene.name: missing required key; allowed scenes are " + _alts(registry))
    name = table["name"]
    if not isinstance(name, str):
        raise ConfigError(f"scene.name: must be a string, got {_tname(name)}")
    if name not in registry:
        raise ConfigError(f"scene.name: unknown scene {name!r}; allowed scenes are " + _alts(registry))
    schema = scene_schema(registry[name])
    for key in table:
        if key != "name" and key not in schema:
            raise ConfigError(f"scene.{key}: unknown key for scene {name!r}; allowed keys are "
                              + _alts(["name", *schema]))
    out = {"name": name}
    for key, (kind, default) in schema.items():
        if key in table:
            out[key] = _check_type(f"scene.{key}", table[key], kind)
        elif default is inspect.Parameter.empty:
            raise ConfigError(f"scene.{key}: missing required key of scene {name!r} ({_describe(kind)})")
        else:
            out[key] = _plain(default)
    return out


def _validate_time(table: dict) -> dict:
    _no_unknown("time", table, _TIME_KEYS)
    if "t_end" not in table:
        raise ConfigError("time.t_end: missing required key (simulated end time [s], a float > 0)")
    t_end = _check_type("time.t_end", table["t_end"], float)
    if not (math.isfinite(t_end) and t_end > 0):
        raise ConfigError(f"time.t_end: must be a finite float > 0 [s], got {t_end!r}")
    dt = table.get("dt", "auto")
    if dt != "auto":
        if isinstance(dt, str):
            raise ConfigError(f"time.dt: must be a float > 0 [s] or \"auto\", got {dt!r}")
        dt = _check_type("time.dt", dt, float)
        if not (math.isfinite(dt) and dt > 0):
            raise ConfigError(f"time.dt: must be a finite float > 0 [s] or \"auto\", got {dt!r}")
        if dt > t_end:
            raise ConfigError(f"time.dt: {dt!r} s is longer than time.t_end = {t_end!r} s")
    force_dt = _check_type("time.force_dt", table.get("force_dt", False), bool)
    if force_dt and dt == "auto":
        raise ConfigError("time.force_dt: true needs an explicit time.dt (with dt = \"auto\" "
                          "the stability limit is used and there is nothing to force)")
    return {"t_end": t_end, "dt": dt, "force_dt": force_dt}


def _validate_output(table: dict) -> dict:
    _no_unknown("output", table, _OUTPUT_KEYS)
    snap = _check_type("output.snapshot_every", table.get("snapshot_every", DEFAULT_SNAPSHOT_EVERY), int)
    if snap <= 0:
        raise ConfigError(f"output.snapshot_every: must be an integer > 0 (steps), got {snap}")
    ckpt = _check_type("output.checkpoint_every",
                       table.get("checkpoint_every", CHECKPOINT_FACTOR * snap), int)
    if ckpt <= 0:
        raise ConfigError(f"output.checkpoint_every: must be an integer > 0 (steps), got {ckpt}")
    if ckpt % snap:
        raise ConfigError(f"output.checkpoint_every: must be a multiple of output.snapshot_every "
                          f"= {snap}, got {ckpt}")
    return {"snapshot_every": snap, "checkpoint_every": ckpt}


def _no_unknown(table_name: str, table: dict, allowed) -> None:
    for key in table:
        if key not in allowed:
            raise ConfigError(f"{table_name}.{key}: unknown key; allowed keys are " + _alts(allowed))


# --------------------------------------------------------------------------- builder schema


def scene_schema(builder) -> dict:
    """``{argument: (type, default)}`` of a scene builder's keyword arguments.

    ``type`` is ``int``, ``float``, ``str``, ``bool``, ``("literal", values)`` or
    ``("seq", element_type)``; ``default`` is ``inspect.Parameter.empty`` for a required one.
    """
    try:
        sig = inspect.signature(builder, eval_str=True)
    except (NameError, TypeError):
        sig = inspect.signature(builder)
    schema = {}
    for p in sig.parameters.values():
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        kind = _kind_of(p.annotation, p.default)
        schema[p.name] = (kind, p.default)
    return schema


def _kind_of(annotation, default):
    if annotation is inspect.Parameter.empty or isinstance(annotation, str):
        if default is inspect.Parameter.empty or default is None:
            return "any"
        if isinstance(default, (tuple, list)):
            return ("seq", _kind_of(inspect.Parameter.empty, default[0]) if default else "any")
        return type(default) if type(default) in (bool, int, float, str) else "any"
    if annotation in (bool, int, float, str):
        return annotation
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Literal:
        return ("literal", args)
    if origin in (tuple, list) or annotation in (tuple, list):
        elems = [a for a in args if a is not Ellipsis]
        return ("seq", _kind_of(elems[0], inspect.Parameter.empty) if elems else "any")
    if origin is typing.Union or type(annotation).__name__ == "UnionType":
        non_none = [a for a in args if a is not type(None)]
        if len(non_none) == 1:
            return _kind_of(non_none[0], default)
    return "any"


def _check_type(key: str, value, kind):
    """Return ``value`` (ints promoted to float where a float is expected) or raise."""
    if kind == "any":
        return value
    if kind is bool:
        if isinstance(value, bool):
            return value
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif kind is float:
        if isinstance(value, float):
            return value
        if isinstance(value, int) and not isinstance(value, bool):
            return float(value)
    elif kind is str:
        if isinstance(value, str):
            return value
    elif isinstance(kind, tuple) and kind[0] == "literal":
        if value in kind[1] and type(value) in {type(v) for v in kind[1]}:
            return value
        raise ConfigError(f"{key}: must be one of " + _alts(kind[1]) + f", got {value!r}")
    elif isinstance(kind, tuple) and kind[0] == "seq":
        if isinstance(value, list):
            return [_check_type(f"{key}[{i}]", v, kind[1]) for i, v in enumerate(value)]
    raise ConfigError(f"{key}: must be {_describe(kind)}, got {_tname(value)} {value!r}")


def _describe(kind) -> str:
    if kind is float:
        return "a float (an integer is accepted)"
    if kind is int:
        return "an integer"
    if kind is bool:
        return "a boolean (true or false)"
    if kind is str:
        return "a string"
    if isinstance(kind, tuple) and kind[0] == "literal":
        return "one of " + _alts(kind[1])
    if isinstance(kind, tuple) and kind[0] == "seq":
        return f"an array of {_describe(kind[1]).removeprefix('a ').removeprefix('an ')}s"
    return "any value"


def _tname(value) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


def _alts(values) -> str:
    values = list(values)
    return ", ".join(repr(v) for v in values) if values else "(none)"


def _plain(value):
    """Defaults as TOML-representable values (tuples -> lists)."""
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _as_tuple(value):
    if isinstance(value, list):
        return tuple(_as_tuple(v) for v in value)
    return value


def _one_line(exc) -> str:
    return " ".join(str(exc).split())


# --------------------------------------------------------------------------- writing TOML


def to_toml(resolved: dict) -> str:
    """Serialise a resolved config (tables of scalars and arrays) to TOML text."""
    lines = []
    for table, values in resolved.items():
        if lines:
            lines.append("")
        lines.append(f"[{table}]")
        for key, value in values.items():
            if value is None:  # TOML has no null; a None default means "not set"
                continue
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
    return "\n".join(lines) + "\n"


def _toml_key(key: str) -> str:
    if key and all(c.isalnum() or c in "_-" for c in key):
        return key
    return json.dumps(key)


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)  # JSON string escapes are also valid TOML basic-string escapes
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    raise ConfigError(f"cannot write {value!r} ({type(value).__name__}) to TOML")
