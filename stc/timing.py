"""Timed paths for robots that travel before they cover (issue 15).

Each robot's tour stays in its own cells, so tours never meet; a robot's
travel crosses other robots' areas and can meet them, and so can robots that
wait in the dock.  ``time_paths`` plans the robots one after another
(prioritized planning, Erdmann and Lozano-Perez 1987), each against the
timed paths of those before it:

* the travel is an A* search over (cell, step) from the start (moves to the
  four neighbours or a wait), with the walking distance to the robot's own
  cells as heuristic;
* from the first of its own cells it reaches, the robot walks its closed
  tour rotated to start there (any cell of a closed tour can be its first),
  waiting where another robot crosses in front of it;
* a robot that has finished stays parked in its last cell, so that cell
  must stay clear of everyone afterwards.

Order: a robot whose area holds another robot's start goes after it (the
other has to leave first), else the longest path first (it has the least
slack).  Robots not planned yet sit on their start cells, which a robot's
travel keeps clear of.  A robot that finds no way is moved to the front and
the planning restarts.  Waits are repeated cells in a path; the makespan
counts them.
"""
from __future__ import annotations

import heapq

import numpy as np

from .entries import CellGraph, bfs_from
from .errors import InputError

Cell = tuple[int, int]


class Reservations:
    """The timed paths planned so far: who is where at each step, where the
    finished robots park, and the last step anyone is in each cell."""

    def __init__(self):
        self.at: list[dict[Cell, int]] = []
        self.parked: dict[Cell, tuple[int, int]] = {}
        self.last: dict[Cell, int] = {}

    def add(self, robot: int, path: list[Cell], park: bool = True) -> None:
        """``path[t]`` is held at step t; then its last cell for good, unless
        ``park`` is False (the robot's path goes on, planned later)."""
        at, last = self.at, self.last
        for t, x in enumerate(path):
            while len(at) <= t:
                at.append({})
            at[t][x] = robot
            if last.get(x, -1) < t:
                last[x] = t
        if park:
            self.parked[path[-1]] = (len(path) - 1, robot)

    def busy(self, t: int, x: Cell) -> bool:
        if t < len(self.at) and x in self.at[t]:
            return True
        park = self.parked.get(x)
        return park is not None and t > park[0]

    def swap(self, t: int, a: Cell, b: Cell) -> bool:
        """Does someone move b -> a while we move a -> b (steps t-1 -> t)?"""
        if 0 < t < len(self.at):
            j = self.at[t - 1].get(b)
            return j is not None and self.at[t].get(a) == j
        return False

    def can_park(self, x: Cell, t: int) -> bool:
        """May a robot stay in x from step t on?"""
        return self.last.get(x, -1) <= t and not (x in self.parked)


def _follow(res: Reservations, seq: list[Cell], t0: int, max_wait: int) -> list[Cell] | None:
    """``seq`` (seq[0] held at step t0) walked as early as the others allow,
    waiting in place where the next cell is taken; None if a wait is not
    possible or too long, or the last cell cannot be parked in."""
    out = [seq[0]]
    t = t0
    cur = seq[0]
    waited = 0
    for nxt in seq[1:]:
        while res.busy(t + 1, nxt) or res.swap(t + 1, cur, nxt):
            if res.busy(t + 1, cur) or waited >= max_wait:
                return None
            out.append(cur)
            t += 1
            waited += 1
        out.append(nxt)
        t += 1
        cur = nxt
    while not res.can_park(cur, t):
        if res.busy(t + 1, cur) or waited >= max_wait:
            return None
        out.append(cur)
        t += 1
        waited += 1
    return out


def cut_lengths(tour: list[Cell]) -> list[int]:
    """For each rotation start k of the closed walk ``tour``: the cells of
    its shortest prefix that still covers every cell of the walk (what
    follows the last new cell only repeats: a robot need not come back)."""
    L = len(tour)
    nxt: dict[Cell, int] = {}
    heap: list[tuple[int, Cell]] = []
    out = [0] * L
    for j in range(2 * L - 1, -1, -1):
        x = tour[j % L]
        nxt[x] = j
        heapq.heappush(heap, (-j, x))
        if j < L:
            while nxt[heap[0][1]] != -heap[0][0]:
                heapq.heappop(heap)
            out[j] = -heap[0][0] - j + 1
    return out


