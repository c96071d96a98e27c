"""The improvement phase's pieces and chains (agents.improver), checked on the
ownership the regrowth leaves: every hand-over a search proposes must
keep both areas connected and every start in its own area, whatever the
piece (a single vertex, one with what hangs from it, a bulk layer, or a
gained piece carried on)."""
from __future__ import annotations

import random
from dataclasses import replace

import pytest

from helpers import grid

from agents.improver import find_chains, find_moves, peel, plain_quote, roles
from agents.view import OwnershipView
from coordinator.inprocess import make_agents, run_in_memory
from stc.graph import build_graph
from stc.maps import load_map, random_starts
from stc.roots import assign_roots
from stc.tree import GraphTables

CASES = [("random:40x40:0:mega:3", 12, 1), ("random:40x40:0.15:mega:4", 9, 2),
         ("random:30x30:0.1:unit:5", 6, 3), ("office", 8, 4), ("random:64x64:0:mega:6", 20, 5)]


def regrown_agents(spec: str, n: int, seed: int):
    """The agents right after the regrowth (the paper's auction, the Reset, the
    balanced regrowth), before any transfer: unbalanced enough for chains."""
    gm = load_map(spec)
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, random_starts(gm, n, seed)),
                         auctioneer="round-robin", max_iter=10 ** 9, improve=True)
    for a in agents:
        a.cfg = replace(a.cfg, max_transfers=0)
    run_in_memory(agents)
    return agents


def regrown_state(spec: str, n: int, seed: int):
    """Their (shared) view: the areas."""
    return regrown_agents(spec, n, seed)[0].view


def connected(view, vertices: set[int]) -> bool:
    if not vertices:
        return True
    nbr = view.t.nbr
    start = next(iter(vertices))
    seen, stack = {start}, [start]
    while stack:
        x = stack.pop()
        for u in nbr[x]:
            if u in vertices and u not in seen:
                seen.add(u)
                stack.append(u)
    return seen == vertices


def carry_out(view, chain) -> dict[int, set[int]]:
    """Apply a chain to a copy of the areas, checking every hand-over."""
    area = {r: set(m) for r, m in enumerate(view.members)}
    nbr = view.t.nbr
    for piece, giver, taker in chain:
        assert len(set(piece)) == len(piece)
        assert set(piece) <= area[giver], "the giver must own the piece when it hands it over"
        assert view.roots[giver] not in piece
        assert any(u in area[taker] for u in nbr[piece[0]] if u >= 0), \
            "the piece's first vertex must touch the taker"
        area[giver] -= set(piece)
        area[taker] |= set(piece)
        assert connected(view, area[giver]) and connected(view, area[taker])
    return area


@pytest.mark.parametrize("spec,n,seed", CASES)
def test_every_proposed_chain_keeps_the_areas_connected(spec, n, seed):
    view = regrown_state(spec, n, seed)
    alive = [True] * n
    cost = view.cost
    checked = 0
    for r0 in sorted(range(n), key=lambda r: (-cost[r], r))[:4]:
        tops = [r for r in range(n) if cost[r] == cost[r0]]
        for sources in (r0, tops):
            for chain in find_chains(view, sources, alive):
                assert chain[0][1] in ([r0] if isinstance(sources, int) else tops)
                carry_out(view, chain)
                checked += 1
    for move in find_moves(view, alive):
        carry_out(view, move)
        checked += 1
    assert checked > 0


@pytest.mark.parametrize("spec,n,seed", CASES)
def test_a_peeled_layer_keeps_the_giver_whole(spec, n, seed):
    view = regrown_state(spec, n, seed)
    leaf = view.t.leaf_min
    took = 0
    for r in range(n):
        for s in sorted(view.borders[r]):
            budget = 6 * max(leaf)
            piece = peel(view, r, s, budget, 64)
            if not piece:
                continue
            assert sum(leaf[x] for x in piece) <= budget
            assert set(piece) <= view.members[r] and view.roots[r] not in piece
            carry_out(view, [(piece, r, s)])
            took += len(piece)
    # the view is left as it was (peel counts its layer as s's only while it looks)
    assert all(view.owner[v] == r for r in range(n) for v in view.members[r])
    assert took > 0


def drawn_view(layout: list[str], starts: list[tuple[int, int]]):
    """A view of areas drawn mega cell by mega cell (letters: robots A, B,
    ...; #: blocked), robot i starting in the cell ``starts[i]``.  Returns
    the view and the vertex of each cell."""
    cells = ["".join(("#" if ch == "#" else ".") * 2 for ch in row.split())
             for row in layout for _ in range(2)]
    g = build_graph(grid("\n".join(cells)))
    rows, cols = len(layout), len(layout[0].split())
    v = {(r, c): int(g.vertex_of_cell[2 * r, 2 * c]) for r in range(rows) for c in range(cols)
         if g.vertex_of_cell[2 * r, 2 * c] >= 0}
    roots = [v[rc] for rc in starts]
    t = GraphTables(g)
    view = OwnershipView(t, roots, [t.cost[x][0] for x in roots])
    for robot in range(len(starts)):
        name = chr(ord("A") + robot)
        mine = [rc for rc in v if layout[rc[0]].split()[rc[1]] == name]
        for rc in mine:
            if v[rc] != roots[robot]:
                view._move(v[rc], -1, robot)
        view.cost[robot] = sum(t.leaf_min[v[rc]] for rc in mine)
    return view, v


