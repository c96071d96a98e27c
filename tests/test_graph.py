"""The STC graph and Fig. 2's partially blocked mega cells."""
import numpy as np
from hypothesis import given, settings, strategies as st

from stc.graph import DOUBLE, E, FREE, N, S, SINGLE, TRIPLE, W, build_graph
from helpers import cell_components, components, graph


def centre(g):
    """The vertices of mega cell (1, 1) of a 6x6 map."""
    return [v for v in range(g.size) if tuple(g.mega[v]) == (1, 1)]


def dirs(g, v):
    return {d for d in range(4) if g.nbr[v, d] >= 0}


def test_all_free_map_is_a_grid_of_free_vertices():
    g = graph("....\n....\n....\n....")
    assert g.size == 4
    assert set(g.kind.tolist()) == {FREE}
    assert sum(int(u >= 0) for u in g.nbr.ravel()) == 2 * 4  # 4 undirected edges


def test_single_obstacle_connects_in_four_directions():  # Fig. 2a
    g = graph("...... ...... ..#... ...... ...... ......")
    [v] = centre(g)
    assert g.kind[v] == SINGLE
    assert dirs(g, v) == {N, E, S, W}


def test_double_obstacle_on_one_side_has_no_edge_towards_it():  # Fig. 2b
    g = graph("...... ...... ...... ..##.. ...... ......")
    [v] = centre(g)
    assert g.kind[v] == DOUBLE and g.side[v] == S
    assert dirs(g, v) == {N, E, W}


def test_triple_obstacle_connects_in_two_directions():  # Fig. 2c
    g = graph("...... ...... ...#.. ..##.. ...... ......")
    [v] = centre(g)
    assert g.kind[v] == TRIPLE
    assert dirs(g, v) == {N, W}


def test_diagonal_mega_cell_is_two_vertices():  # Fig. 2d
    g = graph("...... ...... ...#.. ..#... ...... ......")
    top, bottom = centre(g)
    assert g.name(top) == [1, 1, 0] and g.name(bottom) == [1, 1, 1]
    assert g.kind[top] == TRIPLE and g.kind[bottom] == TRIPLE
    assert dirs(g, top) == {N, W} and dirs(g, bottom) == {E, S}
    assert g.nbr[top, N] != g.nbr[bottom, N]
    assert g.vertex_by_name([1, 1, 1]) == bottom


def test_edge_needs_touching_free_cells_across_the_border():
    # Left mega cell has only its TL free, right one only its BR: no edge.
    g = graph(".### ###.")
    assert g.size == 2
    assert (g.nbr >= 0).sum() == 0


def test_odd_sizes_count_outside_cells_as_blocked():
    g = graph("... ... ...")
    assert (g.mega_rows, g.mega_cols) == (2, 2)
    kinds = {tuple(g.mega[v]): int(g.kind[v]) for v in range(g.size)}
    assert kinds == {(0, 0): FREE, (0, 1): DOUBLE, (1, 0): DOUBLE, (1, 1): TRIPLE}


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 14), st.integers(1, 14), st.floats(0, 0.6), st.integers(0, 2**31))
def test_graph_is_as_connected_as_the_free_cells(rows, cols, p, seed):
    free = np.random.default_rng(seed).random((rows, cols)) >= p
    g = build_graph(free)
    # every free cell belongs to exactly one vertex, blocked cells to none
    assert ((g.vertex_of_cell >= 0) == free).all()
    cell_comps = cell_components(free)
    vert_comps = components(g)
    assert len(cell_comps) == len(vert_comps)
    for comp in cell_comps:
        verts = {int(g.vertex_of_cell[x]) for x in comp}
        assert any(verts == vc for vc in vert_comps)
    # edges are symmetric
    for v in range(g.size):
        for d in range(4):
            u = g.nbr[v, d]
            if u >= 0:
                assert g.nbr[u, (d + 2) % 4] == v
