"""Atomic checkpoints of a run (the full state, to resume from).

Checkpoint ``FILE.ckpt.h5`` (format ``jaxsph.checkpoint``, version 1)
----------------------------------------------------------------------
The full ``SimState`` (every leaf, under ``/state/<path>``, e.g. ``/state/particles.r``,
``/state/t``, ``/state/step``, exact dtype), ``/params/<name>``, and attributes
``config_toml``/``config_json``/``static_json``, ``dt``, ``n_steps``, ``step``,
``n_snapshots`` (snapshots the output held when the checkpoint was taken), ``run_id``,
``extra_json`` (driver bookkeeping: the neighbour-list capacity the run had grown to).
Every dataset carries ``sha256``, the SHA-256 of its array's bytes (with dtype and shape),
and the file's ``sha256`` attribute covers the bookkeeping attributes above; both are checked
when the checkpoint is read, so damaged bytes (not only a truncated file) are detected.

A new checkpoint is written to ``FILE.ckpt.h5.tmp``, fsynced and read back (checksums
verified); only then the current one becomes the spare ``FILE.ckpt.h5.prev`` and the new one
takes its place (``os.replace`` each), so a process killed at any point, or a latest checkpoint
damaged on disk afterwards, leaves a usable checkpoint: ``read_latest`` falls back to the spare
and says so.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import h5py
import numpy as np

from jaxsph.errors import InputError
from jaxsph.io import (FORMAT_VERSION, _fsync, _fsync_dir, _leaves_with_names, _np, _utc_now, _write_params,
                       fluid_state, static_to_json, unit_system_of)

CHECKPOINT_FORMAT = "jaxsph.checkpoint"


def spare_path(path) -> Path:
    """The previous checkpoint kept beside ``path`` (``FILE.ckpt.h5.prev``)."""
    path = Path(path)
    return path.with_name(path.name + ".prev")


def _sha256(arr) -> str:
    arr = np.ascontiguousarray(arr)
    return hashlib.sha256(f"{arr.dtype.str}{arr.shape}".encode() + arr.tobytes()).hexdigest()


_DIGESTED = ("run_id", "config_json", "static_json", "dt", "n_steps", "step", "n_snapshots", "extra_json")


def _attrs_sha256(attrs) -> str:
    """SHA-256 of the bookkeeping attributes a resume relies on."""
    return hashlib.sha256(json.dumps([repr(attrs.get(k)) for k in _DIGESTED]).encode()).hexdigest()


def _put(group, name, arr):
    arr = np.asarray(arr)
    group.create_dataset(name, data=arr).attrs["sha256"] = _sha256(arr)


@dataclasses.dataclass
class Checkpoint:
    """What ``read_checkpoint`` returns: host numpy arrays plus the run bookkeeping."""

    state_leaves: dict  # leaf path (e.g. "particles.r") -> np.ndarray
    params_leaves: dict  # name -> np.ndarray
    config_json: str
    config_toml: str
    static_json: str
    dt: float
    n_steps: int
    step: int
    n_snapshots: int
    run_id: str
    extra: dict = dataclasses.field(default_factory=dict)

    def restore_state(self, template):
        """Rebuild a state pytree shaped like ``template`` from the stored leaves.

        Raises ``InputError`` if a leaf is missing or its shape or dtype differs.
        """
        import jax  # here, not at the top: the CLI's --help and --dry-run do not load jax

        flat, treedef = jax.tree_util.tree_flatten_with_path(template)
        leaves = []
        for path, ref in flat:
            name = jax.tree_util.keystr(path).lstrip(".") or "value"
            if name not in self.state_leaves:
                raise InputError(f"checkpoint has no state leaf {name!r}")
            arr = self.state_leaves[name]
            ref_arr = np.asarray(ref)
            if arr.shape != ref_arr.shape or arr.dtype != ref_arr.dtype:
                hint = (" (a float64 checkpoint needs `jaxsph --x64 run ...`)"
                        if arr.dtype == np.float64 and ref_arr.dtype == np.float32 else "")
                raise InputError(f"checkpoint state leaf {name!r} is {arr.dtype}{list(arr.shape)} but "
                                 f"the scene gives {ref_arr.dtype}{list(ref_arr.shape)}{hint}")
            leaves.append(jax.numpy.asarray(arr))
        return jax.tree_util.tree_unflatten(treedef, leaves)


def write_checkpoint(path, *, state, params, static, config, dt: float, n_steps: int,
                     n_snapshots: int, run_id: str, extra: dict | None = None) -> Path:
    """Write a checkpoint atomically (temp file, fsync, ``os.replace``).

    ``extra``: driver bookkeeping (JSON-serialisable), returned as ``Checkpoint.extra``.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        a = f.attrs
        a["format"] = CHECKPOINT_FORMAT
        a["format_version"] = FORMAT_VERSION
        a["created"] = _utc_now()
        a["run_id"] = run_id
        a["config_toml"] = config.to_toml()
        a["config_json"] = config.to_json()
        a["static_json"] = static_to_json(static)
        a["dt"] = float(dt)
        a["n_steps"] = int(n_steps)
        a["step"] = int(_np(fluid_state(state).step))
        a["n_snapshots"] = int(n_snapshots)
        a["extra_json"] = json.dumps(extra or {}, sort_keys=True)
        a["sha256"] = _attrs_sha256(a)
        g = f.create_group("state")
        for name, leaf in _leaves_with_names(state):
            _put(g, name, _np(leaf))
        gp = f.create_group("params")
        _write_params(gp, params, unit_system_of(state))
        for name in gp:
            gp[name].attrs["sha256"] = _sha256(gp[name][()])
    _fsync(tmp)
    read_checkpoint(tmp)  # verified before it replaces anything
    if path.exists():
        os.replace(path, spare_path(path))
    os.replace(tmp, path)
    _fsync_dir(path.parent)
    return path


