"""A robot's closed coverage walk inside its own cells, and its shortening.

The STC tour (``stc.trajectory``) passes every cell of a robot's vertices
once, but where a corner is blocked the cells on either side of it are not
neighbours, and the walk joins them by the shortest way through the robot's
own cells: those detours are the plan's repeated coverage (Eq. 17).

Shortening (beyond the paper, in the improvement phase's plans) reads the
tour as a cyclic order of first visits and improves the order by the
classic moves of the travelling-salesman local search, 2-opt and or-opt
(Croes, 1958; Or, 1976), with the shortest way between two cells inside the
robot's own cells as the distance.  The walk stays a closed tour from the
same entry cell over the same cells, so coverage, disjointness and the
collision-free property are untouched; only its length can fall.

A move can only shorten the tour if it removes or fills a *gap*: two
consecutive cells that are not neighbours (every other edge already costs
the minimum, 1).  So the search looks only at moves around gaps and at the
grid neighbours of the gap's cells: a handful per gap, which keeps it close
to linear in the tour's length.
"""
from __future__ import annotations

from collections import deque

Cell = tuple[int, int]

# Or-opt moves runs of up to this many cells (classically 3).  Longer runs
# shorten more where obstacles are single unit cells, and cost more time: a
# 64x64 map with 15 % blocked cells, one robot: 4766 cells -> 4418 with 3,
# 4286 with 5, 4098 with 10; Table 2's tours: 15604 -> 15294, 15256, 15216,
# the last at twice the time of 3, which the improvement phase's time budget
# (2x the paper's on Table 2) could not spare.
MAX_RUN = 5


def _manhattan(a: Cell, b: Cell) -> int:
    """A lower bound of the way between two cells (exact without walls)."""
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


def _adjacent(a: Cell, b: Cell) -> bool:
    return _manhattan(a, b) == 1


