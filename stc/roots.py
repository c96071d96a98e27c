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
newcomer leaves its start cell at once.  Once every path is known, a lead-in
that would meet another robot is re-timed (``retime_lead_ins``).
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
    cell.  Next: one that lets them walk out without crossing a start cell,
    then without crossing the owner's (which it leaves at step 1, possibly
    towards them).  Else the lowest id keeps it and the others walk out as the
    map allows.
    """
    for owner in ids:
        exits = _one_step_exits(g, [i for i in ids if i != owner], starts, taken, start_cells)
        if exits is not None:
            return owner, exits
    for avoid_all in (True, False):
        for owner in ids:
            got: dict[int, Root] = {}
            used = dict(taken)
            for i in ids:
                if i == owner:
                    continue
                avoid = start_cells - {starts[i]} if avoid_all else {starts[owner]}
                root = _relocate(g, starts[i], used, avoid)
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


# -- after planning: lead-ins that keep clear of the other robots -------------

def retime_lead_ins(free, roots: list[Root], paths: list[list[Cell]],
                    max_states: int = 200_000) -> list[list[Cell]]:
    """Paths in which no robot that walks in from another robot's mega cell
    meets anyone on the way.

    Each robot's tour stays in its own vertices, so only lead-ins can meet
    other robots.  A lead-in that does is searched again in space and time
    (breadth-first over (cell, step), stepping back and forth where it must
    let another robot pass), to the first cell of the robot's own area from
    which its closed tour can start.  Raises InputError when no such way
    exists (e.g. two robots whose only way out is the same cell at step 1).
    """
    out = [list(p) for p in paths]
    moved = [i for i, r in enumerate(roots) if r.lead_in and out[i]]
    settled = [i for i in range(len(roots)) if i not in moved and out[i]]
    for i in moved:
        occ = _Occupancy([out[j] for j in settled], settled)
        if occ.meets(out[i]) is None:
            settled.append(i)
            continue
        new = _search(free, out[i], len(roots[i].lead_in), occ, max_states)
        if new is None:
            t, x, j = occ.meets(out[i])
            raise InputError(
                f"robots {i} and {j} start in one mega cell and robot {i} cannot walk out "
                f"without meeting robot {j} (step {t} at [{x[0]}, {x[1]}]); move one start")
        out[i] = new
        settled.append(i)
    return out


class _Occupancy:
    def __init__(self, paths: list[list[Cell]], ids: list[int]):
        self.paths = dict(zip(ids, paths))
        self.at: list[dict[Cell, int]] = []
        self.parked: dict[Cell, tuple[int, int]] = {}
        for j, p in self.paths.items():
            for t, x in enumerate(p):
                while len(self.at) <= t:
                    self.at.append({})
                self.at[t][x] = j
            self.parked[p[-1]] = (len(p) - 1, j)

    def who(self, t: int, x: Cell) -> int | None:
        if t < len(self.at):
            j = self.at[t].get(x)
            if j is not None:
                return j
        park = self.parked.get(x)
        if park is not None and t > park[0]:
            return park[1]
        return None

    def swaps(self, t: int, a: Cell, b: Cell) -> int | None:
        """Someone moving b -> a while we move a -> b at step t."""
        if t - 1 < len(self.at):
            j = self.at[t - 1].get(b)
            if j is not None:
                p = self.paths[j]
                if t < len(p) and p[t] == a:
                    return j
        return None

    def meets(self, path: list[Cell]) -> tuple[int, Cell, int] | None:
        for t, x in enumerate(path):
            j = self.who(t, x)
            if j is None and t:
                j = self.swaps(t, path[t - 1], x)
            if j is not None:
                return t, x, j
        return None


def _search(free, path: list[Cell], lead: int, occ: _Occupancy, max_states: int):
    tour = path[lead:]
    first = {}
    for k, x in enumerate(tour):
        first.setdefault(x, k)
    rows, cols = free.shape
    start = path[0]
    parent: dict[tuple[Cell, int], tuple[Cell, int] | None] = {(start, 0): None}
    frontier = [(start, 0)]
    while frontier and len(parent) < max_states:
        nxt = []
        for x, t in frontier:
            if x in first and t > 0:
                walk = []
                s = (x, t)
                while s is not None:
                    walk.append(s[0])
                    s = parent[s]
                walk.reverse()
                k = first[x]
                cand = walk + (tour[k + 1:] + tour[:k] if len(tour) > 1 else [])
                if occ.meets(cand) is None:
                    return cand
            r, c = x
            for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
                if not (0 <= y[0] < rows and 0 <= y[1] < cols and free[y]):
                    continue
                s = (y, t + 1)
                if s in parent or occ.who(t + 1, y) is not None or occ.swaps(t + 1, x, y) is not None:
                    continue
                parent[s] = (x, t)
                nxt.append(s)
        frontier = nxt
    return None
