"""Rules 1-3 (auction vertex), sleep mode and the bids of Algorithm 3."""
import numpy as np

from agents.agent import Agent, AgentConfig
from agents.auctioneer import (PsuCache, choose_rule1, choose_rule2, removable,
                               rule1_candidates)
from stc.roots import Root
from helpers import build_state

FREE6 = " ".join(["........"] * 6)  # 3 x 4 mega cells, all free


def test_rule1_prefers_unassigned_unchanged_cost_vertices():
    # (0,1) is free; (1,0) has a blocked cell pair (double obstacle): changed cost.
    text = "........ ........ ........ ##...... ........ ........"
    g, t, trees, view, vid = build_state(text, {0: [(0, 0)], 1: [(2, 3)]})
    cands, _ = rule1_candidates(trees[0], view, t)
    assert cands == [vid[(0, 1)]]
    # once (0,1) is taken by someone else, the changed-cost vertex is next
    view._move(vid[(0, 1)], -1, 1)
    assert rule1_candidates(trees[0], view, t)[0] == [vid[(1, 0)]]


def test_rule1_picks_the_vertex_farthest_from_the_other_trees():  # Eq. 10
    g, t, trees, view, vid = build_state(FREE6, {0: [(1, 1)], 1: [(1, 3)]})
    cands, _ = rule1_candidates(trees[0], view, t)
    assert set(cands) == {vid[(0, 1)], vid[(1, 0)], vid[(1, 2)], vid[(2, 1)]}
    psu = PsuCache(g.pos, 0)
    # (1,0) is the neighbour farthest from robot 1's tree at (1,3)
    assert choose_rule1(cands, psu, view, list(trees[0].mask)) == vid[(1, 0)]
    vals = dict(zip(cands, psu.values(cands, view, list(trees[0].mask))))
    d = lambda a, b: float(np.hypot(*(g.pos[vid[a]] - g.pos[vid[b]])))
    assert abs(vals[vid[(1, 2)]] - d((1, 2), (1, 3))) < 1e-9


def test_psu_cache_follows_the_award_log():
    from protocol.messages import Award
    g, t, trees, view, vid = build_state(FREE6, {0: [(1, 1)], 1: [(1, 3)]})
    psu = PsuCache(g.pos, 0)
    cands, _ = rule1_candidates(trees[0], view, t)
    own = list(trees[0].mask)
    psu.values(cands, view, own)
    # robot 1 wins (0,3); the cached sums must equal fresh ones
    view.apply(Award(1, vid[(0, 3)], 1, 8, -1, 0))
    got = psu.values(cands, view, own)
    fresh = PsuCache(g.pos, 0).values(cands, view, own)
    assert np.allclose(got, fresh, rtol=0, atol=1e-9)


def test_rule2_takes_a_removable_vertex_of_the_costliest_neighbour():
    # robot 0 owns one vertex; robot 1 owns a row of four next to it.
    text = " ".join(["........"] * 4)
    g, t, trees, view, vid = build_state(text, {0: [(1, 0)], 1: [(0, 0), (0, 1), (0, 2), (0, 3)]})
    trees[0].add(vid[(1, 1)], 3)
    view._move(vid[(1, 1)], -1, 0)
    view.cost[0] = trees[0].cost  # 8 against 16
    roots = [vid[(1, 0)], vid[(0, 0)]]
    alive = [True, True]
    # neighbours of robot 0 owned by robot 1: (0,0) is its start, (0,1) is a cut
    # vertex of robot 1's row; (0,1) is removable? no: (0,0) would be cut off.
    assert not removable(view.owner, t, vid[(0, 1)], 1)
    assert choose_rule2(0, trees[0], view, t, roots, g.pos, alive) is None
    # give robot 1 a second row so (0,1) becomes removable
    text = " ".join(["........"] * 6)
    g, t, trees, view, vid = build_state(
        text, {0: [(2, 0), (2, 1)], 1: [(0, 0), (0, 1), (0, 2), (1, 2), (1, 1), (1, 0)]})
    roots = [vid[(2, 0)], vid[(0, 0)]]
    assert view.cost == [8, 24]
    got = choose_rule2(0, trees[0], view, t, roots, g.pos, alive)
    # candidates (1,0) and (1,1) are both removable with P_sa 24: Rule 3 picks
    # the one nearest robot 0's tree {(2,0),(2,1)}: a tie broken by vertex id.
    assert got in (vid[(1, 0)], vid[(1, 1)])
    assert got == min(vid[(1, 0)], vid[(1, 1)])


def test_rule3_prefers_the_vertex_nearest_the_auctioneers_tree():  # Eq. 12
    text = " ".join(["........"] * 6)
    g, t, trees, view, vid = build_state(
        text, {0: [(2, 0), (2, 1), (2, 2)], 1: [(0, 3), (1, 3), (1, 2), (1, 1), (0, 1), (0, 2)]})
    roots = [vid[(2, 0)], vid[(0, 3)]]
    # robot 0's neighbours owned by robot 1: (1,1) and (1,2); both removable;
    # (1,1) is nearer the centre of robot 0's tree {(2,0),(2,1),(2,2)}? Both are
    # at equal summed distance from it except for symmetry: compute directly.
    got = choose_rule2(0, trees[0], view, t, roots, g.pos, [True, True])
    own = g.pos[[vid[m] for m in [(2, 0), (2, 1), (2, 2)]]]
    dist = {m: np.sqrt(((own - g.pos[vid[m]]) ** 2).sum(1)).sum() for m in [(1, 1), (1, 2)]}
    nearest = min(dist, key=lambda m: (dist[m], vid[m]))
    assert dist[(1, 1)] != dist[(1, 2)]
    assert got == vid[nearest]


