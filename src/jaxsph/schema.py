"""One configuration dialect: typed keys, one validator, the reference generated from it.

Every TOML file jaxsph reads (a run config, a calibration campaign, a sweep config) is a set of
tables of keys declared here as :class:`Key` objects. The same quantity has the same name and
the same unit syntax in every file:

* a physical quantity (``Key(kind="length")``, ...) is a string with its unit, ``"60 um"``,
  a table ``{value = 60, unit = "um"}``, or a bare number in the key's stated unit (SI, except
  field amplitudes ``H0``, which are in oersted as in the experiments);
* integers are accepted where a float is expected; nothing else is converted (``1`` is not a
  boolean, ``"1e-4"`` is not a number);
* every problem is a :class:`jaxsph.errors.ConfigError` with one line that starts with the
  dotted key (``model.radius: ...``) and says what is allowed.

``reference_markdown`` writes the key tables of docs/config_reference.md from the same
declarations (``python -m jaxsph.schema > docs/config_reference.md``), so the reference
cannot drift from the validator.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path
from typing import Any, Sequence

from jaxsph import units
from jaxsph.errors import ConfigError

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib


class _Required:
    def __repr__(self):
        return "required"


REQUIRED = _Required()

# the unit a bare number of each quantity kind is read in
BARE_UNIT = {"length": "m", "field": "Oe", "moment": "A m^2", "frequency": "Hz", "time": "s",
             "speed": "m/s", "viscosity": "Pa s", "density": "kg/m^3"}
_PLAIN = {"float": float, "int": int, "bool": bool, "str": str}


@dataclasses.dataclass(frozen=True)
class Key:
    """One key of a table.

    kind: "float", "int", "bool", "str", "choice" (one of ``choices``), "floats" / "ints"
      (arrays), or a quantity kind of ``jaxsph.units.UNITS`` ("length", "field", ...), read to SI
      (fields to the flux density B in tesla; a bare field number is in Oe).
    default: the value when the key is absent (``REQUIRED``: it must be given; None: unset).
    low, high: bounds of numbers (after conversion to SI); ``open_low`` excludes ``low``.
    unit: the unit shown in the reference for plain numbers ("N s/m", "rad^2/s", ...).
    accept: strings taken as they are besides the key's kind (``dt = "auto"``).
    """

    name: str
    kind: str
    default: Any = REQUIRED
    doc: str = ""
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    choices: tuple = ()
    unit: str = ""
    accept: tuple = ()

    def check(self, where: str, value):
        """The validated value (SI for quantities) or a ConfigError naming ``where``."""
        if self.accept and isinstance(value, str) and value in self.accept:
            return value
        if self.accept and isinstance(value, str) and self.kind not in units.UNITS:
            raise ConfigError(f"{where}: must be {self.describe()}, got string {value!r}")
        if self.kind in units.UNITS:
            if isinstance(value, bool):
                raise ConfigError(f"{where}: must be a {self.kind}, e.g. {_example(self.kind)}, got boolean {value!r}")
            if isinstance(value, (int, float)):
                if value == math.inf and self.high == math.inf:
                    return math.inf
                value = (float(value), BARE_UNIT[self.kind])
            v = units.parse_quantity(value, self.kind, where)
            return self._bounded(where, v)
        if self.kind == "choice":
            if not isinstance(value, str) or value not in self.choices:
                raise ConfigError(f"{where}: must be one of {', '.join(map(repr, self.choices))}, got {value!r}")
            return value
        if self.kind in ("floats", "ints"):
            elem = float if self.kind == "floats" else int
            if not isinstance(value, list) or not value:
                raise ConfigError(f"{where}: must be a non-empty array of {self.kind[:-1]}s, got {_tname(value)} {value!r}")
            return [self._bounded(f"{where}[{i}]", _plain(f"{where}[{i}]", v, elem)) for i, v in enumerate(value)]
        v = _plain(where, value, _PLAIN[self.kind])
        return self._bounded(where, v) if self.kind in ("float", "int") else v

    def _bounded(self, where, v):
        if isinstance(v, float) and not math.isfinite(v) and not (v == math.inf and self.high == math.inf):
            raise ConfigError(f"{where}: must be finite, got {v!r}")
        unit = f" {self.unit or BARE_UNIT.get(self.kind, '')}".rstrip()
        below = self.low is not None and (v < self.low or (self.open_low and v == self.low))
        above = self.high is not None and v > self.high
        if below or above:
            raise ConfigError(f"{where}: must be {' and '.join(self.bounds().split(', '))}{unit}, got {v!r}")
        return v

    def describe(self) -> str:
        """The allowed values, in words (for the reference)."""
        if self.accept:
            return (dataclasses.replace(self, accept=()).describe() + " or "
                    + " or ".join(f'"{a}"' for a in self.accept))
        if self.kind in units.UNITS:
            return f"{self.kind} (e.g. {_example(self.kind)}; bare number in {BARE_UNIT[self.kind]})"
        if self.kind == "choice":
            return "one of " + ", ".join(f"`{c}`" for c in self.choices)
        return {"float": "number", "int": "integer", "bool": "true / false", "str": "string",
                "floats": "array of numbers", "ints": "array of integers"}[self.kind]

    def summary(self) -> str:
        """What the key is and takes, in one phrase: "number > 0 s; simulated end time"."""
        unit = f" {self.unit}" if self.unit and self.bounds() else ""
        text = " ".join(s for s in (self.describe(), self.bounds() + unit) if s)
        return f"{text}; {self.doc}" if self.doc else text

    def bounds(self) -> str:
        lo = "" if self.low is None else (">" if self.open_low else ">=") + f" {self.low:g}"
        hi = "" if self.high is None or self.high == math.inf else f"<= {self.high:g}"
        return ", ".join(s for s in (lo, hi) if s)


@dataclasses.dataclass(frozen=True)
class Table:
    """A TOML table: its keys, or ``open`` for a table whose keys are checked elsewhere
    (e.g. ``[scene]``, the keyword arguments of the named scene builder)."""

    name: str
    keys: tuple = ()
    doc: str = ""
    required: bool = False
    open: bool = False
    scope: str = ""  # appended to "unknown key" ("for data.kind = 'track'")

    def key(self, name) -> Key:
        return next(k for k in self.keys if k.name == name)


def _plain(where, value, typ):
    if typ is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: must be a number, got {_tname(value)} {value!r}")
        return float(value)
    if typ is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: must be an integer, got {_tname(value)} {value!r}")
        return value
    if not isinstance(value, typ):
        raise ConfigError(f"{where}: must be a {_tname(typ())}, got {_tname(value)} {value!r}")
    return value


def _tname(value) -> str:
    return {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)


def _example(kind) -> str:
    return {"length": '"60 um"', "field": '"50 Oe"', "moment": '"2e-5 emu"', "frequency": '"40 Hz"',
            "time": '"1 ms"', "speed": '"5 mm/s"', "viscosity": '"1 mPa s"', "density": '"1 g/cm^3"'}[kind]


def check_table(table: Table, given, *, renamed=None) -> dict:
    """Validate one table's keys; return every key's value with the defaults filled in.

    renamed: {old name: new name} of keys of an older dialect, for a helpful error.
    """
    if not isinstance(given, dict):
        raise ConfigError(f"{table.name}: must be a table [{table.name}], got {_tname(given)}")
    names = [k.name for k in table.keys]
    for k in given:
        if k not in names:
            if renamed and k in renamed:
                new = table.key(renamed[k])
                raise ConfigError(f"{table.name}.{k}: renamed to {table.name}.{new.name} ({new.describe()})")
            raise ConfigError(f"{table.name}.{k}: unknown key{table.scope}; allowed: {', '.join(names)}")
    out = {}
    for key in table.keys:
        where = f"{table.name}.{key.name}"
        if key.name in given:
            out[key.name] = key.check(where, given[key.name])
        elif key.default is REQUIRED:
            raise ConfigError(f"{where}: missing required key ({key.summary()})")
        else:
            out[key.name] = key.default
    return out


def check_document(raw: dict, tables: Sequence[Table], *, top_keys: Sequence[Key] = (), renamed=None) -> dict:
    """Validate a parsed TOML document: known tables only, required ones present, each table's
    keys (open tables are returned as given); top-level plain keys in ``top_keys``."""
    by_name = {t.name: t for t in tables}
    top = {k.name: k for k in top_keys}
    allowed = [*top, *by_name]
    out = {}
    for name, value in raw.items():
        if name in top:
            out[name] = top[name].check(name, value)
        elif name not in by_name:
            kind = "table" if isinstance(value, dict) else "key"
            raise ConfigError(f"{name}: unknown {kind}; allowed: {', '.join(allowed)}")
    for k in top.values():
        if k.name not in out:
            if k.default is REQUIRED:
                raise ConfigError(f"{k.name}: missing required key ({k.summary()})")
            out[k.name] = k.default
    for t in tables:
        if t.name not in raw:
            if t.required:
                raise ConfigError(f"{t.name}: missing required table [{t.name}]")
            if t.open:
                continue
        given = raw.get(t.name, {})
        if t.open:
            if not isinstance(given, dict):
                raise ConfigError(f"{t.name}: must be a table [{t.name}], got {_tname(given)}")
            out[t.name] = dict(given)
        else:
            out[t.name] = check_table(t, given, renamed=(renamed or {}).get(t.name))
    return out


def parse_override(item: str) -> tuple[list, Any]:
    """``"table.key=VALUE"`` -> (["table", "key"], value); VALUE is read as a TOML value
    (``40``, ``1e-3``, ``true``, ``[1, 2]``, ``"text"``), and a bare word that is not one is a
    string (``--set scene.name=couette``)."""
    key, sep, value = item.partition("=")
    parts = [p.strip() for p in key.split(".")]
    if not sep or not all(parts):
        raise ConfigError(f"--set {item!r}: expected TABLE.KEY=VALUE (e.g. --set time.t_end=0.1)")
    value = value.strip()
    try:
        parsed = tomllib.loads(f"v = {value}")["v"]
    except tomllib.TOMLDecodeError:
        if not value or any(c in value for c in "[]{}\"\'=\n"):
            raise ConfigError(f"--set {item!r}: {value!r} is not a TOML value") from None
        parsed = value
    return parts, parsed


def apply_overrides(doc: dict, items, what: str) -> dict:
    """``doc`` with each ``--set TABLE.KEY=VALUE`` of ``items`` put in (the validator then checks
    them like keys of the file)."""
    for item in items or ():
        parts, value = parse_override(item)
        node = doc
        for i, part in enumerate(parts[:-1]):
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ConfigError(f"--set {item!r}: {'.'.join(parts[:i + 1])} is not a table in the {what}")
        node[parts[-1]] = value
    return doc


def check_input_file(path, where: str, shown=None, folder=None) -> Path:
    """``path`` if it is a non-empty regular file, else a ConfigError starting with ``where``
    ("data.path", ...) that says which: not found (``folder``: where it was looked for), a
    directory, not a regular file (a device, a pipe), or empty. ``shown``: the name as given."""
    p = Path(path)
    name = repr(str(shown if shown is not None else p))
    if not p.exists():
        looked = f" (looked in {folder})" if folder is not None else ""
        raise ConfigError(f"{where}: file {name} not found{looked}")
    if p.is_dir():
        raise ConfigError(f"{where}: {name} is a directory, not a file")
    if not p.is_file():
        raise ConfigError(f"{where}: {name} is not a regular file")
    if p.stat().st_size == 0:
        raise ConfigError(f"{where}: {name} is empty")
    return p


def read_toml(path, what: str, overrides=()) -> tuple[dict, str]:
    """(parsed document, text) of the TOML file at ``path``; ``what`` names it in errors
    ("config", "campaign", ...). A missing path, a directory, a special or empty file, bytes that
    are not UTF-8, malformed TOML (a duplicated key or table included) each get their own one-line
    ConfigError. ``overrides``: ``--set TABLE.KEY=VALUE`` items put into the document
    (``apply_overrides``); the text then ends with a comment that lists them."""
    p = Path(path)
    if not p.exists():
        raise ConfigError(f"{what} file not found: {p}")
    if p.is_dir():
        raise ConfigError(f"{what} {p}: is a directory, not a TOML file")
    if not p.is_file():
        raise ConfigError(f"{what} {p}: not a regular file")
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"cannot read {what} file {p}: {' '.join(str(exc).split())}") from None
    if not data.strip():
        raise ConfigError(f"{what} {p}: the file is empty")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{what} {p}: not a text file (not UTF-8)") from None
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{what} {p}: malformed TOML: {' '.join(str(exc).split())}") from None
    if overrides:
        apply_overrides(doc, overrides, what)
        text = text.rstrip("\n") + "\n\n# overridden on the command line:\n" + "".join(
            f"#   --set {item}\n" for item in overrides)
    return doc, text


# --------------------------------------------------------------------------- reference
def reference_markdown(documents) -> str:
    """Markdown tables of ``documents``: [(title, intro, tables, top_keys)]."""
    lines = []
    for title, intro, tables, top_keys in documents:
        lines += [f"## {title}", "", intro, ""]
        groups = ([("(top level)", top_keys, "", False)] if top_keys else []) + \
                 [(f"[{t.name}]", t.keys, t.doc, t.open) for t in tables]
        for head, keys, doc, is_open in groups:
            lines.append(f"### `{head}`" + (" (required)" if any(t.required and f"[{t.name}]" == head
                                                                  for t in tables) else ""))
            lines.append("")
            if doc:
                lines += [doc, ""]
            if is_open and not keys:
                continue
            lines += ["| key | allowed | bounds | default | meaning |", "|---|---|---|---|---|"]
            for k in keys:
                default = "required" if k.default is REQUIRED else ("unset" if k.default is None
                                                                     else f"`{_fmt_default(k)}`")
                unit = f" [{k.unit}]" if k.unit else ""
                lines.append(f"| `{k.name}` | {k.describe()} | {k.bounds()} | {default} | {k.doc}{unit} |")
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def _fmt_default(key: Key) -> str:
    """A default as written in a file: quantities with their bare unit (fields in Oe)."""
    v = key.default
    if key.kind in units.UNITS and isinstance(v, (int, float)) and math.isfinite(v):
        if key.kind == "field":
            v = units.tesla_to_oe(v)
        return f'"{v:.6g} {BARE_UNIT[key.kind]}"'
    return _fmt(v)


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v == math.inf:
        return "inf"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v) if not isinstance(v, (list, tuple)) else "[" + ", ".join(_fmt(x) for x in v) + "]"


REFERENCE_PATH = os.path.join("docs", "config_reference.md")


def config_reference() -> str:
    """The text of docs/config_reference.md: every table and key of the three TOML files."""
    from jaxsph import config, sweep
    from jaxsph.calibration import campaign

    head = ["# Configuration reference", "",
            "Generated from the declarations the validator uses (`python -m jaxsph.schema > "
            "docs/config_reference.md`); do not edit by hand.", "",
            "Every TOML file jaxsph reads uses one dialect. A physical quantity (type `length`, "
            "`field`, ...) is a string with its unit (`\"60 um\"`), a table `{value = 60, unit = \"um\"}`, "
            "or a bare number in the unit shown (SI, except field amplitudes `H0`, in Oe); defaults "
            "of quantities are shown in SI. Integers are accepted where a number is expected; nothing "
            "else is converted. Unknown tables and keys are errors. Every error is one line that starts "
            "with the dotted key and says what is allowed (`jaxsph` exits with status 2).", ""]
    run = reference_markdown([("Run config (`jaxsph run`)", "A simulation: the scene, the time "
                               "stepping, the output (examples/*.toml).", config.TABLES, ())])
    scenes = ["## Scenes of the run config", "",
              "The `[scene]` keys of each scene: the keyword arguments of its builder "
              "(`jaxsph.config.run_scenes()`), read from the builder's signature.", "",
              config.scene_reference_markdown()]
    camp = reference_markdown([("Calibration campaign (`jaxsph calibrate`)", "A fit of reduced-model "
                                "parameters to data (calibrate/rollers_vortex.toml, "
                                "calibrate/roller_full_model.toml); paths are relative to the "
                                "campaign file.", campaign.REFERENCE_TABLES, campaign.TOP_KEYS)])
    swp = reference_markdown([("Sweep config (`jaxsph sweep`)", "The reduced model over an (f, H0) "
                               "grid (calibrate/sweep_*.toml).", sweep.TABLES, ())])
    return "\n".join(head) + "\n" + "\n".join([run, "\n".join(scenes).rstrip() + "\n", camp, swp])


if __name__ == "__main__":  # python -m jaxsph.schema > docs/config_reference.md
    # the declarations import jaxsph.schema; use that module, not this __main__ copy of it
    from jaxsph.schema import config_reference as _reference

    print(_reference(), end="")