def _plan_one(cg: CellGraph, res: Reservations, start: Cell, tour: list[Cell],
              cuts: list[int], h: np.ndarray, blocked: set[Cell], max_states: int,
              max_wait: int, max_tries: int = 24, t0: int = 0) -> tuple[list[Cell], int] | None:
    """The robot's timed path from ``start`` at step ``t0``: A* over (cell,
    step) to one of its own cells x, then its tour from x cut after the last
    new cell; the entry x and its arrival are chosen for the shortest whole
    path (``h``: walk to a cell of the area plus the cut tour from there).
    The path returned begins with ``start`` (at step t0)."""
    first: dict[Cell, int] = {}
    for k, x in enumerate(tour):
        if x not in first or cuts[k] < cuts[first[x]]:
            first[x] = k
    index = cg.index
    rows, cols = cg.shape
    s0 = (start, t0)
    parent: dict[tuple[Cell, int], tuple[Cell, int] | None] = {s0: None}
    # among equal estimates the deepest state first (else every cell of
    # every shortest way is expanded before the goal)
    heap = [(t0 + int(h[index[start]]), -t0, start)]
    closed = set()
    best: tuple[int, list[Cell], int] | None = None
    tries = 0
    while heap and len(parent) < max_states:
        f, negt, x = heapq.heappop(heap)
        t = -negt
        if best is not None and (f >= best[0] or tries >= max_tries):
            break
        if (x, t) in closed:
            continue
        closed.add((x, t))
        if x in first:
            k = first[x]
            tries += 1
            rest = _follow(res, (tour[k:] + tour[:k])[:cuts[k]], t, max_wait)
            if rest is not None and (best is None or t + len(rest) < best[0]):
                walk = []
                s = (x, t)
                while s is not None:
                    walk.append(s[0])
                    s = parent[s]
                walk.reverse()
                best = (t + len(rest), walk + rest[1:], len(walk) - 1)
        r, c = x
        for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1), x):
            if not (0 <= y[0] < rows and 0 <= y[1] < cols) or index[y] < 0:
                continue
            if y in blocked and y != start:
                continue
            s = (y, t + 1)
            if s in parent or res.busy(t + 1, y) or (y != x and res.swap(t + 1, x, y)):
                continue
            parent[s] = (x, t)
            heapq.heappush(heap, (t + 1 + int(h[index[y]]), -(t + 1), y))
    return None if best is None else (best[1], best[2])


def time_paths(free: np.ndarray, starts: list[Cell], tours: list[list[Cell]], *,
               max_states: int = 200_000, max_wait: int | None = None
               ) -> tuple[list[list[Cell]], list[int]]:
    """Each robot's timed path: from its start to one of its own cells, then
    its closed tour ``tours[i]`` from there, with waits where needed; no two
    robots meet (``stc.checker``'s rules).  Also, per robot, the steps
    before its tour starts.  Raises InputError if no order the planner
    tries works."""
    n = len(starts)
    cg = CellGraph(free)
    areas = [set(t) for t in tours]
    owner = {x: i for i, a in enumerate(areas) for x in a}
    # heuristic: the walk to a cell of the robot's area plus its cut tour from there
    cuts = [cut_lengths(t) for t in tours]
    hs = []
    for i in range(n):
        least: dict[int, int] = {}
        for x, c in zip(tours[i], cuts[i]):
            k = cg.of(x)
            least[k] = min(c, least.get(k, c))
        d = bfs_from(cg.nbr, list(least), list(least.values()))
        hs.append(np.where(d >= 0, d, 1 << 30))
    est = [int(hs[i][cg.of(starts[i])]) for i in range(n)]
    # a robot whose area holds another's start goes after that one
    after: list[set[int]] = [set() for _ in range(n)]
    for i, s in enumerate(starts):
        j = owner.get(s)
        if j is not None and j != i:
            after[j].add(i)
    order = _order(n, after, est)
    limit = max_wait if max_wait is not None else 4 * max(est) + 16
    for _attempt in range(n + 1):
        res = Reservations()
        out: list[list[Cell] | None] = [None] * n
        pre = [0] * n
        failed = None
        for k, i in enumerate(order):
            blocked = {starts[j] for j in order[k + 1:]}
            # boxed in by waiting robots, a search would use up its budget:
            # a small one first (a few states per step of the walk)
            small = min(max_states, 50 * (est[i] + 20))
            p = _plan_one(cg, res, starts[i], tours[i], cuts[i], hs[i], blocked, small, limit)
            if p is None:
                p = _plan_one(cg, res, starts[i], tours[i], cuts[i], hs[i], set(), max_states,
                              limit)
            if p is None:
                failed = i
                break
            out[i], pre[i] = p
            res.add(i, p[0])
        if failed is None:
            return out, pre  # type: ignore[return-value]
        order = [failed] + [i for i in order if i != failed]
    raise InputError(f"robot {failed} at [{starts[failed][0]}, {starts[failed][1]}] finds no "
                     "way to its area that keeps clear of the others")


def _order(n: int, after: list[set[int]], est: list[int]) -> list[int]:
    """Robots by precedence (``after[j]``: robots that go before j), the
    longest estimated path first among those free to go; cycles broken at
    the longest."""
    before = [set(after[j]) for j in range(n)]
    left = set(range(n))
    out = []
    while left:
        ready = [j for j in left if not (before[j] & left)]
        if not ready:
            ready = list(left)
        j = min(ready, key=lambda j: (-est[j], j))
        out.append(j)
        left.discard(j)
    return out


__all__ = ["Reservations", "time_paths"]
