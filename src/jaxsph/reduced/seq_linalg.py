"""Cholesky factor / solve that stay *unbatched* under ``jax.vmap`` (one LAPACK call per member).

Why: on the CPU backend jaxlib's batched LAPACK kernels (``lapack_spotrf_ffi``,
``lapack_strsm_ffi`` with a batch dimension) split the batch over XLA's intra-op thread pool
and block their own pool thread until the pieces are done. Two such calls at once on a small
pool can wait on each other for ever; with several host devices
(``--xla_force_host_platform_device_count``) the sharded sweeps hung this way (see
``reduced.solve.unbatched_cholesky``). Here the batched form of each function is a ``lax.map``
over the batch: every LAPACK call has no batch dimension and runs on the calling thread.

A plain ``lax.map`` over a batch axis that jit shards over devices would make each device
loop over the *whole* batch (the partitioner gathers the mapped axis). The map is therefore
wrapped in ``jax.experimental.custom_partitioning``: each device runs the map over its own
shard of the batch (batch axis sharded as the first operand's, every other axis replicated).
Nested vmaps merge their batch axes into one before the map.

Differentiation: ``custom_vmap`` functions are not meant to be differentiated in reverse
mode here; ``reduced.solve.spd_solver`` only factors ``stop_gradient(a)`` and uses the solve inside
``jax.lax.custom_linear_solve``, which differentiates implicitly without differentiating the
solve itself (its derivative is one more solve with the same factor).
"""

from __future__ import annotations

import string

import jax
import jax.numpy as jnp
from jax.custom_batching import custom_vmap
from jax.experimental.custom_partitioning import custom_partitioning
from jax.sharding import NamedSharding, PartitionSpec


def _batch_axis(arg_shapes, mesh):
    """The mesh axis (or axes) that shards the leading (batch) axis of the first sharded operand,
    None if none does or the batch does not split evenly over it."""
    for s in arg_shapes:
        spec = getattr(s.sharding, "spec", ())
        if len(spec) and spec[0] is not None:
            names = spec[0] if isinstance(spec[0], tuple) else (spec[0],)
            size = 1
            for nm in names:
                size *= mesh.shape[nm]
            return spec[0] if s.shape[0] % size == 0 else None
    return None


def _mapped(fun, n_args, ndims, out_like):
    """lax.map of ``fun`` over the leading axis of its ``n_args`` operands, partitioned along it."""

    def run(*xs):
        return jax.lax.map(lambda t: fun(*t), xs)

    cp = custom_partitioning(run)

    def infer(mesh, arg_shapes, result_shape):
        return NamedSharding(mesh, PartitionSpec(_batch_axis(arg_shapes, mesh)))

    def partition(mesh, arg_shapes, result_shape):
        spec = PartitionSpec(_batch_axis(arg_shapes, mesh))
        return mesh, run, NamedSharding(mesh, spec), tuple(NamedSharding(mesh, spec) for _ in arg_shapes)

    # Shardy rule: a shared batch factor "b", every other axis its own factor; the result has
    # the axes of operand ``out_like``
    letters = iter(string.ascii_lowercase.replace("b", ""))
    dims = [["b"] + [next(letters) for _ in range(nd - 1)] for nd in ndims]
    rule = ", ".join(" ".join(d) for d in dims) + " -> " + " ".join(dims[out_like])
    cp.def_partition(partition=partition, infer_sharding_from_operands=infer, sharding_rule=rule)
    return cp


def sequential(fun, out_like=0):
    """``fun`` (arrays -> one array shaped like operand ``out_like``), batched by a partitioned
    ``lax.map`` instead of by vmapping its body."""

    def batched(axis_size, in_batched, *xs):
        xs = [x if bt else jnp.broadcast_to(x, (axis_size,) + x.shape) for x, bt in zip(xs, in_batched)]
        return many(*xs), True

    def many(*xs):  # leading axis = batch
        return _mapped(fun, len(xs), tuple(x.ndim for x in xs), out_like)(*xs)

    many = custom_vmap(many)

    @many.def_vmap
    def _nested(axis_size, in_batched, *xs):  # vmap of the batched form: one merged batch axis
        xs = [x if bt else jnp.broadcast_to(x, (axis_size,) + x.shape) for x, bt in zip(xs, in_batched)]
        inner = xs[0].shape[1]
        out = many(*[x.reshape((axis_size * inner,) + x.shape[2:]) for x in xs])
        return out.reshape((axis_size, inner) + out.shape[1:]), True

    one = custom_vmap(fun)
    one.def_vmap(batched)
    return one


_cho_factor = sequential(lambda a: jax.scipy.linalg.cho_factor(a, lower=True)[0])
_cho_solve = sequential(lambda c, b: jax.scipy.linalg.cho_solve((c, True), b), out_like=1)


def cho_factor(a):
    """Lower Cholesky factor of one SPD matrix a (n, n); one unbatched LAPACK call per member under vmap.
    Not differentiable (neither mode): use it on a ``stop_gradient`` matrix inside
    ``jax.lax.custom_linear_solve``, as ``reduced.solve.spd_solver`` does."""
    return _cho_factor(a)


def cho_solve(c, b):
    """a^-1 b from the lower factor c of a (``cho_factor``), b (n,) or (n, k); unbatched under vmap.
    Not differentiable, not even in b (see ``cho_factor``)."""
    return _cho_solve(c, b)
