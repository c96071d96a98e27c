"""An agent's replicated view of the auction: who owns which vertex, each
robot's estimated cost C_p, and the log of awards that produced them.

The view is a pure function of the award log, so every agent that has applied
the same prefix holds the same view.  ``apply`` is idempotent by award number,
which lets agents that run in one process share one view (an optimisation of
the in-memory runtime that cannot change any result).

Besides ownership it keeps, incrementally, what lets the turn holder tell
that another robot is surely asleep without asking it (``surely_asleep``):
each robot's vertex set, its count of unassigned neighbours, and which robots
border which.
"""
from __future__ import annotations

import numpy as np

from protocol.messages import Award
from stc.tree import GraphTables


class OwnershipView:
    def __init__(self, t: GraphTables, roots: list[int], root_costs: list[int]):
        n_vertices = len(t.nbr)
        self.t = t
        self.roots = list(roots)
        self.owner: list[int] = [-1] * n_vertices
        self.owner_np = np.full(n_vertices, -1, dtype=np.int32)
        n = len(roots)
        self.members: list[set[int]] = [set() for _ in range(n)]
        self.unassigned_pairs = [0] * n          # (own vertex, unassigned neighbour) pairs
        self.borders: list[dict[int, int]] = [dict() for _ in range(n)]  # robot -> edge count
        self.cost: list[int] = list(root_costs)
        self.log: list[Award] = []
        # positions (x + iy) of the assigned vertices, in the order assigned
        # (for Eq. 10's sums: see agents.auctioneer.PsuCache)
        self.assigned_z = np.empty(n_vertices, dtype=complex)
        self.n_assigned = 0
        self.unassigned = n_vertices
        self._asleep: list[bool | None] = [None] * n
        self.version = [0] * n        # bumped whenever a robot's vertex set changes
        self._cuts: dict[int, tuple[int, set[int]]] = {}
        self._boundary: dict[int, tuple[int, dict[int, list[int]]]] = {}
        for robot, v in enumerate(roots):
            self._move(v, -1, robot)

    @property
    def seq(self) -> int:
        """Number of awards applied (the number of the last auction)."""
        return len(self.log)

    def apply(self, a: Award) -> None:
        if a.k <= len(self.log):
            return  # already applied (shared view, or a duplicate)
        if a.k != len(self.log) + 1:
            raise ValueError(f"award {a.k} applied out of order (view at {len(self.log)})")
        prev = self.owner[a.vertex]
        if prev != a.winner:
            self._move(a.vertex, prev, a.winner)
        self.cost[a.winner] = a.winner_cost
        self._asleep[a.winner] = None
        if a.loser >= 0 and a.loser != a.winner:
            self.cost[a.loser] = a.loser_cost
        self.log.append(a)

    def _move(self, v: int, old: int, new: int) -> None:
        """Vertex v changes hands; keep the pair counts exact."""
        owner = self.owner
        ua, borders, asleep = self.unassigned_pairs, self.borders, self._asleep
        touched = {new}
        for u in self.t.nbr[v]:
            if u < 0:
                continue
            o = owner[u]
            if o >= 0:
                touched.add(o)
            # drop the pair (v of old, u of o) ...
            if old >= 0:
                if o < 0:
                    ua[old] -= 1
                elif o != old:
                    _bump(borders, old, o, -1)
            elif o >= 0:
                ua[o] -= 1
            # ... and add (v of new, u of o)
            if o < 0:
                ua[new] += 1
            elif o != new:
                _bump(borders, new, o, 1)
        if old >= 0:
            self.members[old].discard(v)
            self.version[old] += 1
            touched.add(old)
        else:
            self.unassigned -= 1
            x, y = self.t.g.pos[v]
            self.assigned_z[self.n_assigned] = complex(x, y)
            self.n_assigned += 1
        self.members[new].add(v)
        self.version[new] += 1
        owner[v] = new
        self.owner_np[v] = new
        # Whose sleep could this change?  The two owners, the owners of v's
        # neighbours, and every robot bordering the two owners (their costs
        # and tree shapes changed).
        for r in list(touched):
            self._boundary.pop(r, None)  # which of its vertices touch whom changed
            asleep[r] = None
            for b in borders[r]:
                asleep[b] = None

    def removable(self, y: int) -> bool:
        """Rule 2's filter: y is not a cut vertex of its owner's vertex set.

        The cut vertices of a robot's set are found once per change of that
        set (Tarjan's depth-first search), then every query is a lookup.
        """
        p = self.owner[y]
        hit = self._cuts.get(p)
        if hit is None or hit[0] != self.version[p]:
            hit = (self.version[p], cut_vertices(self.members[p], self.t.nbr, self.owner, p))
            self._cuts[p] = hit
        return y not in hit[1]

    # -- sleep without asking ----------------------------------------------
    def forget_sleep(self) -> None:
        self._asleep = [None] * len(self._asleep)

    def surely_asleep(self, j: int, k: int, max_iter: int, alive: list[bool]) -> bool:
        """True only if robot j, holding the turn now, would pass.

        Rule 1 needs an unassigned neighbour.  Rule 2 needs a removable
        neighbour of a live owner p, not p's start, with C_p above j's cost
        with that vertex; j's cost with it is at least C_j plus the vertex's
        own leaf cost, which the view knows.  When neither can hold, j sleeps;
        otherwise only j can tell (its exact cost increment needs its tree).
        """
        cached = self._asleep[j]
        if cached is not None:
            return cached
        val = self._surely_asleep(j, k, max_iter, alive)
        # Only a "True" stays true as k grows (past maxIter Rule 2 stops).
        self._asleep[j] = val
        return val

    def _surely_asleep(self, j: int, k: int, max_iter: int, alive: list[bool]) -> bool:
        if self.unassigned_pairs[j] > 0:
            return False
        if k >= max_iter:
            return True
        owner, cost, t = self.owner, self.cost, self.t
        mine = cost[j]
        seen = set()
        for x in self.members[j]:
            for y in t.nbr[x]:
                if y < 0 or y in seen:
                    continue
                p = owner[y]
                if p == j:
                    continue
                seen.add(y)
                if not alive[p] or y == self.roots[p]:
                    continue
                cy = t.cost[y]
                lb = min(cy[1 << d] for d, u in enumerate(t.nbr[y]) if u >= 0 and owner[u] == j)
                if cost[p] > mine + lb and self.removable(y):
                    return False
        return True


