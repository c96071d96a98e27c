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
