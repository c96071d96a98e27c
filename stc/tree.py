"""One robot's spanning tree Tr_{s,i} over G_s, with its estimated cost C_i.

Each vertex has at most one neighbour per direction, so a tree is stored as a
map vertex -> 4-bit mask of the sides that carry tree edges.  The cost C_i is
the sum of Fig. 3's per-vertex costs and is updated incrementally; so is the
neighbour set V*_{s,i} of Eq. 9 (``frontier``: vertex -> number of tree
vertices it touches).
"""
from __future__ import annotations

import heapq
from dataclasses import dataclass

from .cost import cost_table
from .graph import OPP, StcGraph
from .ring import ring_of


class GraphTables:
    """Plain-Python copies of the graph arrays used in hot loops."""

    def __init__(self, g: StcGraph):
        self.g = g
        self.nbr: list[tuple[int, int, int, int]] = [tuple(int(x) for x in row) for row in g.nbr]
        self.cost: list[list[int]] = cost_table(g).tolist()
        self.changed: list[bool] = [bool(k >= 2) for k in g.kind.tolist()]
        # the cheapest a vertex can cost (as a leaf): what removing it saves at least
        self.leaf_min: list[int] = [min(row[1 << d] for d in range(4)) for row in self.cost]
        self.min_leaf = min(self.leaf_min, default=0)
        # free and single-obstacle vertices cost the same whatever their edges
        # (Fig. 3): any tree on such vertices alone costs their sum
        self.plain: list[bool] = [all(c == row[0] for c in row) for row in self.cost]
        # the eight vertices round each vertex (stc.ring)
        self.ring: list[tuple[int, ...]] = [ring_of(self.nbr, ny) for ny in self.nbr]
        # each vertex's position as x + iy (Eq. 10's sums; a numpy row read
        # per award cost more than the rest of an award's bookkeeping)
        self.z: list[complex] = (g.pos[:, 0] + 1j * g.pos[:, 1]).tolist()


@dataclass(frozen=True)
class Removal:
    """The outcome of deleting vertices and reconstructing the tree."""

    vertices: tuple[int, ...]
    masks: dict[int, int]  # new masks of every vertex whose mask changes
    cost: int


