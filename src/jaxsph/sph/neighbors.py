"""Neighbour lists with a Verlet skin: jax-md's ``partition`` list, rebuilt by a faster cell search.

The list is built for radius ``cutoff + skin`` and only rebuilt when two particles could have
closed the skin since the last build, so most steps reuse it. jax-md's rule is "some particle
moved more than skin / 2". The cell-search rebuild uses the pairs the SPH passes read: fluid with
fluid and fluid with solid (solid rows sum over fluid neighbours only; solid-solid pairs are never
used), so it rebuilds when d_f + max(d_f, d_s) > skin, with d_f and d_s the largest fluid and solid
displacements. With walls only (d_s = 0) that is jax-md's rule; a colloid's members, which move
with its spin faster than the fluid, no longer trigger it alone (moving 220-roller scene: a
rebuild every ~13.5 steps instead of every 11, benchmarks/results_fluid_rollers_moving_cpu.json).

Inside a jitted scan the list is updated with ``nbrs.update(r)``; the overflow flag it raises
when the fixed capacity is exceeded is checked on the host between chunks (see
``integrate.Simulator``), which then reallocates with more room and redoes the chunk.

jax-md allocates the list (``partition.neighbor_list``, Dense format: an (N, K) index array
padded with N) and does the brute-force search of small scenes. For scenes with a cell list
the in-run rebuild is ours (``_CellSearch``), because jax-md's took half of the coupled step in
the 40,768-particle roller scene (4.0 s a rebuild on 2 CPU cores, every ~11 steps). It differs
from jax-md's in four ways, measured on that scene and the fluid box (benchmarks/bench_neighbors.py):
- the cell size is chosen at allocation: cells of at least the list radius and a 3 x 3 x 3
  stencil (jax-md's), or of half the radius and a 5 x 5 x 5 one, whichever gives fewer
  candidates a particle (stencil cells x the capacity of a cell). Small cells pad less where
  the particles are unevenly spread: the roller scene takes 125 x 11 = 1,375 candidates instead
  of 27 x 81 = 2,187; the uniform fluid box 27 x 35 = 945 instead of 125 x 11 = 1,375;
- candidate coordinates gathered as whole cell rows of a structure-of-arrays table, not one by
  one, and distances computed once (jax-md computes them twice);
- a candidate's slot in its row counted in two levels, within its cell (unrolled adds over the
  cell's capacity) and over the stencil's cells (a cumulative sum), instead of one cumulative sum
  over all candidates: a box3d rebuild 0.42 -> 0.22 s with the choice above, a roller-scene
  rebuild 0.58 -> 0.42 s (2 cores, benchmarks/bench_neighbors.py);
- particles visited in cell order, in blocks (``lax.map``), so the working set stays small.
The neighbour sets are the same as jax-md's (tests/sph/test_neighbors.py); only their order
within a row differs, which changes sums by round-off. ``NeighborSettings(rebuild="jax-md")``
switches back.

All directions are treated as periodic by the search; scene builders pad non-periodic
directions (behind the walls) by more than the cutoff so nothing interacts across them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import warnings

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.sph.fluid import block_rows
from jaxsph.sph.state import Static

# jax-md is imported where a list is made: its import runs jax code (~4 s on 2 cores) that
# reading a config, `--dry-run` and the CLI's error paths do not need


def __getattr__(name):  # neighbors.partition / neighbors.space, imported on first use
    if name in ("partition", "space"):
        import importlib

        return importlib.import_module(f"jax_md.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

REBUILDS = ("jaxsph", "jax-md")


@dataclasses.dataclass(frozen=True)
class NeighborSettings:
    skin: float  # Verlet skin [m]; the list radius is cutoff + skin
    capacity_multiplier: float = 1.25
    use_cell_list: bool = True
    rebuild: str = "jaxsph"  # in-run rebuild with a cell list: "jaxsph" (_CellSearch) or "jax-md"

    def __post_init__(self):
        if self.rebuild not in REBUILDS:
            raise ValueError(f"NeighborSettings.rebuild = {self.rebuild!r}; allowed: {', '.join(REBUILDS)}")


def default_settings(static: Static, *, skin_fraction: float | None = None) -> NeighborSettings:
    """A skin of ``skin_fraction`` x cutoff; brute force when the box is too small for cells.

    The default skin is 0.18 cutoff with a cell list and 0.25 without. A thinner skin means a
    narrower list (a cheaper step) but more rebuilds; with our cell search a rebuild is cheap
    enough that 0.18 is the better trade. In the 40,768-particle roller scene (2 CPU cores,
    same process, 40 steps from the step-3140 checkpoint of the 1 s run) skin 0.18 gave
    0.33 s a step against 0.42-0.45 s at 0.25 and 0.37 s at 0.12."""
    radius0 = static.cutoff * 1.25
    cells_ok = all(L >= 3.0 * radius0 for L in static.box) and static.n > 2000
    if skin_fraction is None:
        skin_fraction = 0.18 if cells_ok else 0.25
    return NeighborSettings(skin=skin_fraction * static.cutoff, use_cell_list=cells_ok)


class NeighborFn:
    """``allocate(r, extra_capacity)`` -> a jax-md ``NeighborList`` whose ``update`` rebuilds
    with ``_CellSearch`` when the list uses cells and ``settings.rebuild == "jaxsph"``."""

    def __init__(self, static: Static, settings: NeighborSettings):
        self.box = np.asarray(static.box, dtype=float)
        self.radius = float(static.cutoff + settings.skin)
        self.skin = float(settings.skin)
        self.n_fluid = int(static.n_fluid)
        self.settings = settings
        self._searches: dict = {}
        from jax_md import partition, space

        disp, _ = space.periodic(jnp.asarray(static.box))
        self.jaxmd = partition.neighbor_list(
            disp, jnp.asarray(static.box), r_cutoff=static.cutoff, dr_threshold=settings.skin,
            capacity_multiplier=settings.capacity_multiplier,
            disable_cell_list=not settings.use_cell_list, format=partition.Dense)

    def allocate(self, r, extra_capacity: int = 0):
        with _quiet_index_casts():
            nbrs = self.jaxmd.allocate(r, extra_capacity=extra_capacity)
        if nbrs.cell_list_fn is None or self.settings.rebuild != "jaxsph":
            return nbrs
        search = _CellSearch(self.box, self.radius, self.skin, np.asarray(r), width=nbrs.idx.shape[1],
                             n_fluid=self.n_fluid,
                             grow=1.0 + extra_capacity / max(nbrs.idx.shape[1] - extra_capacity, 1),
                             multiplier=self.settings.capacity_multiplier)
        # one search object per (stencil, capacity, width): the update function is a static field of
        # the list, so reusing it keeps jit from retracing when a list of the same shape is reallocated
        search = self._searches.setdefault((search.reach, search.capacity, search.width), search)
        return nbrs.set(update_fn=search.update)


def make_neighbor_fn(static: Static, settings: NeighborSettings) -> NeighborFn:
    """The neighbour-list function (``allocate``; lists carry ``update``) for this scene."""
    return NeighborFn(static, settings)


@contextlib.contextmanager
def _quiet_index_casts():
    """Silence one known warning raised while jax-md builds or updates a list: under float64 (x64)
    its cell-list scatter writes int64 indices into an int32 array, which jax flags as a
    FutureWarning on every trace. The values are indices below 2^31; the cast is harmless. Only
    that message is filtered, and only inside jax-md's calls, so jaxsph's own scatters still warn."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="scatter inputs have incompatible types", category=FutureWarning)
        yield


