"""FCC lattice generation: coordination, bond vectors, node volume, periodicity."""

import numpy as np
import pytest

from dshaft import lattice
from dshaft.errors import InputError


@pytest.mark.parametrize("orientation", ["100", "111"])
def test_bonds_have_spacing_length_and_match_positions(orientation):
    lat = lattice.fcc_box((3, 3, 3), 0.1, orientation)
    assert np.allclose(np.linalg.norm(lat.bond_vector, axis=1), 0.1)
    # Without periodicity every bond vector is the difference of its end positions.
    diff = lat.position[lat.bond_j] - lat.position[lat.bond_i]
    assert np.allclose(diff, lat.bond_vector, atol=1e-12)
    # No bond listed twice.
    pairs = {tuple(sorted(p)) for p in zip(lat.bond_i, lat.bond_j)}
    assert len(pairs) == lat.n_bonds


@pytest.mark.parametrize("orientation,cells", [("100", (3, 3, 3)), ("111", (3, 3, 6))])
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


def test_111_orientation_puts_cube_diagonal_along_z():
    lat = lattice.fcc_box((2, 2, 3), 1.0, "111")
    z_layers = np.unique(np.round(lat.position[:, 2], 9))
    assert np.allclose(np.diff(z_layers), np.sqrt(2.0 / 3.0))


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
