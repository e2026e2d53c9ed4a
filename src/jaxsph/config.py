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
required key. An argument whose type is a frozen dataclass (the roller scenes' ``wall``, a
``scenes.wall_model.WallModel``) is a sub-table, ``[scene.wall]``, whose keys are the
dataclass's fields, typed and defaulted the same way (the defaults are the fields of the
argument's default value); it reaches the builder as that dataclass, and the resolved config
holds it as a sub-table with every field filled in.

Type rules: TOML integers are accepted where a float is expected (and stored as floats);
nothing else is converted (``50.0`` is not an int, ``1`` is not a bool, ``"1e-4"`` is not a
float). Physical ranges of scene arguments are checked by the builder itself, which raises
``ConfigError`` too.

``load_config`` returns a :class:`RunConfig`; its ``resolved`` dict holds every value, the
defaults filled in, and serialises back to TOML (``to_toml``) and JSON (``to_json``): that
text is what the output file stores, and loading it again gives the same config.

[time] and [output] are declared in ``TIME`` and ``OUTPUT`` with ``jaxsph.schema`` (the one
validator of every TOML file jaxsph reads; reference: docs/config_reference.md). Every problem
raises ``jaxsph.errors.ConfigError`` with a one-line message that starts with the dotted key
(``time.t_end: ...``) and says what is allowed.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import typing

from jaxsph import schema as S
from jaxsph.errors import ConfigError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

DEFAULT_SNAPSHOT_EVERY = 100
CHECKPOINT_FACTOR = 10  # default checkpoint_every = CHECKPOINT_FACTOR * snapshot_every

SCENE = S.Table("scene", required=True, open=True,
                doc="`name`: a fluid scene of `jaxsph.scenes.REGISTRY` or a colloid scene of "
                    "`jaxsph.scenes.COLLOID_SCENES`; the other keys are the keyword arguments of that "
                    "scene's builder (listed per scene below); an argument that is a dataclass (the roller "
                    "scenes' `wall`) is a sub-table, `[scene.wall]`, of its fields.")
TIME = S.Table("time", (
    S.Key("t_end", "float", S.REQUIRED, "simulated end time", low=0.0, open_low=True, unit="s"),
    S.Key("dt", "float", "auto", "time step; \"auto\": the acoustic/viscous/force stability limit of "
          "the initial state", low=0.0, open_low=True, unit="s", accept=("auto",)),
    S.Key("force_dt", "bool", False, "accept a dt above the stability limit (needs an explicit dt)"),
), required=True, doc="Time stepping.")
OUTPUT = S.Table("output", (
    S.Key("snapshot_every", "int", DEFAULT_SNAPSHOT_EVERY, "steps between snapshots written to the "
          "output file", low=1),
    S.Key("checkpoint_every", "int", None, f"steps between checkpoints, a multiple of snapshot_every "
          f"(unset: {CHECKPOINT_FACTOR} x snapshot_every)", low=1),
), doc="What the output file records.")
TABLES = (SCENE, TIME, OUTPUT)


@dataclasses.dataclass(frozen=True)
class RunConfig:
    """A validated run configuration.

    resolved: {"scene": {...}, "time": {...}, "output": {...}} with every default filled in.
    source: the file it came from ("<string>" when parsed from text).
    tables: {argument: dataclass} of the scene's sub-table arguments (``[scene.wall]``), set by
    ``validate``; ``scene_kwargs`` builds them.
    """

    resolved: dict
    source: str = "<string>"
    tables: dict = dataclasses.field(default_factory=dict, compare=False, repr=False)

    @property
    def scene_name(self) -> str:
        return self.resolved["scene"]["name"]

    @property
    def scene_kwargs(self) -> dict:
        """Keyword arguments for the scene builder (TOML arrays passed as tuples, sub-tables as
        their dataclass)."""
        out = {}
        for k, v in self.resolved["scene"].items():
            if k == "name":
                continue
            if k in self.tables and isinstance(v, dict):
                out[k] = self.tables[k](**{f: _as_tuple(x) for f, x in v.items()})
            else:
                out[k] = _as_tuple(v)
        return out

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


def load_config(path, *, registry=None, overrides=()) -> RunConfig:
    """Read and validate the TOML run config at ``path``; ``overrides``: ``--set TABLE.KEY=VALUE``
    items applied before validation (``schema.apply_overrides``)."""
    raw, _ = S.read_toml(path, "config", overrides)
    return validate(raw, source=str(path), registry=registry)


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
        raise ConfigError("config: expected a TOML document with tables " + _alts(t.name for t in TABLES))
    doc = S.check_document(raw, TABLES)
    resolved = {
        "scene": _validate_scene(doc["scene"], registry),
        "time": _check_time(doc["time"]),
        "output": _check_output(doc["output"]),
    }
    tables = {k: kind[1] for k, (kind, _) in scene_schema(registry[resolved["scene"]["name"]]).items()
              if _is_table(kind)}
    cfg = RunConfig(resolved=resolved, source=source, tables=tables)
    cfg.scene_kwargs  # builds each sub-table's dataclass: its own checks run now
    return cfg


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
        if _is_table(kind):
            out[key] = _check_table(f"scene.{key}", table.get(key, {}), kind[1], default)
        elif key in table:
            out[key] = _check_type(f"scene.{key}", table[key], kind)
        elif default is inspect.Parameter.empty:
            raise ConfigError(f"scene.{key}: missing required key of scene {name!r} ({_describe(kind)})")
        else:
            out[key] = _plain(default)
    return out


def _is_table(kind) -> bool:
    return isinstance(kind, tuple) and kind[0] == "table"