class SpanningTree:
    """``offset`` (issue 15): what the robot pays before its tour, its travel
    to the root, in cells; ``pace`` (issue 16, ``stc.speeds``): the robot's
    ticks per cell.  ``cost`` is the robot's time in ticks: its pace times
    the offset plus the tree's Fig. 3 cost (with pace 1, in cells)."""

    def __init__(self, t: GraphTables, root: int, offset: int = 0, pace: int = 1):
        self.t = t
        self.root = root
        self.offset = offset
        self.pace = pace
        self.mask: dict[int, int] = {root: 0}
        self.cost: int = pace * (offset + t.cost[root][0])
        self.frontier: dict[int, int] = {}
        for u in t.nbr[root]:
            if u >= 0:
                self.frontier[u] = 1

    def copy(self) -> "SpanningTree":
        other = SpanningTree.__new__(SpanningTree)
        other.t = self.t
        other.root = self.root
        other.offset = self.offset
        other.pace = self.pace
        other.mask = dict(self.mask)
        other.cost = self.cost
        other.frontier = dict(self.frontier)
        return other

    def __contains__(self, v: int) -> bool:
        return v in self.mask

    def __len__(self) -> int:
        return len(self.mask)

    def edges(self) -> list[tuple[int, int]]:
        """Tree edges (u, w) with u < w."""
        out = []
        nbr = self.t.nbr
        for v, m in self.mask.items():
            for d in range(4):
                if m >> d & 1:
                    u = nbr[v][d]
                    if v < u:
                        out.append((v, u))
        return sorted(out)

    # -- Eq. 13: the best edge to attach a neighbour vertex ---------------------
    def attach_option(self, v: int) -> tuple[int, int] | None:
        """(C*_i, d) for adding v as a leaf through its side d, or None.

        Tries each of v's up to 4 edges into the tree and keeps the cheapest;
        the increment is v's leaf cost plus the change of the tree vertex it
        hangs from (e.g. a 2D leaf that becomes a branch adds 2D).
        """
        t = self.t
        best = None
        cv = t.cost[v]
        for d, u in enumerate(t.nbr[v]):
            if u < 0:
                continue
            mu = self.mask.get(u)
            if mu is None:
                continue
            cu = t.cost[u]
            delta = cv[1 << d] + cu[mu | 1 << OPP[d]] - cu[mu]
            if best is None or delta < best[0]:
                best = (delta, d)
        if best is None:
            return None
        return self.cost + self.pace * best[0], best[1]

    def add(self, v: int, d: int) -> None:
        """Add v as a leaf hanging from its neighbour in direction d."""
        t = self.t
        u = t.nbr[v][d]
        mu = self.mask[u]
        cu = t.cost[u]
        self.cost += self.pace * (t.cost[v][1 << d] + cu[mu | 1 << OPP[d]] - cu[mu])
        self.mask[u] = mu | 1 << OPP[d]
        self.mask[v] = 1 << d
        self.frontier.pop(v, None)
        for w in t.nbr[v]:
            if w >= 0 and w not in self.mask:
                self.frontier[w] = self.frontier.get(w, 0) + 1

    # -- Algorithm 3 line 19: delete and reconstruct ----------------------------
    def plan_removal(self, v: int, more: tuple[int, ...] = ()) -> Removal | None:
        """What deleting v (and the vertices ``more``) would leave, without
        changing the tree.

        A leaf just goes.  Otherwise the part still joined to the start keeps
        its edges and the cut-off vertices are re-attached greedily, vertices
        with unchanged costs first (section 3.2), each through its cheapest
        edge.  None when the start would go or the rest cannot be reconnected.
        """
        gone = {v, *more}
        if self.root in gone or any(x not in self.mask for x in gone):
            return None
        t = self.t
        nbr = t.nbr
        m = self.mask[v]
        if not more and m & (m - 1) == 0:  # a leaf
            masks: dict[int, int] = {}
            saved = t.cost[v][m]
            if m:
                d = m.bit_length() - 1
                u = nbr[v][d]
                mu = self.mask[u]
                nm = mu & ~(1 << OPP[d])
                masks[u] = nm
                saved -= t.cost[u][nm] - t.cost[u][mu]
            return Removal((v,), masks, self.cost - self.pace * saved)

        # The component of the root once the vertices are gone, by tree edges.
        base = {self.root}
        stack = [self.root]
        mask = self.mask
        while stack:
            x = stack.pop()
            mx = mask[x]
            for d in range(4):
                if mx >> d & 1:
                    y = nbr[x][d]
                    if y not in gone and y not in base:
                        base.add(y)
                        stack.append(y)
        new: dict[int, int] = {}
        for g in gone:
            mg = mask[g]
            for d in range(4):
                if mg >> d & 1:
                    u = nbr[g][d]
                    if u in base:
                        new[u] = new.get(u, mask[u]) & ~(1 << OPP[d])
        orphans = {x for x in mask if x not in base and x not in gone}
        for x in orphans:
            new[x] = 0

        def cur(x: int) -> int:
            return new[x] if x in new else mask[x]

        attached = base  # grows as orphans are re-attached
        heap: list[tuple[bool, int]] = []
        queued: set[int] = set()
        for x in orphans:
            if any(u >= 0 and u in attached for u in nbr[x]):
                heap.append((t.changed[x], x))
                queued.add(x)
        heapq.heapify(heap)
        left = len(orphans)
        while heap:
            _, x = heapq.heappop(heap)
            best = None
            cx = t.cost[x]
            for d, u in enumerate(nbr[x]):
                if u < 0 or u not in attached:
                    continue
                mu = cur(u)
                cu = t.cost[u]
                delta = cx[1 << d] + cu[mu | 1 << OPP[d]] - cu[mu]
                if best is None or delta < best[0]:
                    best = (delta, d, u)
            _, d, u = best
            new[u] = cur(u) | 1 << OPP[d]
            new[x] = 1 << d
            attached.add(x)
            left -= 1
            for y in nbr[x]:
                if y >= 0 and y in orphans and y not in queued:
                    queued.add(y)
                    heapq.heappush(heap, (t.changed[y], y))
        if left:
            return None
        change = -sum(t.cost[g][mask[g]] for g in gone)
        for x, nm in new.items():
            change += t.cost[x][nm] - t.cost[x][mask[x]]
        return Removal(tuple(sorted(gone)), new, self.cost + self.pace * change)

    def apply_removal(self, rem: Removal) -> None:
        for v in rem.vertices:
            del self.mask[v]
        self.mask.update(rem.masks)
        self.cost = rem.cost
        self._recount_frontier(rem.vertices)

    def _recount_frontier(self, around) -> None:
        """Exact frontier counts for the given vertices and their neighbours."""
        t = self.t
        mask = self.mask
        todo = set()
        for v in around:
            todo.add(v)
            for u in t.nbr[v]:
                if u >= 0:
                    todo.add(u)
        for x in todo:
            if x in mask:
                self.frontier.pop(x, None)
                continue
            c = sum(1 for u in t.nbr[x] if u >= 0 and u in mask)
            if c:
                self.frontier[x] = c
            else:
                self.frontier.pop(x, None)

    def add_many(self, vs) -> bool:
        """Add the connected set ``vs`` (next to the tree): each vertex as a
        leaf through its cheapest edge, unchanged-cost vertices first."""
        pending = set(vs)
        t = self.t
        heap = [(t.changed[x], x) for x in pending if x in self.frontier]
        heapq.heapify(heap)
        queued = {x for _, x in heap}
        while heap:
            _, x = heapq.heappop(heap)
            _, d = self.attach_option(x)
            self.add(x, d)
            pending.discard(x)
            for y in t.nbr[x]:
                if y >= 0 and y in pending and y not in queued:
                    queued.add(y)
                    heapq.heappush(heap, (t.changed[y], y))
        return not pending

    def recompute_cost(self) -> int:
        """C_i from scratch (for checks)."""
        return self.pace * (self.offset + sum(self.t.cost[v][m] for v, m in self.mask.items()))