def _bump(borders: list[dict[int, int]], a: int, b: int, by: int) -> None:
    for x, y in ((a, b), (b, a)):
        c = borders[x].get(y, 0) + by
        if c:
            borders[x][y] = c
        else:
            del borders[x][y]


def cut_vertices(members: set[int], nbr, owner: list[int], p: int) -> set[int]:
    """Articulation points of the graph G_s induces on ``members`` (all owned
    by p and connected), by an iterative depth-first search."""
    if len(members) < 3:
        return set()
    root = min(members)
    disc = {root: 0}
    low = {root: 0}
    cuts: set[int] = set()
    clock = 1
    root_children = 0
    stack = [(root, -1, iter(nbr[root]))]
    while stack:
        v, parent, it = stack[-1]
        for u in it:
            if u < 0 or owner[u] != p:
                continue
            if u not in disc:
                disc[u] = low[u] = clock
                clock += 1
                if v == root:
                    root_children += 1
                stack.append((u, v, iter(nbr[u])))
                break
            if u != parent and disc[u] < low[v]:
                low[v] = disc[u]
        else:
            stack.pop()
            if stack:
                w = stack[-1][0]
                if low[v] < low[w]:
                    low[w] = low[v]
                if w != root and low[v] >= disc[w]:
                    cuts.add(w)
    if root_children > 1:
        cuts.add(root)
    return cuts