def table_schema(cls, default=None) -> dict:
    """``{field: (type, default)}`` of a sub-table dataclass; defaults from ``default`` (an
    instance: the builder argument's default) or else the fields' own."""
    hints = typing.get_type_hints(cls)
    given = isinstance(default, cls)
    out = {}
    for f in dataclasses.fields(cls):
        if given:
            d = getattr(default, f.name)
        else:
            d = f.default if f.default is not dataclasses.MISSING else inspect.Parameter.empty
        out[f.name] = (_kind_of(hints.get(f.name, inspect.Parameter.empty), d), d)
    return out


def _check_table(key: str, value, cls, default) -> dict:
    """A sub-table of a dataclass-typed argument: known keys, typed values, defaults filled in."""
    if isinstance(value, cls):  # a dataclass passed in Python (validate of a built dict)
        value = {f.name: getattr(value, f.name) for f in dataclasses.fields(cls)}
    if not isinstance(value, dict):
        raise ConfigError(f"{key}: must be a table ([{key}]), got {_tname(value)} {value!r}")
    schema = table_schema(cls, default)
    for sub in value:
        if sub not in schema:
            raise ConfigError(f"{key}.{sub}: unknown key; allowed: " + ", ".join(schema))
    out = {}
    for sub, (kind, d) in schema.items():
        if sub in value and value[sub] is None and d is None:  # "unset", as a stored JSON config says it
            out[sub] = None
        elif sub in value:
            out[sub] = _check_type(f"{key}.{sub}", value[sub], kind)
        elif d is inspect.Parameter.empty:
            raise ConfigError(f"{key}.{sub}: missing required key ({_describe(kind)})")
        else:
            out[sub] = _plain(d)
    return out


def _check_time(time: dict) -> dict:
    """Cross-key rules of [time] (types and bounds: TIME)."""
    dt, t_end = time["dt"], time["t_end"]
    if dt != "auto" and dt > t_end:
        raise ConfigError(f"time.dt: {dt!r} s is longer than time.t_end = {t_end!r} s")
    if time["force_dt"] and dt == "auto":
        raise ConfigError("time.force_dt: true needs an explicit time.dt (with dt = \"auto\" "
                          "the stability limit is used and there is nothing to force)")
    return time


def _check_output(output: dict) -> dict:
    """Cross-key rules of [output] (types and bounds: OUTPUT)."""
    snap = output["snapshot_every"]
    ckpt = output["checkpoint_every"]
    if ckpt is None:
        ckpt = CHECKPOINT_FACTOR * snap
    if ckpt % snap:
        raise ConfigError(f"output.checkpoint_every: must be a multiple of output.snapshot_every "
                          f"= {snap}, got {ckpt}")
    return {"snapshot_every": snap, "checkpoint_every": ckpt}


# --------------------------------------------------------------------------- builder schema


def scene_schema(builder) -> dict:
    """``{argument: (type, default)}`` of a scene builder's keyword arguments.

    ``type`` is ``int``, ``float``, ``str``, ``bool``, ``("literal", values)``,
    ``("seq", element_type)`` or ``("table", dataclass)`` (a sub-table: ``table_schema``);
    ``default`` is ``inspect.Parameter.empty`` for a required one.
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


def scene_reference_markdown(registry=None) -> str:
    """Markdown tables of every scene's [scene] keys (from ``scene_schema``): key, type, default."""
    registry = run_scenes() if registry is None else registry
    lines = []
    for name in sorted(registry):
        lines += [f"### `[scene]` name = \"{name}\"", "", "| key | type | default |", "|---|---|---|"]
        subs = []
        for key, (kind, default) in scene_schema(registry[name]).items():
            if _is_table(kind):
                lines.append(f"| `{key}` | {_describe(kind)} | the `[scene.{key}]` table below |")
                subs.append((key, table_schema(kind[1], default)))
                continue
            lines.append(f"| `{key}` | {_describe(kind)} | {_shown(default)} |")
        lines.append("")
        for key, sub in subs:
            lines += [f"`[scene.{key}]` of `{name}`:", "", "| key | type | default |", "|---|---|---|"]
            lines += [f"| `{k}` | {_describe(kind)} | {_shown(d)} |" for k, (kind, d) in sub.items()]
            lines.append("")
    return "\n".join(lines)


def _shown(default) -> str:
    if default is inspect.Parameter.empty:
        return "required"
    if default is None:
        return "unset"
    return "`" + _toml_value(_plain(default)).replace("|", "\\|") + "`"


def _kind_of(annotation, default):
    if isinstance(annotation, type) and dataclasses.is_dataclass(annotation):
        return ("table", annotation)
    if annotation is inspect.Parameter.empty or isinstance(annotation, str):
        if default is inspect.Parameter.empty or default is None:
            return "any"
        if isinstance(default, (tuple, list)):
            return ("seq", _kind_of(inspect.Parameter.empty, default[0]) if default else "any")
        if dataclasses.is_dataclass(default) and not isinstance(default, type):
            return ("table", type(default))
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
    if _is_table(kind):
        return f"a table ({kind[1].__name__})"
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
    """Serialise a resolved config (tables of scalars and arrays, a table's dict values as its
    sub-tables ``[scene.wall]``) to TOML text."""
    lines = []

    def table(name, values):
        if lines:
            lines.append("")
        lines.append(f"[{name}]")
        subs = []
        for key, value in values.items():
            if value is None:  # TOML has no null; a None default means "not set"
                continue
            if isinstance(value, dict):
                subs.append((f"{name}.{_toml_key(key)}", value))
                continue
            lines.append(f"{_toml_key(key)} = {_toml_value(value)}")
        for sub in subs:
            table(*sub)

    for name, values in resolved.items():
        table(_toml_key(name), values)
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
