"""Neighbour lists (``dshaft.neighbors``): every touching pair listed against brute
force as particles move, overflow flagged when particles crowd, history carried
across slot orders."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dshaft import neighbors

RADIUS = 0.01


def _listed_pairs(nbrs):
    idx = np.asarray(neighbors.partner_index(nbrs))
    n = idx.shape[0]
    return {(i, int(j)) for i in range(n) for j in idx[i] if j < n}


@pytest.mark.parametrize("cells", [False, True], ids=["all_pairs", "cell_list"])
def test_neighbour_list_contains_every_touching_pair(cells):
    """Random spheres jiggled six times; with the cell list, two of them also
    leave the box the grid was made for (hashed back into it periodically)."""
    rng = np.random.default_rng(1)
    n = 40
    radius = RADIUS * rng.uniform(0.5, 1.0, n)
    pos = rng.uniform(-0.04, 0.04, (n, 3))
    nbrs = neighbors.allocate(radius, pos, cells=cells)
    assert neighbors.uses_cells(nbrs) == cells
    step = jax.jit(neighbors.update)
    for k in range(6):
        dist = np.linalg.norm(pos[:, None] - pos[None], axis=-1)
        touching = {
            (i, j)
            for i in range(n)
            for j in range(n)
            if i != j and dist[i, j] < radius[i] + radius[j]
        }
        listed = _listed_pairs(nbrs)
        assert touching and touching <= listed
        cutoff, skin = neighbors.contact_cutoff(radius)
        assert all(dist[i, j] < cutoff + 2 * skin for i, j in listed)
        assert not bool(neighbors.overflowed(nbrs))
        pos = pos + rng.normal(0.0, 0.1 * RADIUS, pos.shape)
        if k == 2:  # a touching pair flies off together, far beyond the box
            pos[:2] = np.array([[0.3, -0.2, 0.5], [0.3 + 1.5 * RADIUS, -0.2, 0.5]])
        nbrs = step(nbrs, jnp.asarray(pos))


def test_overflow_is_flagged_when_particles_crowd():
    pos = np.array(
        [[0.0, 0, 0], [10 * RADIUS, 0, 0], [20 * RADIUS, 0, 0], [30 * RADIUS, 0, 0]]
    )
    nbrs = neighbors.allocate(np.full(4, RADIUS), pos)
    assert neighbors.capacity(nbrs) == 1
    crowded = np.array(
        [[0.0, 0, 0], [1.9 * RADIUS, 0, 0], [0, 1.9 * RADIUS, 0], [0, 0, 1.9 * RADIUS]]
    )
    assert bool(
        neighbors.overflowed(jax.jit(neighbors.update)(nbrs, jnp.asarray(crowded)))
    )
    big = neighbors.allocate(np.full(4, RADIUS), pos, capacity=3)
    assert neighbors.capacity(big) == 3
    assert not bool(neighbors.overflowed(neighbors.update(big, jnp.asarray(crowded))))


def test_remap_history_matches_partners_across_slot_orders():
    n = 5
    old = jnp.asarray([[1, 3, 5], [0, 5, 5], [4, 5, 5], [0, 5, 5], [2, 5, 5]])
    new = jnp.asarray(
        [[3, 2, 1, 5], [5, 5, 5, 5], [4, 5, 5, 5], [0, 4, 5, 5], [3, 2, 5, 5]]
    )
    value = jnp.asarray(np.arange(15, dtype=float).reshape(n, 3)) + 1.0
    vector = jnp.stack([value, -value, 2 * value], -1)
    out = neighbors.remap_history(old, new, {"s": value, "v": vector})
    expected = np.array(
        [[2, 0, 1, 0], [0, 0, 0, 0], [7, 0, 0, 0], [10, 0, 0, 0], [0, 13, 0, 0]], float
    )
    np.testing.assert_array_equal(np.asarray(out["s"]), expected)
    np.testing.assert_array_equal(np.asarray(out["v"])[..., 1], -expected)


def _update_memory(side, cells=None):
    """(N, bytes of the jitted update's working memory: XLA's figure, compiled and
    not run) for spheres on two interleaved jittered grids of side^3 points."""
    g = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    pos = np.concatenate([g, g + 0.5]) * 2.2 * RADIUS
    pos = pos + np.random.default_rng(0).normal(0.0, 0.05 * RADIUS, pos.shape)
    n = pos.shape[0]
    nbrs = neighbors.allocate(np.full(n, RADIUS), pos, cells=cells)
    assert not bool(neighbors.overflowed(nbrs))
    if cells is None:
        assert neighbors.uses_cells(nbrs) == (n >= neighbors.CELL_LIST_MIN)
    compiled = jax.jit(neighbors.update).lower(nbrs, jnp.asarray(pos)).compile()
    return n, compiled.memory_analysis().temp_size_in_bytes


def test_cell_list_memory_is_linear_in_the_particles():
    """8 times the spheres (1,024 to 8,192, the latter past ``CELL_LIST_MIN`` so
    chosen automatically): the cell-list update's working memory grows about 8
    times (all pairs: 64 times)."""
    n1, small = _update_memory(8, cells=True)
    n2, large = _update_memory(16)
    assert n2 == 8 * n1
    assert large < 12 * small