class ClosedWalk:
    """A closed walk through a robot's cells: their cyclic order ``seq``
    (``seq[0]``, the entry cell, fixed) joined by shortest ways inside them.
    ``length`` is the walk's length in cells (plan format: the final move
    back to ``seq[0]`` is the one not counted, each detour cell is)."""

    def __init__(self, seq: list[Cell]):
        self.region = set(seq)
        self._ways: dict[tuple[Cell, Cell], list[Cell]] = {}
        self._nbrs: dict[Cell, tuple[Cell, ...]] = {}
        self.seq = seq
        self.pos = {c: i for i, c in enumerate(seq)}
        # edge[i]: the way seq[i] -> seq[i + 1] (the last one closes the tour)
        self.edge = [0] * len(seq)
        self._join(0, len(seq) - 1)

    def nbrs(self, x: Cell) -> tuple[Cell, ...]:
        """x's neighbours in the region, clockwise from north."""
        got = self._nbrs.get(x)
        if got is None:
            r, c = x
            got = self._nbrs[x] = tuple(y for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1))
                                        if y in self.region)
        return got

    def dist(self, a: Cell, b: Cell) -> int:
        if a == b:
            return 0
        if _adjacent(a, b):
            return 1
        w = self._ways.get((a, b)) or self._ways.get((b, a))
        return len(w if w is not None else self.way(a, b)) + 1

    def way(self, a: Cell, b: Cell) -> list[Cell]:
        """Cells strictly between a and b on a shortest way inside the
        region (breadth first from a, neighbours clockwise from north)."""
        got = self._ways.get((a, b))
        if got is not None:
            return got
        parent: dict[Cell, Cell | None] = {a: None}
        q = deque([a])
        while q:
            x = q.popleft()
            if x == b:
                break
            for y in self.nbrs(x):
                if y not in parent:
                    parent[y] = x
                    q.append(y)
        if b not in parent:
            raise ValueError(f"no way from {a} to {b} inside the robot's cells")
        out = []
        x = parent[b]
        while x is not None and x != a:
            out.append(x)
            x = parent[x]
        out.reverse()
        self._ways[(a, b)] = out
        return out

    def _join(self, lo: int, hi: int) -> None:
        """Edges lo..hi again (after seq[lo + 1..hi] changed)."""
        seq, edge, n = self.seq, self.edge, len(self.seq)
        for i in range(lo, hi + 1):
            a, b = seq[i % n], seq[(i + 1) % n]
            edge[i % n] = 1 if abs(a[0] - b[0]) + abs(a[1] - b[1]) == 1 else self.dist(a, b)

    def _splice(self, lo: int, part: list[Cell]) -> None:
        """seq[lo..lo + len(part) - 1] becomes ``part`` (the same cells in
        another order): only that stretch's positions and edges change, so a
        move costs its own length, not the tour's."""
        hi = lo + len(part) - 1
        self.seq[lo:hi + 1] = part
        pos = self.pos
        for i in range(lo, hi + 1):
            pos[part[i - lo]] = i
        self._join(lo - 1, hi)

    @property
    def gaps(self) -> list[int]:
        return [i for i, d in enumerate(self.edge) if d > 1]

    @property
    def length(self) -> int:
        return sum(self.edge) or 1   # a walk of one cell still lists it

    def cells(self) -> list[Cell]:
        """The walk, every detour between cells that are not neighbours
        spelled out, the closing way back to ``seq[0]`` included, the final
        move itself not (plan format)."""
        seq, edge = self.seq, self.edge
        out = [seq[0]]
        for i, (a, b) in enumerate(zip(seq, seq[1:] + seq[:1])):
            if edge[i] != 1:   # a detour (or a walk of one cell, whose edge is 0)
                out.extend(self.way(a, b))
            out.append(b)
        out.pop()
        return out

    def shorten(self) -> None:
        """Reorder the cells by 2-opt and or-opt moves around the detours
        until none helps: the walk keeps its entry cell and its cells, and
        only gets shorter.  A gap whose moves failed is looked at again only
        once a move changed the tour next to its cells (Bentley's "don't look
        bits", 1992)."""
        if len(self.seq) <= 3:
            return
        work = deque(self.seq[i] for i in self.gaps)   # a gap, by its first cell
        queued = set(work)
        while work:
            x = work.popleft()
            queued.discard(x)
            i = self.pos[x]
            if self.edge[i] == 1:
                continue
            touched = self.two_opt(i) or self.or_opt(i)
            if not touched:
                continue
            near = set(touched)
            for y in touched:
                near.update(self.nbrs(y))
            n = len(self.seq)
            for y in near:
                j = self.pos[y]
                for k in (j - 1, j):   # the edges into and out of y
                    if self.edge[k % n] > 1 and self.seq[k % n] not in queued:
                        queued.add(self.seq[k % n])
                        work.append(self.seq[k % n])

    # -- moves: each returns the cells whose tour edges it changed, if it
    # shortened the tour -----------------------------------------------------

    def two_opt(self, i: int) -> tuple[Cell, ...]:
        """Remove edge i and another edge whose new joins give a neighbour of
        seq[i] or of seq[i + 1] (the classic 2-opt, segment reversed)."""
        seq, n, pos = self.seq, len(self.seq), self.pos
        pairs = [(i, pos[c]) for c in self.nbrs(seq[i])]
        pairs += [(i, pos[c] - 1) for c in self.nbrs(seq[(i + 1) % n])]
        for x, y in pairs:
            lo, hi = min(x, y), max(x, y)
            if lo < 0 or hi - lo < 2:
                continue
            a, b, c, d = seq[lo], seq[lo + 1], seq[hi], seq[(hi + 1) % n]
            old = self.edge[lo] + self.edge[hi]
            # Manhattan first: most candidates fail on it, without a search.
            if (_manhattan(a, c) + _manhattan(b, d) < old
                    and self.dist(a, c) + self.dist(b, d) < old):
                self._splice(lo + 1, seq[lo + 1:hi + 1][::-1])
                return a, b, c, d
        return ()

    def or_opt(self, i: int) -> tuple[Cell, ...]:
        """Move a run of 1 to MAX_RUN cells: one that borders gap i, to the
        best place next to a neighbour of its ends, or one next to the gap's
        cells, into the gap (either way round)."""
        seq, n, pos = self.seq, len(self.seq), self.pos
        runs: dict[tuple[int, int], bool] = {}   # (first, last) -> may go anywhere
        for c in self.nbrs(seq[i]) + self.nbrs(seq[(i + 1) % n]):
            for length in range(1, MAX_RUN + 1):
                runs[(pos[c], pos[c] + length - 1)] = False
                runs[(pos[c] - length + 1, pos[c])] = False
        for length in range(1, MAX_RUN + 1):
            runs[(i - length + 1, i)] = True   # ends at the gap
            runs[(i + 1, i + length)] = True   # starts after it
        best = None
        for (s, e), anywhere in sorted(runs.items()):
            if s < 1 or e >= n:
                continue   # the entry cell stays first
            p, q = seq[s - 1], seq[(e + 1) % n]
            out = self.edge[s - 1] + self.edge[e]
            most = out - abs(p[0] - q[0]) - abs(p[1] - q[1])   # the gain, or more
            if most <= 0:
                continue
            run = seq[s:e + 1]
            gain = None   # searched for only once a slot might beat it
            for u in (self._slots(run, s, e, i) if anywhere else (i,)):
                if s - 1 <= u <= e:
                    continue
                a, b = seq[u], seq[(u + 1) % n]
                ab = self.edge[u]
                for r in (run, run[::-1]):
                    f, t = r[0], r[-1]
                    if (abs(a[0] - f[0]) + abs(a[1] - f[1]) + abs(t[0] - b[0]) + abs(t[1] - b[1])
                            - ab >= most):
                        continue
                    if gain is None:
                        gain = out - self.dist(p, q)
                    cost = self.dist(a, r[0]) + self.dist(r[-1], b) - ab
                    if cost < gain and (best is None or gain - cost > best[0]):
                        best = (gain - cost, s, e, u, r)
        if best is None:
            return ()
        _, s, e, u, r = best
        ends = (seq[s - 1], seq[(e + 1) % n], seq[u], seq[(u + 1) % n], r[0], r[-1])
        if u > e:   # the run moves forwards, behind seq[u]
            self._splice(s, seq[e + 1:u + 1] + list(r))
        else:       # backwards, behind seq[u]
            self._splice(u + 1, list(r) + seq[u + 1:s])
        return ends

    def _slots(self, run: list[Cell], s: int, e: int, gap: int) -> list[int]:
        """Edges u (seq[u] -> seq[u + 1]) outside the run to insert it into:
        the gap itself and the edges at the grid neighbours of the run's ends."""
        n, pos = len(self.seq), self.pos
        slots = {gap}
        for end in (run[0], run[-1]):
            for c in self.nbrs(end):
                k = pos[c]
                slots.update((k - 1, k))
        return [u for u in sorted(slots) if 0 <= u < n]


__all__ = ["ClosedWalk"]
