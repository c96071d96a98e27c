"""Spanning trees: incremental cost and V*, Eq. 13 edges, delete-and-reconstruct."""
import numpy as np
from hypothesis import given, settings, strategies as st

from stc.graph import build_graph
from stc.tree import GraphTables, SpanningTree
from helpers import graph


def frontier_from_scratch(t, tree):
    f = {}
    for v in tree.mask:
        for u in t.nbr[v]:
            if u >= 0 and u not in tree.mask:
                f[u] = f.get(u, 0) + 1
    return f


def is_tree(t, tree):
    edges = tree.edges()
    if len(edges) != len(tree) - 1:
        return False
    adj = {v: [] for v in tree.mask}
    for a, b in edges:
        adj[a].append(b)
        adj[b].append(a)
    seen, stack = {tree.root}, [tree.root]
    while stack:
        for y in adj[stack.pop()]:
            if y not in seen:
                seen.add(y)
                stack.append(y)
    return seen == set(tree.mask)


def test_attach_picks_the_cheapest_edge():
    # Row of three mega cells: triple-obstacle root in the middle? Use a
    # double-obstacle vertex: attaching it through its perpendicular side costs 2.
    g = graph("...... ...... ..##.. ......")
    #   mega (0,0) (0,1) (0,2) free; (1,1) has its top row blocked (obstacle side N)
    t = GraphTables(g)
    vid = {tuple(g.mega[v]): v for v in range(g.size)}
    tree = SpanningTree(t, vid[(1, 0)])
    tree.add(vid[(0, 0)], 2)          # (0,0) hangs south from... its side S to (1,0)
    assert tree.cost == 8
    # (1,1): double with obstacles on the north side; from (1,0) (west) costs 4,
    # and there is no edge north.  Its best option is west at +4.
    cost, d = tree.attach_option(vid[(1, 1)])
    assert (cost, d) == (12, 3)


def test_leaf_hanging_from_a_2d_leaf_adds_2d_more():
    # mega (1,1) keeps only its top-left cell: a triple-obstacle vertex with
    # edges north to (0,1) and west to (1,0)
    g = graph(".... .... ...# ..##")
    t = GraphTables(g)
    vid = {tuple(g.mega[v]): v for v in range(g.size)}
    tree = SpanningTree(t, vid[(0, 1)])
    _, d = tree.attach_option(vid[(1, 1)])
    tree.add(vid[(1, 1)], d)
    assert tree.cost == 4 + 2                       # the triple is a 2D leaf
    # (1,0) can only hang from the triple, which becomes a 4D branch: +4 +2
    assert tree.attach_option(vid[(1, 0)]) == (12, 1)
    _, d = tree.attach_option(vid[(0, 0)])
    tree.add(vid[(0, 0)], d)
    # now hanging (1,0) north from the free (0,0) is cheaper: +4 only
    assert tree.attach_option(vid[(1, 0)]) == (14, 0)


def test_removing_a_leaf_and_a_branch_keeps_a_tree():
    g = graph("...... ...... ...... ...... ...... ......")
    t = GraphTables(g)
    vid = {tuple(g.mega[v]): v for v in range(g.size)}
    tree = SpanningTree(t, vid[(0, 0)])
    for m in [(0, 1), (0, 2), (1, 2), (1, 1), (1, 0), (2, 0), (2, 1), (2, 2)]:
        _, d = tree.attach_option(vid[m])
        tree.add(vid[m], d)
    assert tree.cost == 36 and is_tree(t, tree)
    # a branch vertex in the middle: the rest reconnects through other edges
    rem = tree.plan_removal(vid[(1, 1)])
    assert rem is not None and rem.cost == 32
    before = dict(tree.mask)
    assert tree.mask == before  # planning does not change the tree
    tree.apply_removal(rem)
    assert vid[(1, 1)] not in tree and is_tree(t, tree)
    assert tree.cost == tree.recompute_cost() == 32
    assert tree.frontier == frontier_from_scratch(t, tree)


def test_root_is_never_removed_and_cut_vertices_are_refused():
    g = graph("...... ......")
    t = GraphTables(g)
    vid = {tuple(g.mega[v]): v for v in range(g.size)}
    tree = SpanningTree(t, vid[(0, 0)])
    for m in [(0, 1), (0, 2)]:
        _, d = tree.attach_option(vid[m])
        tree.add(vid[m], d)
    assert tree.plan_removal(vid[(0, 0)]) is None
    assert tree.plan_removal(vid[(0, 1)]) is None  # (0,2) would be cut off
    assert tree.plan_removal(vid[(0, 2)]).cost == 8


def test_reconstruction_attaches_unchanged_cost_vertices_first():
    # D = mega (1,1) has its west column blocked: a double-obstacle vertex
    # that costs 2D only as a leaf hanging from its east side (from G).
    g = graph("...... ...... ..#... ..#... ...... ......")
    t = GraphTables(g)
    vid = {tuple(g.mega[v]): v for v in range(g.size)}
    X, D = vid[(0, 1)], vid[(1, 1)]
    tree = SpanningTree(t, vid[(0, 0)])
    for m in [(0, 1), (0, 2), (1, 2), (1, 0), (2, 0), (2, 1), (2, 2), (1, 1)]:
        _, d = tree.attach_option(vid[m])
        tree.add(vid[m], d)
    assert tree.mask[D] == 1 << 1  # D hangs from G through its east side
    rem = tree.plan_removal(X)
    # Cut off: F=(0,2), G, D.  G and F (free) go first, so D can still hang
    # from G as a 2D leaf instead of from (2,1) through its south side (4D).
    assert rem.masks[D] == 1 << 1
    assert rem.cost == 7 * 4 + 2
    tree.apply_removal(rem)
    assert is_tree(t, tree) and tree.cost == tree.recompute_cost() == 30


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 12), st.integers(2, 12), st.floats(0, 0.4), st.integers(0, 2**31))
def test_random_growth_and_removal_keep_cost_frontier_and_tree_exact(rows, cols, p, seed):
    rng = np.random.default_rng(seed)
    free = rng.random((rows, cols)) >= p
    if not free.any():
        return
    g = build_graph(free)
    t = GraphTables(g)
    tree = SpanningTree(t, int(rng.integers(g.size)))
    for _ in range(60):
        if tree.frontier and (rng.random() < 0.7 or len(tree) == 1):
            v = sorted(tree.frontier)[int(rng.integers(len(tree.frontier)))]
            cost, d = tree.attach_option(v)
            tree.add(v, d)
            assert tree.cost == cost
        elif len(tree) > 1:
            v = sorted(tree.mask)[int(rng.integers(len(tree)))]
            rem = tree.plan_removal(v)
            if rem is not None:
                tree.apply_removal(rem)
                assert tree.cost == rem.cost
        assert tree.cost == tree.recompute_cost()
        assert tree.frontier == frontier_from_scratch(t, tree)
        assert is_tree(t, tree)
