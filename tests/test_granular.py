"""Unbonded grains at scale: the granular pack (no start overlap, or a set one),
a run on the cell-list neighbour search against the same run on all pairs, its
momentum kept, and the bench's size row."""

import numpy as np
import pytest

import dshaft
from dshaft import neighbors
from dshaft.errors import InputError


def _min_clearance(scene):
    ref, r = scene.config.reference, scene.config.radius
    d = np.linalg.norm(ref[:, None] - ref[None], axis=-1) - (r[:, None] + r[None])
    return np.min(d[np.triu_indices(len(r), 1)])


def test_pack_starts_without_overlap_or_with_the_overlap_asked_for():
    loose = dshaft.scenes.granular_pack(cells=(5, 4, 3), jitter=0.9, polydispersity=0.3,
                                        seed=2)
    assert loose.n_particles == 60 and _min_clearance(loose) > 0
    tight = dshaft.scenes.granular_pack(cells=(4, 4, 4), gap=-0.01, jitter=0.0,
                                        polydispersity=0.0)
    assert _min_clearance(tight) == pytest.approx(-2 * 0.005 * 0.01, rel=1e-9)
    for bad, field in ((dict(gap=-0.5), "gap"), (dict(jitter=1.0), "jitter"),
                       (dict(contact="linear"), "kn"), (dict(cells=(0, 2, 2)), "cells")):
        with pytest.raises(InputError, match=field):
            dshaft.scenes.granular_pack(**bad)


def test_cell_list_run_matches_all_pairs_and_keeps_momentum(monkeypatch):
    """A colliding 6^3 pack for 300 steps: the run on the cell-list search and on
    all pairs agree to round-off (the same pairs, summed in another slot order),
    and no external force means the total momentum stays what it was."""
    scene = dshaft.scenes.granular_pack(cells=(6, 6, 6), gap=0.02, velocity=2.0,
                                        restitution=0.8, seed=3)
    mass = np.asarray(scene.params["mass"])
    every = list(range(scene.n_particles))
    out = {}
    for name, threshold in (("all_pairs", 10**9), ("cells", 0)):
        monkeypatch.setattr(neighbors, "CELL_LIST_MIN", threshold)
        r = dshaft.run(scene, n_steps=300, dtype="float64", receivers={"velocity": every},
                       energy=["kinetic", "dissipated"])
        assert neighbors.uses_cells(r.final.state.contacts.neighbours) == (threshold == 0)
        out[name] = r
    v = {k: np.asarray(r.receivers["velocity"]) for k, r in out.items()}
    np.testing.assert_allclose(v["cells"], v["all_pairs"], rtol=0, atol=1e-12)
    momentum = np.einsum("n,tnk->tk", mass, v["cells"])
    np.testing.assert_allclose(momentum, momentum[:1].repeat(len(momentum), 0),
                               atol=1e-12 * np.abs(mass[:, None] * v["cells"][0]).sum())
    # They did collide: energy went into the dashpots.
    assert float(np.asarray(out["cells"].energy["dissipated"])[-1]) > 0


def test_granular_bench_row_counts_the_grid_contacts():
    """The bench's pre-compressed 8^3 pack lists exactly its 3 s^2 (s - 1) face
    pairs (the diagonal ones are beyond the list's reach), and names its times."""
    from dshaft.bench import granular

    row = granular.size_row(512)
    assert row["particles"] == 512 and row["contacts"] == 3 * 64 * 7
    for key in ("build_s", "rebuild_s", "step_s", "particle_steps_per_s"):
        assert row[key] > 0
    assert isinstance(row["lammps_step_s"], (float, str))


@pytest.mark.parametrize("threshold", [10**9, 0], ids=["all_pairs", "cell_list"])
def test_critical_step_candidates_match_brute_force_without_an_n_by_n_table(
        monkeypatch, threshold):
    """The critical time step's contact candidates (pairs closer than 1.5 (r_i +
    r_j)) come from the neighbour search: the same pairs as an N x N comparison,
    on a polydisperse pack, by all pairs and by the cell list."""
    from dshaft.mechanics import timestep

    monkeypatch.setattr(neighbors, "CELL_LIST_MIN", threshold)
    scene = dshaft.scenes.granular_pack(cells=(7, 7, 7), gap=0.05, polydispersity=0.4,
                                        seed=4)
    i, j, unit = timestep._contact_candidates(scene.config)
    ref, r = scene.config.reference, scene.config.radius
    d = np.linalg.norm(ref[:, None] - ref[None], axis=-1)
    bi, bj = np.nonzero(np.triu(d < 1.5 * (r[:, None] + r[None]), 1))
    assert len(bi) > scene.n_particles and set(zip(i, j)) == set(zip(bi, bj))
    np.testing.assert_allclose(np.linalg.norm(unit, axis=1), 1.0, rtol=1e-12)
