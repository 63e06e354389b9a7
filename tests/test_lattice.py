"""The FCC lattice (``dshaft.lattice``): neighbour vectors and orientations,
coordination, bond vectors, node volume, periodicity, subsets, bad input."""

import itertools

import numpy as np
import pytest

from dshaft import lattice
from dshaft.errors import InputError


def test_neighbour_vectors_and_rotations():
    # The 12 FCC neighbours: every permutation of (+-1, +-1, 0) in half-cell units,
    # HALF_VECTORS one of each +/- pair.
    expected = {p for p in itertools.permutations((1, 1, 0))}
    expected = {tuple(s * v for s, v in zip(signs, p))
                for p in expected for signs in itertools.product((1, -1), repeat=3)}
    assert {tuple(v) for v in lattice.NEIGHBOUR_VECTORS} == expected
    assert len(lattice.HALF_VECTORS) == 6
    assert not {tuple(v) for v in lattice.HALF_VECTORS} & {
        tuple(-v) for v in lattice.HALF_VECTORS}
    # Each orientation is a proper rotation taking its crystal axis to z.
    axes = {"100": [0, 0, 1], "111": [1, 1, 1], "110": [1, 1, 0]}
    for name, rot in lattice.ROTATIONS.items():
        assert np.allclose(rot @ rot.T, np.eye(3), atol=1e-15)
        assert np.linalg.det(rot) == pytest.approx(1.0)
        axis = np.asarray(axes[name], float)
        assert np.allclose(rot @ axis / np.linalg.norm(axis), [0, 0, 1], atol=1e-15)


@pytest.mark.parametrize("orientation", ["100", "110", "111"])
def test_bonds_have_spacing_length_and_match_positions(orientation):
    lat = lattice.fcc_box((3, 3, 3), 0.1, orientation)
    assert np.allclose(np.linalg.norm(lat.bond_vector, axis=1), 0.1)
    # Without periodicity every bond vector is the difference of its end positions.
    diff = lat.position[lat.bond_j] - lat.position[lat.bond_i]
    assert np.allclose(diff, lat.bond_vector, atol=1e-12)
    # No bond listed twice.
    pairs = {tuple(sorted(p)) for p in zip(lat.bond_i, lat.bond_j)}
    assert len(pairs) == lat.n_bonds


@pytest.mark.parametrize("orientation,cells",
                         [("100", (3, 3, 3)), ("110", (3, 3, 3)), ("111", (3, 3, 6))])
def test_fully_periodic_lattice_has_twelve_neighbours(orientation, cells):
    lat = lattice.fcc_box(cells, 0.05, orientation, (True, True, True))
    assert np.all(lat.coordination() == 12)
    # sum_j e_j e_j^T = 4 d^2 I at every node (PHYSICS.md section 1).
    tensor = np.zeros((3, 3))
    node = 0
    for sign, idx in ((1, lat.bond_i == node), (-1, lat.bond_j == node)):
        for v in lat.bond_vector[idx]:
            tensor += np.outer(v, v)
    assert np.allclose(tensor, 4 * 0.05**2 * np.eye(3))


def test_cubic_block_node_count_and_volume():
    lat = lattice.fcc_box((20, 20, 20), 0.1)
    assert lat.n_nodes == 32_000
    assert lat.node_volume == pytest.approx(0.1**3 / np.sqrt(2))
    # Nodes fill the box at the FCC density: 4 per cubic cell of edge sqrt(2) d.
    assert lat.n_nodes * lat.node_volume == pytest.approx(np.prod(lat.box))


@pytest.mark.parametrize("orientation,layer", [
    ("100", 1 / np.sqrt(2)), ("110", 0.5), ("111", np.sqrt(2.0 / 3.0))])
def test_layer_spacing_along_z_follows_the_orientation(orientation, layer):
    # Atomic planes normal to z: d_hkl of FCC with a = sqrt(2) d, d = 1 here.
    lat = lattice.fcc_box((2, 2, 3), 1.0, orientation)
    z_layers = np.unique(np.round(lat.position[:, 2], 9))
    assert len(z_layers) >= 3
    assert np.allclose(np.diff(z_layers), layer)


def test_subset_reindexes_bonds():
    lat = lattice.fcc_box((3, 3, 3), 0.1)
    keep = lat.position[:, 2] < 0.2
    sub = lat.subset(keep)
    assert sub.n_nodes == keep.sum()
    assert sub.bond_i.max() < sub.n_nodes and sub.bond_j.max() < sub.n_nodes
    diff = sub.position[sub.bond_j] - sub.position[sub.bond_i]
    assert np.allclose(diff, sub.bond_vector)


def test_bad_input():
    with pytest.raises(InputError, match="orientation"):
        lattice.fcc_box((2, 2, 2), 0.1, "110x")
    with pytest.raises(InputError, match="spacing"):
        lattice.fcc_box((2, 2, 2), -0.1)
    with pytest.raises(InputError, match="multiple of 3"):
        lattice.fcc_box((2, 2, 4), 0.1, "111", (False, False, True))