def remove_checkpoints(path) -> None:
    """Delete the checkpoint, its spare and a leftover temporary file."""
    path = Path(path)
    for p in (path, spare_path(path), path.with_name(path.name + ".tmp")):
        p.unlink(missing_ok=True)


def read_latest(path, say=print) -> Checkpoint:
    """The checkpoint at ``path``, or its spare when ``path`` is missing or damaged (``say`` gets a
    one-line notice naming the step resumed from; the damaged file is deleted so that the spare
    stays the spare). InputError when neither is usable."""
    path = Path(path)
    spare = spare_path(path)
    try:
        return read_checkpoint(path)
    except InputError as exc:
        if not spare.exists():
            raise
        first = str(exc)
    try:
        ck = read_checkpoint(spare)
    except InputError as exc:
        raise InputError(f"no usable checkpoint: {first}; the spare: {exc}") from None
    say(f"{first}; resuming from the previous checkpoint {spare.name} (step {ck.step})")
    path.unlink(missing_ok=True)
    os.replace(spare, path)
    return ck


def read_checkpoint(path) -> Checkpoint:
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise InputError(f"checkpoint {path} not found") from None
    except OSError as exc:
        raise InputError(f"checkpoint {path} is unreadable ({' '.join(str(exc).split())})") from None
    try:
        with f:
            return _read(f, path)
    except InputError:
        raise
    except Exception as exc:  # damaged bytes surface as OSError, KeyError, ValueError ... from h5py
        raise InputError(f"checkpoint {path} is damaged ({type(exc).__name__}: "
                         f"{' '.join(str(exc).split())[:200]})") from None


def _read(f, path) -> Checkpoint:
    a = f.attrs
    if a.get("format") != CHECKPOINT_FORMAT:
        raise InputError(f"{path} is not a jaxsph checkpoint (format {a.get('format')!r})")
    if int(a.get("format_version", -1)) != FORMAT_VERSION:
        raise InputError(f"{path}: checkpoint format version {a.get('format_version')} is not "
                         f"supported (expected {FORMAT_VERSION})")
    if a.get("sha256") != _attrs_sha256(a):
        raise InputError(f"checkpoint {path} is damaged (its attributes do not match their checksum)")
    leaves = {}
    for group in ("state", "params"):
        leaves[group] = {}
        for k in f[group]:
            ds = f[group][k]
            arr = ds[()]
            want = ds.attrs.get("sha256")
            if want is None or _sha256(arr) != want:
                raise InputError(f"checkpoint {path} is damaged ({group}/{k}: "
                                 f"{'no checksum' if want is None else 'checksum mismatch'})")
            leaves[group][k] = arr
    return Checkpoint(
        state_leaves=leaves["state"], params_leaves=leaves["params"],
        config_json=str(a["config_json"]), config_toml=str(a["config_toml"]),
        static_json=str(a["static_json"]), dt=float(a["dt"]), n_steps=int(a["n_steps"]),
        step=int(a["step"]), n_snapshots=int(a["n_snapshots"]), run_id=str(a["run_id"]),
        extra=json.loads(a.get("extra_json", "{}")))
