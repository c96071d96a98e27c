"""Each robot's start vertex v_{s,i}(0), the root of its spanning tree.

Normally the root is the vertex holding the robot's start cell.  Two robots
may start in one mega cell, but a vertex can belong to one tree only
(constraint 4).  One robot keeps the vertex (the lowest id that lets the
others step straight out); each other robot takes the nearest free cell
(breadth-first over free cells) whose vertex is nobody's root, and walks there
first: its path begins with that short lead-in through the other robot's
cells, never through another robot's start cell where the map allows.  Usually
the lead-in is a single step across the mega cell's border, which cannot
collide: the other robot never steps into the newcomer's vertex and the
newcomer leaves its start cell at once.  For longer lead-ins the robots whose
cells it crosses pick the direction of their closed tour that keeps clear of
it (``stc.trajectory.meets``).
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from .errors import InputError
from .graph import StcGraph

Cell = tuple[int, int]


@dataclass(frozen=True)
class Root:
    vertex: int                 # the tree's root vertex
    entry: Cell                 # the first cell of the tour (in ``vertex``)
    lead_in: tuple[Cell, ...]   # cells walked before ``entry``, from the start cell


def lead_in_walk(root: Root) -> list[Cell]:
    """The cells a relocated robot occupies before its tour: lead-in, then entry."""
    return list(root.lead_in) + [root.entry]


def assign_roots(g: StcGraph, starts: list[Cell]) -> list[Root]:
    if not starts:
        raise InputError("no robots")
    if len(starts) > g.size:
        raise InputError(f"{len(starts)} robots but the map has only {g.size} free STC vertices")
    groups: dict[int, list[int]] = {}
    for i, (r, c) in enumerate(starts):
        v = int(g.vertex_of_cell[r, c])
        if v < 0:
            raise InputError(f"robot {i} at [{r}, {c}] is on an obstacle")
        groups.setdefault(v, []).append(i)
    taken: dict[int, int] = {v: ids[0] for v, ids in groups.items()}
    roots: list[Root | None] = [None] * len(starts)
    start_cells = set(starts)
    for v, ids in groups.items():
        if len(ids) == 1:
            roots[ids[0]] = Root(v, starts[ids[0]], ())
            continue
        owner, exits = _share(g, ids, starts, taken, start_cells)
        taken[v] = owner
        roots[owner] = Root(v, starts[owner], ())
        for i, root in exits.items():
            roots[i] = root
            taken[root.vertex] = i
    for i, s in enumerate(starts):
        if roots[i] is not None:
            continue
        others = start_cells - {s}
        # Keep clear of the other robots' start cells where the map allows.
        roots[i] = _relocate(g, s, taken, others) or _relocate(g, s, taken, set())
        if roots[i] is None:
            v = int(g.vertex_of_cell[s])
            raise InputError(f"robot {i} at [{s[0]}, {s[1]}] shares a mega cell with robot "
                             f"{taken[v]} and no free vertex is left in its area")
        taken[roots[i].vertex] = i
    return roots  # type: ignore[return-value]


def _share(g: StcGraph, ids: list[int], starts: list[Cell], taken: dict[int, int],
           start_cells: set[Cell]) -> tuple[int, dict[int, Root]]:
    """Who keeps a shared start vertex, and where the others go.

    Best: an owner that lets every other robot step straight out of the mega
    cell.  Next: one that lets them walk out without crossing a start cell.
    Else the lowest id keeps it and the others walk out as the map allows.
    """
    for owner in ids:
        exits = _one_step_exits(g, [i for i in ids if i != owner], starts, taken, start_cells)
        if exits is not None:
            return owner, exits
    for owner in ids:
        got: dict[int, Root] = {}
        used = dict(taken)
        for i in ids:
            if i == owner:
                continue
            root = _relocate(g, starts[i], used, start_cells - {starts[i]})
            if root is None:
                break
            got[i] = root
            used[root.vertex] = i
        else:
            return owner, got
    return ids[0], {}


def _one_step_exits(g: StcGraph, ids: list[int], starts: list[Cell], taken: dict[int, int],
                    start_cells: set[Cell]) -> dict[int, Root] | None:
    """A root one step away for each of ``ids``, or None."""
    got: dict[int, Root] = {}
    used = set(taken)
    vcell = g.vertex_of_cell
    for i in ids:
        r, c = starts[i]
        for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
            if not (0 <= y[0] < g.rows and 0 <= y[1] < g.cols) or y in start_cells:
                continue
            u = int(vcell[y])
            if u >= 0 and u not in used:
                got[i] = Root(u, y, ((r, c),))
                used.add(u)
                break
        else:
            return None
    return got


def _relocate(g: StcGraph, s: Cell, taken: dict[int, int], avoid: set[Cell]) -> Root | None:
    parent: dict[Cell, Cell | None] = {s: None}
    q = deque([s])
    vcell = g.vertex_of_cell
    while q:
        x = q.popleft()
        v = int(vcell[x])
        if v not in taken:
            way = []
            y = parent[x]
            while y is not None:
                way.append(y)
                y = parent[y]
            return Root(v, x, tuple(reversed(way)))
        r, c = x
        for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
            if (0 <= y[0] < g.rows and 0 <= y[1] < g.cols and vcell[y] >= 0
                    and y not in parent and y not in avoid):
                parent[y] = x
                q.append(y)
    return None
