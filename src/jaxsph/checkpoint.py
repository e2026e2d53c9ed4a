"""Atomic checkpoints of a run (the full state, to resume from).

Checkpoint ``FILE.ckpt.h5`` (format ``jaxsph.checkpoint``, version 1)
----------------------------------------------------------------------
The full ``SimState`` (every leaf, under ``/state/<path>``, e.g. ``/state/particles.r``,
``/state/t``, ``/state/step``, exact dtype), ``/params/<name>``, and attributes
``config_toml``/``config_json``/``static_json``, ``dt``, ``n_steps``, ``step``,
``n_snapshots`` (snapshots the output held when the checkpoint was taken), ``run_id``,
``extra_json`` (driver bookkeeping: the neighbour-list capacity the run had grown to).
It is written to ``FILE.ckpt.h5.tmp``, fsynced and moved over the old checkpoint with
``os.replace``: a process killed mid-write leaves the previous checkpoint intact.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import h5py
import jax
import numpy as np

from jaxsph.errors import InputError
from jaxsph.io import (FORMAT_VERSION, _fsync, _fsync_dir, _leaves_with_names, _np, _utc_now, _write_params,
                       fluid_state, static_to_json)

CHECKPOINT_FORMAT = "jaxsph.checkpoint"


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
        g = f.create_group("state")
        for name, leaf in _leaves_with_names(state):
            g.create_dataset(name, data=_np(leaf))
        _write_params(f.create_group("params"), params)
    _fsync(tmp)
    os.replace(tmp, path)
    _fsync_dir(path.parent)
    return path


def read_checkpoint(path) -> Checkpoint:
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except FileNotFoundError:
        raise InputError(f"checkpoint {path} not found") from None
    except OSError as exc:
        raise InputError(f"checkpoint {path} is unreadable ({' '.join(str(exc).split())})") from None
    with f:
        a = f.attrs
        if a.get("format") != CHECKPOINT_FORMAT:
            raise InputError(f"{path} is not a jaxsph checkpoint (format {a.get('format')!r})")
        if int(a.get("format_version", -1)) != FORMAT_VERSION:
            raise InputError(f"{path}: checkpoint format version {a.get('format_version')} is not "
                             f"supported (expected {FORMAT_VERSION})")
        return Checkpoint(
            state_leaves={k: f["state"][k][()] for k in f["state"]},
            params_leaves={k: f["params"][k][()] for k in f["params"]},
            config_json=str(a["config_json"]), config_toml=str(a["config_toml"]),
            static_json=str(a["static_json"]), dt=float(a["dt"]), n_steps=int(a["n_steps"]),
            step=int(a["step"]), n_snapshots=int(a["n_snapshots"]), run_id=str(a["run_id"]),
            extra=json.loads(a.get("extra_json", "{}")))
