"""stc.walk: a robot's closed walk inside its own cells, and its shortening."""
from collections import deque

import numpy as np
from hypothesis import given, settings, strategies as st

from stc.graph import build_graph
from stc.trajectory import coverage_path, coverage_walk
from stc.tree import GraphTables, SpanningTree
from stc.walk import ClosedWalk
from helpers import grid


def full_tree(g, root):
    """A spanning tree of root's whole component."""
    tree = SpanningTree(GraphTables(g), root)
    while tree.frontier:
        v = min(tree.frontier)
        _, d = tree.attach_option(v)
        tree.add(v, d)
    return tree


def paths(free, root=0):
    g = build_graph(free)
    tree = full_tree(g, root)
    start = g.unit_cells(root)[0]
    stc, short = (coverage_path(g, tree.mask, root, start),
                  coverage_path(g, tree.mask, root, start, shorten=True))
    walk = coverage_walk(g, tree.mask, root, start)
    assert walk.length == len(stc) and walk.cells() == stc   # what the agents measure
    walk.shorten()
    assert walk.length == len(short) and walk.cells() == short
    # the moves' bookkeeping (positions and edges of the stretches they changed) is exact
    fresh = ClosedWalk(list(walk.seq))
    assert walk.pos == fresh.pos and walk.edge == fresh.edge
    return stc, short


def _ways(cells):
    idx = {c: i for i, c in enumerate(cells)}
    dist = []
    for s in cells:
        d = {s: 0}
        q = deque([s])
        while q:
            r, c = x = q.popleft()
            for y in ((r - 1, c), (r + 1, c), (r, c - 1), (r, c + 1)):
                if y in idx and y not in d:
                    d[y] = d[x] + 1
                    q.append(y)
        dist.append([d[c] for c in cells])
    return dist


def optimum(cells):
    """The shortest closed walk through all of ``cells`` (inside them): the
    shortest Hamiltonian cycle of their way lengths, by Held-Karp."""
    cells = sorted(cells)
    n = len(cells)
    if n == 1:
        return 1
    dist = _ways(cells)
    best = {(1, 0): 0}
    for _ in range(n - 1):
        nxt = {}
        for (m, j), v in best.items():
            for k in range(n):
                if not m >> k & 1:
                    key = (m | 1 << k, k)
                    if v + dist[j][k] < nxt.get(key, 1 << 30):
                        nxt[key] = v + dist[j][k]
        best = nxt
    return min(v + dist[j][0] for (_, j), v in best.items())


def check_walk(stc, short):
    assert short[0] == stc[0]
    assert set(short) == set(stc)
    for a, b in zip(short, short[1:] + short[:1] if len(short) > 1 else []):
        assert abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1   # closed, moves between neighbours
    assert len(short) <= len(stc)


def test_a_detour_of_the_stc_tour_is_cut_to_the_shortest_closed_walk():
    stc, short = paths(grid(".#. ... #.."))
    check_walk(stc, short)
    assert len(short) < len(stc)
    assert len(short) == optimum(set(stc))


def test_wholly_free_mega_cells_keep_their_hamiltonian_tour():
    stc, short = paths(np.ones((6, 8), dtype=bool))
    assert short == stc and len(stc) == 48


def test_the_lead_in_is_kept_in_front():
    g = build_graph(grid("..... ..... ....."))
    tree = full_tree(g, 0)
    lead = [(9, 9), (9, 8)]   # any cells: the walk only follows them
    short = coverage_path(g, tree.mask, 0, (0, 0), lead, shorten=True)
    assert short[:2] == lead and short[2:] == coverage_path(g, tree.mask, 0, (0, 0), shorten=True)


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 9), st.integers(1, 9), st.floats(0, 0.45), st.integers(0, 2**31))
def test_the_shortened_walk_covers_the_same_cells_closed_and_never_longer(rows, cols, p, seed):
    free = np.random.default_rng(seed).random((rows, cols)) >= p
    if not free.any():
        return
    stc, short = paths(free)
    check_walk(stc, short)
    cells = set(stc)
    # A closed walk on the grid alternates the two chessboard colours.
    black = sum((r + c) % 2 == 0 for r, c in cells)
    if len(cells) > 1:
        assert len(short) >= 2 * max(black, len(cells) - black)
    if len(cells) <= 11:
        assert len(short) >= optimum(cells)
