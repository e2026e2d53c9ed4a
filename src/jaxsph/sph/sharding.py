"""The fluid over several devices: the particle axis split over a 1-D device mesh.

``ShardedSimulator`` is ``integrate.Simulator`` with its two jitted programs (the chunk of steps
and the priming pass) compiled for a ``jax.sharding.Mesh`` of N devices. Inside them every
per-particle array (positions, velocities, densities, masses, accelerations, neighbour rows) is
constrained to ``PartitionSpec("particles")``: device k owns a contiguous block of about n / N
particle rows and computes their neighbour rows, pair sums and updates; XLA's SPMD partitioner
inserts the communication (an all-gather of the positions, velocities, densities and pressures
that neighbour rows on other blocks read, all-reduces for the chunk's maxima). The step itself
is the one-device step, unchanged, so the sharded run gives the one-device result to round-off.

Where XLA cannot split: a loop over row blocks (``fluid.pair_pass`` above one block of
``fluid.block_rows()`` rows, the list rebuild's ``lax.map``) runs every block on every device.
The programs run with the mesh as JAX's context mesh, so such a loop can read the device count
(``jax.sharding.get_abstract_mesh().shape["particles"]``) and lay its blocks out as (devices,
blocks per device, rows per block) under ``vmap``: each device then walks only its own blocks.

Why this scheme rather than spatial slabs with halo exchange (``shard_map``): it needs no
second copy of the physics, no particle migration between slabs and no per-slab neighbour
lists, and every feature of the step (walls, shifting, volume conservation, the list rebuild)
works at once. What it costs: each device receives every particle's state each step (the
all-gather), so the traffic per device does not shrink with N; slabs would send only a halo
one cutoff thick. On one host with fast links (several GPUs) that all-gather is small next to
the pair pass (about 40 bytes a particle a step against ~100 neighbour reads a particle);
across hosts, slabs would scale further.

Particle counts that N does not divide: inside the programs XLA splits an uneven axis itself
(the last block is padded internally and the padding never enters a sum). Between calls the
neighbour list, which stays on the devices split by rows, is stored with rows padded to a
multiple of N (``n_padded``); those extra rows are sliced off before the step sees the list.
States go in and come out as ordinary n-particle states (replicated on every device of the
mesh), so ``advance``, ``prime`` and ``allocate`` are used exactly as ``Simulator``'s.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxsph.errors import ConfigError
from jaxsph.sph import neighbors
from jaxsph.sph.integrate import Simulator
from jaxsph.sph.state import Params, SimState, Static

AXIS = "particles"  # the mesh axis the particle rows are split along


def select_devices(devices: int | Sequence) -> list:
    """The devices to run on: the first ``devices`` of ``jax.devices()`` for an int, or the given
    list. ConfigError when the count is not a positive integer or more devices are asked for than
    are visible."""
    if isinstance(devices, (int, np.integer)) and not isinstance(devices, bool):
        visible = jax.devices()
        if devices < 1:
            raise ConfigError(f"devices = {devices}: must be a positive integer")
        if devices > len(visible):
            hint = (" (on CPU, set XLA_FLAGS=--xla_force_host_platform_device_count=N before jax is imported)"
                    if visible[0].platform == "cpu" else "")
            raise ConfigError(f"devices = {devices}: only {len(visible)} {visible[0].platform} device(s) "
                              f"are visible{hint}")
        return list(visible[:devices])
    devices = list(devices)
    if not devices or not all(isinstance(d, jax.Device) for d in devices):
        raise ConfigError(f"devices = {devices!r}: give a positive integer or a non-empty list of jax devices")
    return devices


class ShardedSimulator(Simulator):
    """``Simulator`` over several devices (see the module docstring).

    >>> sim = ShardedSimulator(scene.static, scene.params, dt, devices=2)
    >>> nbrs = sim.allocate(scene.state)
    >>> state, nbrs, info = sim.advance(scene.state, nbrs, 100)

    devices: a count (the first ones of ``jax.devices()``; with several processes,
    ``jax.distributed.initialize()`` first, then the count covers every process's devices)
    or a list of devices.
    """

    def __init__(self, static: Static, params: Params, dt: float, *, devices: int | Sequence,
                 settings: neighbors.NeighborSettings | None = None,
                 max_reallocations: int = neighbors.MAX_REALLOCATIONS):
        super().__init__(static, params, dt, settings=settings, max_reallocations=max_reallocations)
        self.devices = select_devices(devices)
        self.mesh = Mesh(np.array(self.devices), (AXIS,))
        self.rows = NamedSharding(self.mesh, PartitionSpec(AXIS))
        self.whole = NamedSharding(self.mesh, PartitionSpec())
        n_dev = len(self.devices)
        self.n_padded = -(-static.n // n_dev) * n_dev
        one_device_chunk, one_device_prime = self._chunk, self._prime  # traced inside the programs below
        n = static.n
        self.params = self._place(params, lambda x: self.whole)

        def split(tree):
            # per-particle leaves split by rows (an uneven split is fine inside a program), the rest whole
            return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(
                x, self.rows if jnp.ndim(x) and x.shape[0] == n else self.whole), tree)

        def whole(tree):
            return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(x, self.whole), tree)

        def stored_list(nbrs):  # the list as kept between calls: rows padded to n_padded, split
            return jax.tree.map(lambda x: jax.lax.with_sharding_constraint(
                x, self.rows if jnp.ndim(x) and x.shape[0] == self.n_padded else self.whole), self._pad(nbrs))

        def chunk(state, nbrs, params, dt, n_steps):
            state, nbrs, stats = one_device_chunk(split(state), split(self._unpad(nbrs)), params, dt, n_steps)
            return whole(state), stored_list(nbrs), whole(stats)

        def prime(state, nbrs, params):
            return whole(one_device_prime(split(state), split(self._unpad(nbrs)), params))

        self._chunk_program = jax.jit(chunk, static_argnames=("n_steps",))
        self._chunk = self._in_mesh(self._chunk_program)
        self._prime = self._in_mesh(jax.jit(prime))

    def _in_mesh(self, program):
        """``program`` called with the mesh as JAX's context mesh (``jax.set_mesh``): code traced inside
        can read the device count along the particle axis (``jax.sharding.get_abstract_mesh()``), e.g.
        to lay out row blocks so that each device's rows form blocks of their own."""
        def call(*args, **kwargs):
            with jax.set_mesh(self.mesh):
                return program(*args, **kwargs)
        return call

    def chunk_hlo(self, state: SimState, nbrs, n_steps: int) -> str:
        """The compiled chunk program for these arguments as XLA HLO text, whose shapes are per device:
        how the work is split can be read there. The program ``advance`` runs is reused, not compiled again."""
        with jax.set_mesh(self.mesh):
            return self._chunk_program.lower(self._place_state(state), nbrs, self.params, self.dt,
                                             n_steps).compile().as_text()

    # ------------------------------------------------------------------ padding of the stored list
    def _pad(self, tree):
        extra = self.n_padded - self.static.n
        if extra == 0:
            return tree
        pad = lambda x: jnp.concatenate([x, jnp.zeros((extra,) + x.shape[1:], x.dtype)])
        return jax.tree.map(lambda x: pad(x) if jnp.ndim(x) and x.shape[0] == self.static.n else x, tree)

    def _unpad(self, tree):
        n = self.static.n
        return jax.tree.map(lambda x: x[:n] if jnp.ndim(x) and x.shape[0] == self.n_padded else x, tree)

    def _place(self, tree, sharding_of):
        """Every leaf as a global array with ``sharding_of(leaf)``; leaves already placed so are kept."""
        def put(x):
            target = sharding_of(x)
            if isinstance(x, jax.Array) and x.sharding == target:
                return x
            host = np.asarray(x)
            return jax.make_array_from_callback(host.shape, target, lambda index: host[index])
        return jax.tree.map(put, tree)

    # ------------------------------------------------------------------ Simulator's interface
    def allocate(self, state: SimState):
        """A neighbour list for ``state``, built from a host copy on this process's default device (every
        process builds the same list), then stored split by rows."""
        nbrs = self._pad(super().allocate(jax.tree.map(np.asarray, state)))
        return self._place(nbrs, lambda x: self.rows if jnp.ndim(x) and x.shape[0] == self.n_padded
                           else self.whole)

    def _place_state(self, state: SimState) -> SimState:
        return self._place(state, lambda x: self.whole)

    def prime(self, state: SimState, nbrs) -> SimState:
        return self._prime(self._place_state(state), nbrs, self.params)

    def advance(self, state: SimState, nbrs, n_steps: int):
        """Run ``n_steps`` on the mesh; the same contract as ``Simulator.advance``."""
        return super().advance(self._place_state(state), nbrs, n_steps)
