"""Neighbour lists from jax-md (``jax_md.partition``) with a Verlet skin.

The list is built for radius ``cutoff + skin``; jax-md only rebuilds it when some particle
has moved more than skin / 2 since the last build, so most steps reuse it. Inside a jitted
scan the list is updated with ``nbrs.update(r)``; the overflow flag it raises when the fixed
capacity is exceeded is checked on the host between chunks (see ``integrate.Simulator``),
which then reallocates with more room and redoes the chunk.

All directions are treated as periodic by the search; scene builders pad non-periodic
directions (behind the walls) by more than the cutoff so nothing interacts across them.
We use jax-md's Dense format: an (N, K) index array padded with N.
"""

from __future__ import annotations

import contextlib
import dataclasses
import warnings

import jax
import jax.numpy as jnp
from jax_md import partition, space

from jaxsph.state import Static


@dataclasses.dataclass(frozen=True)
class NeighborSettings:
    skin: float  # Verlet skin [m]; the list radius is cutoff + skin
    capacity_multiplier: float = 1.25
    use_cell_list: bool = True


def default_settings(static: Static, *, skin_fraction: float = 0.25) -> NeighborSettings:
    """A skin of ``skin_fraction`` x cutoff; brute force when the box is too small for cells."""
    skin = skin_fraction * static.cutoff
    radius = static.cutoff + skin
    cells_ok = all(L >= 3.0 * radius for L in static.box) and static.n > 2000
    return NeighborSettings(skin=skin, use_cell_list=cells_ok)


def make_neighbor_fn(static: Static, settings: NeighborSettings):
    """A jax-md neighbour-list function (``allocate`` / ``update``) for this scene."""
    box = jnp.asarray(static.box)
    disp, _ = space.periodic(box)
    return partition.neighbor_list(
        disp,
        box,
        r_cutoff=static.cutoff,
        dr_threshold=settings.skin,
        capacity_multiplier=settings.capacity_multiplier,
        disable_cell_list=not settings.use_cell_list,
        format=partition.Dense,
    )


@contextlib.contextmanager
def _quiet_index_casts():
    """Silence one known warning raised while jax-md builds or updates a list: under float64 (x64)
    its cell-list scatter writes int64 indices into an int32 array, which jax flags as a
    FutureWarning on every trace. The values are indices below 2^31; the cast is harmless. Only
    that message is filtered, and only inside jax-md's calls, so jaxsph's own scatters still warn."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="scatter inputs have incompatible types", category=FutureWarning)
        yield


def allocate(neighbor_fn, r, extra_capacity=0):
    """A new list for positions r (host side), with ``extra_capacity`` spare slots per particle."""
    with _quiet_index_casts():
        return neighbor_fn.allocate(r, extra_capacity=extra_capacity)


def update(nbrs, r):
    """Update inside a traced step; no gradient flows through the integer index array."""
    with _quiet_index_casts():
        return nbrs.update(jax.lax.stop_gradient(r))