def allocate(neighbor_fn: NeighborFn, r, extra_capacity=0):
    """A new list for positions r (host side), with ``extra_capacity`` spare slots per particle."""
    return neighbor_fn.allocate(r, extra_capacity=extra_capacity)


# After an overflow the simulators reallocate with this much more room per particle, as a fraction
# of the width of the list that overflowed (at least GROWTH_MIN slots), and redo the chunk.
# The first list is already 1.25 x the fullest row at allocation; an overflow means a row has just
# crossed that, so a small step is enough; a narrower list steps faster (the roller pair's list grows
# from 222 to 273 slots rather than to 357 with a half-width step; benchmarks/bench_list_growth.py
# compares the step cost).
GROWTH = 0.125
GROWTH_MIN = 8
MAX_REALLOCATIONS = 10  # per chunk; 1.125^10 = 3.2x the width before the run is called unstable


def grown_extra_capacity(width: int, extra_capacity: int) -> int:
    """The extra capacity to reallocate with after a list ``width`` slots wide overflowed (see ``GROWTH``)."""
    return int(extra_capacity) + max(GROWTH_MIN, int(GROWTH * width))


def update(nbrs, r):
    """Update inside a traced step; no gradient flows through the integer index array."""
    with _quiet_index_casts():
        return nbrs.update(jax.lax.stop_gradient(r))