def test_a_robot_whose_only_way_on_holds_the_gained_piece_carries_it_on():
    """A (top) can only hand a vertex to B, and B holds it by the one vertex
    B could give to C (B's other vertices face nobody): B passes both on,
    and C, light, takes them.  Mega cells (one vertex each), # blocked; the
    starts are A's top cell, B's leftmost, C's only one:

        # B B #
        A # B #
        A A B C
        A A # #
    """
    layout = ["# B B #", "A # B #", "A A B C", "A A # #"]
    view, v = drawn_view(layout, [(1, 0), (0, 1), (2, 3)])
    assert view.cost == [20, 16, 4]
    chains = find_chains(view, 0, [True] * 3)
    assert chains, "a chain exists only by carrying the piece on"
    chain = chains[0]
    assert [(g_, t_) for _, g_, t_ in chain] == [(0, 1), (1, 2)]
    assert chain[0][0] == (v[(2, 1)],)
    assert set(chain[1][0]) == {v[(2, 2)], v[(2, 1)]}
    final = carry_out(view, chain)
    assert final[1] == {v[(0, 1)], v[(0, 2)], v[(1, 2)]}


@pytest.mark.parametrize("layout,starts,gained,given", [
    (["B B C", "A B #", "A A #"], [(2, 0), (0, 0), (0, 2)], (1, 0), (0, 1)),
    # upside down: A's other vertex next to B comes first in vertex order
    # and leads nowhere, so the search must also try the next one
    (["# A A", "# B A", "C B B"], [(0, 2), (2, 2), (2, 0)], (1, 2), (2, 1)),
])
def test_a_gained_vertex_can_free_a_cut_vertex_to_pass_on(layout, starts, gained, given):
    """B's only vertex facing C is a cut vertex of B's area (it holds B's
    middle cell), but not once B gains A's vertex between B's start and that
    cell: the search counts the gained vertex, and only that one of A's two
    vertices next to B lets the chain through.  First layout (starts: A's
    bottom-left, B's top-left, C's only cell):

        B B C
        A B #
        A A #
    """
    view, v = drawn_view(layout, starts)
    assert view.cost == [12, 12, 4]
    chains = find_chains(view, 0, [True] * 3)
    assert chains, "B can pass its cut vertex on only with A's vertex counted"
    chain = chains[0]
    assert chain == [((v[gained],), 0, 1), ((v[given],), 1, 2)]
    final = carry_out(view, chain)
    assert v[gained] in final[1] and v[given] in final[2]


def test_a_turned_down_chain_makes_the_search_look_for_more():
    """On partially blocked cells the view's estimates can be off, so the
    robots on the first chain found may turn it down; the search then looks
    for a few more, some of which are carried out (office, 8 robots, starts
    seed 4, where that happens), and the areas still cover the map once."""
    gm = load_map("office")
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, random_starts(gm, 8, 4)),
                         auctioneer="round-robin", max_iter=10 ** 9, improve=True)
    reports = run_in_memory(agents)
    assert sum(a.stats["late_chains"] for a in agents) > 0
    covered = [v for r in reports.values() for v in r.vertices]
    assert len(covered) == len(set(covered)) == g.size



@pytest.mark.parametrize("spec,n,seed", [("random:40x40:0.15:mega:4", 9, 2),
                                         ("random:30x30:0.1:unit:5", 6, 3), ("office", 8, 4)])
def test_a_quote_from_the_view_is_the_one_the_tree_gives(spec, n, seed):
    """Where every vertex of a robot's area and of the piece it gains is
    plain, the view's quote is exact: the same (ok, cost after gaining, cost
    after giving) as the robot's own tree, for chains the search proposes and
    for arbitrary hand-overs, good and bad; elsewhere the view declines."""
    agents = regrown_agents(spec, n, seed)
    view = agents[0].view
    t, owner, nbr = view.t, view.owner, view.t.nbr
    rng = random.Random(seed)
    cases = []
    for r0 in range(n):
        for chain in find_chains(view, r0, [True] * n, max_chains=3):
            cases += list(roles(chain).items())
    for r in range(n):
        area = sorted(view.members[r])
        outside = sorted(y for y in view.frontier[r] if owner[y] >= 0)
        for _ in range(30):
            gains = (rng.choice(outside),) if outside and rng.random() < 0.7 else ()
            if gains and rng.random() < 0.5:  # a two-vertex piece, joined or not
                gains += (rng.choice([u for u in nbr[gains[0]] if u >= 0] + area),)
                if rng.random() < 0.3:
                    gains = gains[::-1]       # (its first vertex need not touch r)
            gives = tuple(rng.sample(area, min(len(area), rng.choice((0, 1, 1, 2)))))
            cases.append((r, (gains, gives)))
    told = declined = bad = 0
    for r, (gains, gives) in cases:
        q = plain_quote(view, r, gains, gives)
        plain = all(t.plain[v] for v in (*view.members[r], *gains))
        assert (q is None) == (not plain)
        if q is None:
            declined += 1
            continue
        told += 1
        exact = agents[r]._quote(gains, gives)
        assert q == exact or (not q[0] and not exact[0]), (r, gains, gives, q, exact)
        bad += not q[0]
    assert told > 20 and bad > 0
    if "unit" in spec or spec == "office":
        assert declined > 0
