"""The cell-search rebuild (neighbors._CellSearch) against jax-md's own rebuild."""

import types

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.sph import neighbors


def _static(box, cutoff, n, n_fluid=None):
    return types.SimpleNamespace(box=tuple(box), cutoff=cutoff, n=n, n_fluid=n if n_fluid is None else n_fluid)


def _sets(idx):
    idx = np.asarray(idx)
    return [frozenset(row[row < len(idx)].tolist()) for row in idx]


def _lists(box, cutoff, r, rebuild, n_fluid=None):
    st = _static(box, cutoff, len(r), n_fluid)
    settings = neighbors.NeighborSettings(skin=0.25 * cutoff, rebuild=rebuild)
    fn = neighbors.make_neighbor_fn(st, settings)
    return fn, fn.allocate(r)


def _clustered(rng, box, n, dim):
    """Uniform particles plus a dense clump (cells far from evenly filled) and a row on a side."""
    r = rng.uniform(0, 1, (n, dim)) * box
    r[: n // 10] = box * 0.3 + rng.normal(0, 0.02, (n // 10, dim)) * box
    r[n // 10: n // 10 + 50, 0] = box[0] * (1 - 1e-7)  # on the periodic seam
    return np.mod(r, box).astype(np.float32)


@pytest.mark.parametrize("dim,box,n", [(3, (6.0, 5.0, 4.0), 3000), (2, (14.0, 9.0), 2500), (3, (3.5, 6.0, 6.0), 2200)])
def test_cell_search_finds_the_same_neighbours_as_jax_md(dim, box, n):
    # (3.5, 6, 6): an axis only 6 cells across, so the 5-cell stencil nearly wraps around it
    box = np.asarray(box)
    rng = np.random.default_rng(dim + n)
    r0 = _clustered(rng, box, n, dim)
    cutoff = 0.9
    ours_fn, ours = _lists(box, cutoff, r0, "jaxsph")
    ref_fn, ref = _lists(box, cutoff, r0, "jax-md")
    assert ours.update_fn is not ref.update_fn  # the two really are different rebuilds
    # move every particle by more than skin / 2 so both lists rebuild, across the seam too
    r1 = jnp.mod(r0 + rng.normal(0, 0.3, r0.shape).astype(np.float32), box)
    a = jax.jit(neighbors.update)(ours, r1)
    b = jax.jit(neighbors.update)(ref, r1)
    assert not bool(a.did_buffer_overflow) and not bool(b.did_buffer_overflow)
    assert np.array_equal(np.asarray(a.reference_position), np.asarray(r1))
    sa, sb = _sets(a.idx), _sets(b.idx)
    assert sa == sb
    # either stencil (3 cells of the radius across, or 5 of half of it) finds the same sets; the
    # list's own is the one with fewer candidates a particle
    cands = {}
    for reach in (1, 2):
        s = neighbors._CellSearch(box, cutoff * 1.25, 0.25 * cutoff, r0, width=ours.idx.shape[1], n_fluid=n,
                                  grow=1.0, multiplier=1.25, reach=reach)
        c = jax.jit(neighbors.update)(ours.set(update_fn=s.update), r1)
        assert not bool(c.did_buffer_overflow) and _sets(c.idx) == sb, reach
        cands[reach] = len(s.offsets) * s.capacity
    own = ours.update_fn.__self__
    assert len(own.offsets) * own.capacity == min(cands.values())
    assert sum(map(len, sa)) > 20 * n  # the lists are not trivially empty
    # brute force on a sample: every pair within the list radius, periodic
    radius = cutoff * 1.25
    for i in range(0, n, 97):
        d = np.asarray(r1) - np.asarray(r1)[i]
        d -= box * np.round(d / box)
        truth = set(np.flatnonzero(np.sum(d * d, 1) < radius ** 2).tolist()) - {i}
        assert sa[i] == truth


def test_cell_search_rebuilds_only_past_half_the_skin():
    box = np.asarray((6.0, 6.0, 6.0))
    r0 = np.random.default_rng(1).uniform(0, 6, (2500, 3)).astype(np.float32)
    _, nb = _lists(box, 0.9, r0, "jaxsph")
    skin = 0.25 * 0.9
    small = jnp.asarray(r0).at[7, 0].add(0.45 * skin)
    big = jnp.asarray(r0).at[7, 0].add(0.55 * skin)
    upd = jax.jit(neighbors.update)
    assert np.array_equal(np.asarray(upd(nb, small).reference_position), r0)
    assert np.array_equal(np.asarray(upd(nb, big).reference_position), np.asarray(big))
    # a move across the periodic seam counts by its minimum image, not the wrapped jump
    seam = jnp.asarray(r0).at[7, 0].set(5.999).at[8, 0].set(0.001)
    _, nb2 = _lists(box, 0.9, np.asarray(seam), "jaxsph")
    hop = seam.at[7, 0].set(0.0005)
    assert np.array_equal(np.asarray(upd(nb2, hop).reference_position), np.asarray(seam))


def _moved(r, which, dist, rng):
    """r with the particles ``which`` moved by ``dist`` each in random directions."""
    u = rng.normal(size=(len(which), r.shape[1]))
    return jnp.asarray(r).at[which].add((dist * u / np.linalg.norm(u, axis=1, keepdims=True)).astype(r.dtype))


def test_cell_search_rebuilds_when_a_fluid_fluid_or_fluid_solid_pair_may_close_the_skin():
    """2,000 fluid particles then 500 solid ones (moving colloid members): solid-solid pairs are
    never read, so the rule is d_f + max(d_f, d_s) > skin, not max(d) > skin / 2."""
    box = np.asarray((6.0, 6.0, 6.0))
    rng = np.random.default_rng(4)
    r0 = rng.uniform(0, 6, (2500, 3)).astype(np.float32)
    nf, skin = 2000, 0.25 * 0.9
    _, nb = _lists(box, 0.9, r0, "jaxsph", n_fluid=nf)
    upd = jax.jit(neighbors.update)
    fluid, solid = np.arange(nf), np.arange(nf, 2500)
    kept = lambda r: np.array_equal(np.asarray(upd(nb, r).reference_position), r0)
    assert kept(_moved(r0, solid, 0.95 * skin, rng))  # solids alone, far past skin / 2
    assert not kept(_moved(r0, fluid[:1], 0.55 * skin, rng))  # a fluid pair may have closed it
    both = _moved(np.asarray(_moved(r0, fluid, 0.2 * skin, rng)), solid, 0.75 * skin, rng)
    assert kept(both)  # 0.2 + 0.75 of the skin
    assert not kept(_moved(np.asarray(both), fluid[:1], 0.1 * skin, rng))  # 0.3 + 0.75
    # the list kept for ``both`` still holds every fluid-fluid and fluid-solid pair in the cutoff
    r = np.asarray(both)
    sets = _sets(nb.idx)
    for i in range(0, 2500, 11):
        d = r - r[i]
        d -= box * np.round(d / box)
        near = set(np.flatnonzero(np.sum(d * d, 1) < 0.9 ** 2).tolist()) - {i}
        if i >= nf:
            near = {j for j in near if j < nf}
        assert near <= sets[i], i


def test_cell_search_raises_jax_md_overflow_flags():
    box = np.asarray((6.0, 6.0, 6.0))
    rng = np.random.default_rng(2)
    r0 = rng.uniform(0, 6, (2500, 3)).astype(np.float32)
    _, nb = _lists(box, 0.9, r0, "jaxsph")
    # everyone piles into one corner: cells over capacity
    piled = jnp.asarray(np.mod(r0 * 0.2, box))
    out = jax.jit(neighbors.update)(nb, piled)
    assert bool(out.did_buffer_overflow)
    assert int(out.error.code) & int(neighbors.partition.PEC.CELL_LIST_OVERFLOW)
    # a list 10 slots wide: more neighbours than slots, cells within capacity
    narrow = neighbors._CellSearch(box, 0.9 * 1.25, 0.25 * 0.9, r0, width=10, n_fluid=len(r0),
                                     grow=1.0, multiplier=1.25)
    thin = nb.set(idx=nb.idx[:, :10], update_fn=narrow.update)
    out = jax.jit(neighbors.update)(thin, jnp.asarray(np.mod(r0 + 0.3, box)))
    assert int(out.error.code) == int(neighbors.partition.PEC.NEIGHBOR_LIST_OVERFLOW)
    # and an unpiled rebuild does not flag
    ok = jax.jit(neighbors.update)(nb, jnp.asarray(np.mod(r0 + 0.3, box)))
    assert not bool(ok.did_buffer_overflow)


def test_reallocating_the_same_shape_reuses_the_update_function():
    box = np.asarray((6.0, 6.0, 6.0))
    r0 = np.random.default_rng(3).uniform(0, 6, (2500, 3)).astype(np.float32)
    fn, a = _lists(box, 0.9, r0, "jaxsph")
    b = fn.allocate(r0)
    assert a.update_fn == b.update_fn  # same static field: jit does not retrace


def test_unknown_rebuild_is_refused():
    with pytest.raises(ValueError, match="rebuild"):
        neighbors.NeighborSettings(skin=0.1, rebuild="fast")


def test_overflow_growth_is_an_eighth_of_the_width_with_a_floor():
    # the 3 dx roller pair's list: 222 slots, grown by an eighth (a half-width step would add 111)
    assert neighbors.grown_extra_capacity(222, 0) == 27
    assert neighbors.grown_extra_capacity(222, 27) == 54  # extra capacity accumulates
    assert neighbors.grown_extra_capacity(20, 0) == neighbors.GROWTH_MIN
    # enough reallocations to reach 3x the width before a run is called unstable
    assert (1 + neighbors.GROWTH) ** neighbors.MAX_REALLOCATIONS > 3.0