def test_sleep_when_no_neighbour_owner_is_costlier_than_joining_it():
    text = " ".join(["........"] * 2)
    # equal rows: robot 1's cost 8 is not above robot 0's 4 + 4 -> sleep
    g, t, trees, view, vid = build_state(text, {0: [(0, 0)], 1: [(0, 1), (0, 2)]})
    roots = [vid[(0, 0)], vid[(0, 1)]]
    assert view.cost == [4, 8]
    assert choose_rule2(0, trees[0], view, t, roots, g.pos, [True, True]) is None
    # one more vertex for robot 1 and taking (0,1)... is its root: still none;
    # robot 1's (0,2) is not adjacent to robot 0.  Make robot 1 own (0,1)..(0,3)
    # with root (0,3): now (0,1) is a removable leaf worth taking (12 > 8).
    g, t, trees, view, vid = build_state(text, {0: [(0, 0)], 1: [(0, 3), (0, 2), (0, 1)]})
    roots = [vid[(0, 0)], vid[(0, 3)]]
    assert choose_rule2(0, trees[0], view, t, roots, g.pos, [True, True]) == vid[(0, 1)]


def _agent(text, trees, me):
    g, t, tr, view, vid = build_state(text, trees)
    roots = tuple(Root(tr[r].root, tuple(g.unit_cells(tr[r].root)[0]), ()) for r in sorted(tr))
    a = Agent(g, t, AgentConfig(robot=me, roots=roots, max_iter=100), view=view)
    a.tree = tr[me]
    return a, vid


def test_bids_follow_algorithm_3():
    text = " ".join(["........"] * 4)
    a, vid = _agent(text, {0: [(0, 0), (0, 1), (1, 1)], 1: [(1, 3)]}, 0)
    own_start = a._bid(0, vid[(0, 0)])
    assert own_start.infinite
    far = a._bid(0, vid[(1, 3)])
    assert far.cost == 0 and not far.infinite          # not adjacent: bid 0
    mine = a._bid(0, vid[(1, 1)])
    assert (mine.cost, mine.cost_if_lose) == (12, 8)   # 1/C_i, and C_i after losing it
    nb = a._bid(0, vid[(1, 2)])
    assert (nb.cost, nb.cost_if_lose) == (16, -1)      # 1/C*_i
    cut = a._bid(0, vid[(0, 1)])
    # (0,1) links the start to (1,1) but (1,0) is not in the tree, so losing
    # it would strand (1,1): the owner cannot give it up
    assert cut.infinite


def test_removable_agrees_with_a_full_connectivity_search():
    """The quick ring test may only ever answer what a full search would."""
    from stc.ring import joined_round
    from stc.graph import build_graph
    from stc.tree import GraphTables

    rng = np.random.default_rng(5)
    quick = 0
    for trial in range(60):
        free = rng.random((14, 14)) > 0.15
        g = build_graph(free)
        t = GraphTables(g)
        owner = [int(x) for x in rng.integers(0, 2, size=g.size)]
        for y in range(g.size):
            p = owner[y]
            nb = [u for u in t.nbr[y] if u >= 0 and owner[u] == p]
            # the truth: p's vertices adjacent to y stay joined without y
            rest = {v for v in range(g.size) if owner[v] == p and v != y}
            seen, stack = {nb[0]} if nb else set(), list(nb[:1])
            while stack:
                x = stack.pop()
                for u in t.nbr[x]:
                    if u >= 0 and u in rest and u not in seen:
                        seen.add(u)
                        stack.append(u)
            truth = all(u in seen for u in nb)
            assert removable(owner, t, y, p) == truth
            if len(nb) > 1 and joined_round(owner, t.ring[y], p):
                quick += 1
                assert truth
    assert quick > 100


def test_cut_vertices_are_exactly_the_non_removable_vertices():
    from stc.cuts import cut_vertices
    from stc.graph import build_graph
    from stc.tree import GraphTables

    rng = np.random.default_rng(11)
    for trial in range(40):
        free = rng.random((12, 12)) > 0.2
        g = build_graph(free)
        t = GraphTables(g)
        owner = [0] * g.size
        # p's set: one connected component of the graph
        comp, stack = {0}, [0]
        while stack:
            x = stack.pop()
            for u in t.nbr[x]:
                if u >= 0 and u not in comp:
                    comp.add(u)
                    stack.append(u)
        owner = [0 if v in comp else -1 for v in range(g.size)]
        root = min(comp)
        cuts, order = cut_vertices(comp, t.nbr, owner, 0, root)
        assert sorted(order) == sorted(comp)
        for y in comp:
            assert (y not in cuts) == removable(owner, t, y, 0)
            if y in cuts and y != root:
                # what hangs from y is exactly what loses its way to the root without y
                hang = {x for lo, hi in cuts[y] for x in order[lo:hi]}
                reach, stack = {root}, [root]
                while stack:
                    x = stack.pop()
                    for u in t.nbr[x]:
                        if u >= 0 and u in comp and u != y and u not in reach:
                            reach.add(u)
                            stack.append(u)
                assert hang == comp - reach - {y}
