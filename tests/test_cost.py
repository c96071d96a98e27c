"""Fig. 3's estimated costs."""
from stc.cost import vertex_cost
from stc.graph import DOUBLE, E, FREE, N, S, SINGLE, TRIPLE, W

ALL = range(16)


def test_free_and_single_obstacle_costs_never_change():
    assert {vertex_cost(FREE, -1, m) for m in ALL} == {4}
    assert {vertex_cost(SINGLE, -1, m) for m in ALL} == {6}


def test_double_obstacle_leaf_perpendicular_to_its_obstacle_side_costs_2():
    # obstacles along the south side: the edge north is perpendicular to it
    assert vertex_cost(DOUBLE, S, 1 << N) == 2
    assert vertex_cost(DOUBLE, S, 1 << E) == 4
    assert vertex_cost(DOUBLE, S, 1 << W) == 4
    assert vertex_cost(DOUBLE, S, 1 << N | 1 << E) == 4
    assert vertex_cost(DOUBLE, W, 1 << E) == 2
    assert vertex_cost(DOUBLE, W, 1 << N) == 4


def test_triple_obstacle_costs_2_as_a_leaf_else_4():
    assert vertex_cost(TRIPLE, -1, 1 << N) == 2
    assert vertex_cost(TRIPLE, -1, 1 << W) == 2
    assert vertex_cost(TRIPLE, -1, 1 << N | 1 << W) == 4


def test_lone_vertex_costs_as_its_cheapest_leaf():
    assert vertex_cost(DOUBLE, N, 0) == 2
    assert vertex_cost(TRIPLE, -1, 0) == 2
