"""Small builders shared by the tests."""
from __future__ import annotations

import os

import numpy as np

from stc.graph import build_graph


def grid(text: str) -> np.ndarray:
    """'.' free, '#' blocked; rows separated by newlines or spaces."""
    rows = text.split()
    return np.array([[ch == "." for ch in r] for r in rows], dtype=bool)


def graph(text: str):
    return build_graph(grid(text))


def reach_vertices(g, sources) -> set[int]:
    """The vertices of g connected to any of sources (sources included)."""
    seen = set(sources)
    stack = list(seen)
    while stack:
        x = stack.pop()
        for u in g.nbr[x]:
            u = int(u)
            if u >= 0 and u not in seen:
                seen.add(u)
                stack.append(u)
    return seen


def components(g) -> list[set[int]]:
    seen, out = set(), []
    for s in range(g.size):
        if s in seen:
            continue
        comp = reach_vertices(g, [s])
        seen |= comp
        out.append(comp)
    return out


def reach_cells(free: np.ndarray, starts) -> set[tuple[int, int]]:
    """Free cells 4-connected to any of the free starts (computed here, not by
    stc.metrics)."""
    rows, cols = free.shape
    seen = {tuple(s) for s in starts if free[tuple(s)]}
    stack = list(seen)
    while stack:
        a, b = stack.pop()
        for y in ((a - 1, b), (a, b + 1), (a + 1, b), (a, b - 1)):
            if 0 <= y[0] < rows and 0 <= y[1] < cols and free[y] and y not in seen:
                seen.add(y)
                stack.append(y)
    return seen


def cell_components(free: np.ndarray) -> list[set[tuple[int, int]]]:
    rows, cols = free.shape
    seen, out = set(), []
    for r in range(rows):
        for c in range(cols):
            if not free[r, c] or (r, c) in seen:
                continue
            comp = reach_cells(free, [(r, c)])
            seen |= comp
            out.append(comp)
    return out


def build_state(text: str, trees: dict[int, list[tuple[int, int]]]):
    """Trees grown by hand: robot -> mega cells [(R, C), ...], root first,
    each next one adjacent to the tree so far.  Returns (g, tables, {robot:
    SpanningTree}, OwnershipView) with a consistent view."""
    from agents.view import OwnershipView
    from stc.tree import GraphTables, SpanningTree

    g = graph(text)
    t = GraphTables(g)
    vid = {tuple(g.mega[v]): v for v in range(g.size) if g.half[v] < 0}
    roots = [vid[trees[r][0]] for r in sorted(trees)]
    view = OwnershipView(t, roots, [t.cost[v][0] for v in roots])
    out = {}
    for r in sorted(trees):
        tr = SpanningTree(t, vid[trees[r][0]])
        for m in trees[r][1:]:
            v = vid[m]
            _, d = tr.attach_option(v)
            tr.add(v, d)
            view._move(v, -1, r)
        view.cost[r] = tr.cost
        out[r] = tr
    return g, t, out, view, vid


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid exists (a zombie counts), ours or not."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def view_bids_checked(agents, seed: int, tries: int = 20) -> int:
    """Run ``agents`` (shared view, in rounds) in memory; at every round,
    where the view can tell a robot's bid for a vertex next to it
    (``auctioneer.view_bid``), assert it is the one the robot's own tree
    gives (Algorithm 3).  Returns how many bids were checked."""
    import random

    from agents.auctioneer import view_bid
    from coordinator.inprocess import run_in_memory
    from protocol.bus import InMemoryBus

    view = agents[0].view
    rng = random.Random(seed)
    checked = [0]

    def on_round(msg, out, _orig=agents[1]._on_round):
        # robots and vertices where a bid is more than 0: their own, and next to them
        for _ in range(tries):
            j = rng.randrange(len(agents))
            if agents[j].applied != msg.k:
                continue   # (its tree is not at this round's log yet)
            near = sorted(view.members[j] | set(view.frontier[j]))
            v = near[rng.randrange(len(near))]
            b = view_bid(view, j, msg.k, v)
            if b is not None:
                assert b == agents[j]._bid(msg.k, v), (j, v)
                agents[j].spec = None
                checked[0] += 1
        _orig(msg, out)

    agents[1]._on_round = on_round
    run_in_memory(agents, InMemoryBus(), max_deliveries=10_000_000)
    return checked[0]