def _cell_ids_np(r, box, n):
    """Flat cell index of each position on a periodic grid of n cells per axis (host side)."""
    q = np.minimum((np.mod(r, box) / (np.asarray(box) / n)).astype(int), n - 1)
    return q @ np.array([int(np.prod(n[a + 1:])) for a in range(len(n))])


class _CellSearch:
    """The Dense-list rebuild on a periodic cell grid (see the module docstring).

    Cells have sides box / n with n = floor(reach box / radius) per axis, at least radius / reach,
    and a particle's candidates are the (2 reach + 1)^dim cells around its own; ``reach`` (1 or 2)
    is the one with fewer candidates at allocation unless given. jax-md only uses a cell list when
    the box is at least 3 radii across, so every axis has n >= 2 reach + 1 and the stencil never
    counts a cell twice. ``capacity`` particles fit in a cell: the fullest cell at allocation
    times the multiplier (and ``grow`` after an overflow); a fuller cell, or a particle with
    more than ``width`` neighbours, sets jax-md's overflow bits so the simulator reallocates
    and redoes the chunk."""

    def __init__(self, box, radius, skin, r0, *, width, n_fluid, grow, multiplier, reach=None):
        dim = len(box)
        options = []
        for m in (1, 2) if reach is None else (reach,):
            n = np.floor(m * np.asarray(box) / radius).astype(int)
            if np.all(n >= 2 * m + 1):
                fullest = int(np.bincount(_cell_ids_np(r0, box, n), minlength=int(np.prod(n))).max())
                capacity = int(math.ceil(fullest * multiplier * grow)) + 1
                options.append(((2 * m + 1) ** dim * capacity, m, n, capacity))
        if not options:
            raise ValueError(f"box {tuple(box)} too small for a cell search of radius {radius:.4g} "
                             f"(needs at least 3 radii per side)")
        _, self.reach, self.n, self.capacity = min(options, key=lambda o: o[:2])
        m = self.reach
        self.offsets = np.array(list(itertools.product(range(-m, m + 1), repeat=dim)), np.int32)
        self.strides = np.array([int(np.prod(self.n[a + 1:])) for a in range(dim)], np.int32)
        self.box, self.radius, self.width = box, float(radius), int(width)
        self.skin, self.n_fluid = float(skin), int(n_fluid)

    def update(self, r, nbrs, **kwargs):
        """jax-md's update contract; rebuild when a fluid-fluid or fluid-solid pair may have
        closed the skin: d_f + max(d_f, d_s) > skin (module docstring)."""
        box = jnp.asarray(self.box, r.dtype)
        d = r - nbrs.reference_position
        d = d - box * jnp.round(d / box)
        d2 = jnp.sum(d * d, axis=-1)
        d_f = jnp.sqrt(jnp.max(d2[:self.n_fluid]))
        d_s = jnp.sqrt(jnp.max(d2[self.n_fluid:])) if self.n_fluid < r.shape[0] else jnp.zeros((), r.dtype)
        moved = d_f + jnp.maximum(d_f, d_s) > self.skin

        from jax_md import partition

        def rebuild(nb):
            idx, most, fullest = self.search(r)
            err = nb.error.update(partition.PEC.NEIGHBOR_LIST_OVERFLOW, most > self.width)
            err = err.update(partition.PEC.CELL_LIST_OVERFLOW, fullest > self.capacity)
            return nb.set(idx=idx, reference_position=r, error=err)

        return jax.lax.cond(moved, rebuild, lambda nb: nb, nbrs)

    def search(self, r):
        """(idx (N, width) padded with N, the most neighbours of a particle, the fullest cell)."""
        N, dim = r.shape
        cap, K, B = self.capacity, self.width, min(block_rows(), N)  # particles per lax.map step
        ncell = int(np.prod(self.n))
        box = jnp.asarray(self.box, r.dtype)
        n = jnp.asarray(self.n, jnp.int32)
        rw = jnp.mod(r, box)
        q = jnp.clip(jnp.floor(rw / (box / n)).astype(jnp.int32), 0, n - 1)
        strides = jnp.asarray(self.strides)
        cell = q @ strides
        order = jnp.argsort(cell).astype(jnp.int32)
        sorted_cells = cell[order]
        ids = jnp.arange(ncell, dtype=jnp.int32)
        start = jnp.searchsorted(sorted_cells, ids, side="left").astype(jnp.int32)
        count = jnp.searchsorted(sorted_cells, ids, side="right").astype(jnp.int32) - start
        k = jnp.arange(cap, dtype=jnp.int32)
        members = jnp.where(k[None] < count[:, None], order[jnp.minimum(start[:, None] + k[None], N - 1)], N)
        rpad = jnp.concatenate([rw, jnp.zeros((1, dim), r.dtype)])
        coords = [rpad[:, a][members] for a in range(dim)]  # (ncell, cap) each
        offsets = jnp.asarray(self.offsets)
        n_blocks = -(-N // B)
        visit = jnp.concatenate([order, jnp.full((n_blocks * B - N,), N, jnp.int32)]).reshape(n_blocks, B)
        q_pad = jnp.concatenate([q, jnp.zeros((1, dim), jnp.int32)])
        r2 = self.radius ** 2

        def block(i):
            near = jnp.mod(q_pad[i][:, None, :] + offsets[None], n) @ strides  # (B, stencil) cells
            cand = members[near].reshape(B, -1)
            d2 = 0.0
            for a in range(dim):
                da = coords[a][near].reshape(B, -1) - rpad[i, a][:, None]
                da = da - box[a] * jnp.round(da / box[a])
                d2 = d2 + da * da
            hit = (d2 < r2) & (cand < N) & (cand != i[:, None])
            # a hit's slot = hits before it in its own cell + hits in the stencil's earlier cells
            by_cell = hit.reshape(B, -1, cap).astype(jnp.int32)
            within = [by_cell[:, :, 0]]
            for c in range(1, cap):
                within.append(within[-1] + by_cell[:, :, c])
            in_cell = within[-1]
            before = jnp.cumsum(in_cell, axis=1) - in_cell
            slot = (jnp.stack(within, axis=2) + before[:, :, None]).reshape(B, -1)
            target = jnp.where(hit, slot - 1, K)
            rows = jnp.full((B, K), N, jnp.int32).at[jnp.arange(B)[:, None], target].set(cand, mode="drop")
            return rows, before[:, -1] + in_cell[:, -1]

        rows, counts = jax.lax.map(block, visit)
        idx = jnp.full((N + 1, K), N, jnp.int32).at[visit.reshape(-1)].set(rows.reshape(-1, K))[:N]
        return idx, jnp.max(counts), jnp.max(count)
