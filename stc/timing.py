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

The way home (``--return``, ``time_round_trips``): after its tour each
robot walks back to its start, timed in space-time like its travel (A* over
(cell, step) with waits), and parks there; the entry cell and the tour's
rotation are chosen for the shortest whole round trip (walk in, cut tour,
walk home).  The owner of an area that holds another robot's start goes
first then: the other robot must leave before the owner's tour passes and
come home after it.  In the paper's model (areas hold their starts)
``walk_home`` times the walks home after the paths are known: the closed
tour already ends next to its start, so only the lead-in is walked back.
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

    def unpark(self, robot: int, cell: Cell) -> None:
        """The robot parked in ``cell`` goes on (its path is extended next)."""
        if self.parked.get(cell, (0, None))[1] == robot:
            del self.parked[cell]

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


def moves(cg: CellGraph, res: Reservations, x: Cell, t: int):
    """The cells a robot in ``x`` at step t may be in at step t + 1: a free
    4-neighbour, or ``x`` itself (a wait), that nobody holds then and
    through which it would not swap with anyone (every timed search's
    successors)."""
    index = cg.index
    rows, cols = cg.shape
    r, c = x
    for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1), x):
        if 0 <= y[0] < rows and 0 <= y[1] < cols and index[y] >= 0 and \
                not res.busy(t + 1, y) and not (y != x and res.swap(t + 1, x, y)):
            yield y


def unwind(parent: dict, s) -> list[Cell]:
    """The cells of a search's states from its first to ``s`` (``parent``:
    each state's predecessor, None for the first)."""
    out = []
    while s is not None:
        out.append(s[0])
        s = parent[s]
    out.reverse()
    return out


def _follow(res: Reservations, seq: list[Cell], t0: int, max_wait: int,
            park: bool = True) -> list[Cell] | None:
    """``seq`` (seq[0] held at step t0) walked as early as the others allow,
    waiting in place where the next cell is taken; None if a wait is not
    possible or too long, or the last cell cannot be parked in (``park``;
    else the robot goes on from there)."""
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
    while park and not res.can_park(cur, t):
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


def _tail_costs(tour: list[Cell], cuts: list[int], index: np.ndarray,
                home: np.ndarray | None) -> list[int]:
    """For each rotation k of the tour: the cells of its cut tour, plus the
    walk home from the cut tour's last cell (``home``: the walk from each
    cell, by cell index; None: no way home)."""
    if home is None:
        return list(cuts)
    L = len(tour)
    return [c + int(home[index[tour[(k + c - 1) % L]]]) for k, c in enumerate(cuts)]


def _plan_one(cg: CellGraph, res: Reservations, start: Cell, tour: list[Cell],
              cuts: list[int], h: np.ndarray, blocked: set[Cell], max_states: int,
              max_wait: int, max_tries: int = 24, t0: int = 0, *,
              home: tuple[Cell, np.ndarray] | None = None, home_states: int | None = None,
              home_left: list[int] | None = None):
    """The robot's timed path from ``start`` at step ``t0`` (the path begins
    with ``start``): A* over (cell, step) to one of its own cells x, then
    its tour from x cut after the last new cell; the entry x and its
    arrival are chosen for the shortest whole path (``h``: walk to a cell
    of the area plus the cut tour from there).  Returns (path, steps
    before the tour), or None.

    ``home`` = (cell, walk to it from each cell by index): after its tour
    the robot walks to that cell and parks there (``_walk_to``); ``h`` and
    the rotation then count that walk too, and the steps of the walk home
    are returned as well: (path, steps before the tour, steps after it)."""
    index = cg.index
    tail = _tail_costs(tour, cuts, index, home[1] if home else None)
    first: dict[Cell, int] = {}
    for k, x in enumerate(tour):
        if x not in first or tail[k] < tail[first[x]]:
            first[x] = k
    s0 = (start, t0)
    parent: dict[tuple[Cell, int], tuple[Cell, int] | None] = {s0: None}
    # among equal estimates the deepest state first (else every cell of
    # every shortest way is expanded before the goal)
    heap = [(t0 + int(h[index[start]]), -t0, start)]
    closed = set()
    best: tuple[int, list[Cell], int] | None = None
    tries = 0
    # the walks home searched from every try share one budget (and the
    # caller's, ``home_left``): boxed in (a packed dock) each would search as
    # much again (a new user's trial: 20 robots, four to a mega cell, timed
    # for minutes); the caller then tries another order, or says no way
    cap = 4 * (home_states or max_states)
    if home_left is None:
        home_left = [cap]
    mine = [min(cap, home_left[0])]
    while heap and len(parent) < max_states:
        f, negt, x = heapq.heappop(heap)
        t = -negt
        if best is not None and (f >= best[0] or tries >= max_tries):
            break
        if home is not None and mine[0] <= 0:
            break
        if (x, t) in closed:
            continue
        closed.add((x, t))
        if x in first:
            k = first[x]
            tries += 1
            rest = _follow(res, (tour[k:] + tour[:k])[:cuts[k]], t, max_wait, park=home is None)
            back: list[Cell] = []
            if rest is not None and home is not None:
                te = t + len(rest) - 1
                if best is None or te + 1 + int(home[1][index[rest[-1]]]) < best[0]:
                    # (not kept off the waiting robots' starts: in a packed dock
                    # they can wall a start in, and the robots have long left
                    # them by then; one that comes home later waits for it)
                    budget = home_states or 50 * (int(home[1][index[rest[-1]]]) + 20)
                    before = mine[0]
                    back = _walk_to(cg, res, rest[-1], te, home[0], home[1], set(),
                                    min(budget, mine[0]), max_wait, mine) or []
                    home_left[0] -= before - mine[0]
                if not back:
                    rest = None
            if rest is not None and (best is None or t + len(rest) + len(back[1:]) < best[0]):
                walk = unwind(parent, (x, t))
                best = (t + len(rest) + len(back[1:]), walk + rest[1:] + back[1:], len(walk) - 1,
                        len(back[1:]))
        for y in moves(cg, res, x, t):
            if y in blocked and y != start:
                continue
            s = (y, t + 1)
            if s in parent:
                continue
            parent[s] = (x, t)
            heapq.heappush(heap, (t + 1 + int(h[index[y]]), -(t + 1), y))
    if best is None:
        return None
    return (best[1], best[2]) if home is None else (best[1], best[2], best[3])


# --return: the states all walks home of one timing may search (about a
# minute of search here, then a clear error; a packed dock of 20 robots
# searched for more than 10 minutes before)
HOME_STATES_PER_TIMING = 3_000_000


def time_paths(free: np.ndarray, starts: list[Cell], tours: list[list[Cell]], *,
               max_states: int = 200_000, max_wait: int | None = None
               ) -> tuple[list[list[Cell]], list[int]]:
    """Each robot's timed path: from its start to one of its own cells, then
    its closed tour ``tours[i]`` from there, with waits where needed; no two
    robots meet (``stc.checker``'s rules).  Also, per robot, the steps
    before its tour starts.  Raises InputError if no order the planner
    tries works."""
    paths, pre, _ = _time(free, starts, tours, max_states, max_wait, home=False)
    return paths, pre


def time_round_trips(free: np.ndarray, starts: list[Cell], tours: list[list[Cell]], *,
                     max_states: int = 200_000, max_wait: int | None = None
                     ) -> tuple[list[list[Cell]], list[int], list[int]]:
    """``time_paths`` with the way home (``--return``): each path ends at its
    robot's start, where the robot parks.  Also, per robot, the steps before
    its tour and the steps of its walk home after it."""
    return _time(free, starts, tours, max_states, max_wait, home=True)


def _time(free: np.ndarray, starts: list[Cell], tours: list[list[Cell]], max_states: int,
          max_wait: int | None, home: bool):
    n = len(starts)
    cg = CellGraph(free)
    areas = [set(t) for t in tours]
    owner = {x: i for i, a in enumerate(areas) for x in a}
    # heuristic: the walk to a cell of the robot's area plus its cut tour
    # from there (and with the way home, the walk home from the tour's end)
    cuts = [cut_lengths(t) for t in tours]
    homes: list[np.ndarray | None] = [None] * n
    hs = []
    for i in range(n):
        if home:
            d = cg.bfs([cg.of(starts[i])])
            homes[i] = np.where(d >= 0, d, 1 << 30)
        tail = _tail_costs(tours[i], cuts[i], cg.index, homes[i])
        least: dict[int, int] = {}
        for x, c in zip(tours[i], tail):
            k = cg.of(x)
            least[k] = min(c, least.get(k, c))
        d = bfs_from(cg.nbr, list(least), list(least.values()))
        hs.append(np.where(d >= 0, d, 1 << 30))
    est = [int(hs[i][cg.of(starts[i])]) for i in range(n)]
    # a robot whose area holds another's start goes after that one (the
    # other leaves first); with the way home, before it (the other must also
    # come back after the owner's tour has passed its start)
    after: list[set[int]] = [set() for _ in range(n)]
    for i, s in enumerate(starts):
        j = owner.get(s)
        if j is not None and j != i:
            if home:
                after[i].add(j)
            else:
                after[j].add(i)
    order = _order(n, after, est)
    limit = max_wait if max_wait is not None else 4 * max(est) + 16
    # every walk home searched, over every order tried: at most this many
    # states (then the error below, at once, not minutes later)
    home_left = [HOME_STATES_PER_TIMING] if home else None
    for _attempt in range(n + 1):
        res = Reservations()
        out: list[list[Cell] | None] = [None] * n
        pre = [0] * n
        post = [0] * n
        failed = None
        for k, i in enumerate(order):
            blocked = {starts[j] for j in order[k + 1:]}
            back = (starts[i], homes[i]) if home else None
            # boxed in by waiting robots, a search would use up its budget:
            # a small one first (a few states per step of the walk)
            small = min(max_states, 50 * (est[i] + 20))
            p = _plan_one(cg, res, starts[i], tours[i], cuts[i], hs[i], blocked, small, limit,
                          home=back, home_left=home_left)
            if p is None:
                p = _plan_one(cg, res, starts[i], tours[i], cuts[i], hs[i], set(), max_states,
                              limit, home=back, home_states=max_states, home_left=home_left)
            if p is None:
                failed = i
                break
            out[i], pre[i] = p[0], p[1]
            if home:
                post[i] = p[2]
            res.add(i, p[0])
        if failed is None:
            return out, pre, post
        order = [failed] + [i for i in order if i != failed]
    raise InputError(f"robot {failed} at [{starts[failed][0]}, {starts[failed][1]}] finds no "
                     "way to its area" + (" and back" if home else "")
                     + " that keeps clear of the others")


def _walk_to(cg: CellGraph, res: Reservations, x0: Cell, t0: int, goal: Cell, h: np.ndarray,
             blocked: set[Cell], max_states: int, max_wait: int,
             left: list[int] | None = None) -> list[Cell] | None:
    """A timed walk from ``x0`` (held at step t0) to ``goal``, where the
    robot parks: A* over (cell, step) with waits, ``h`` the walk to the
    goal from each cell (by index; a lower bound will do), keeping clear of
    the others and of the cells ``blocked`` (but the goal).  The cells from
    x0 to the goal, or None (no way within ``max_states`` states and
    ``max_wait`` steps beyond ``h``)."""
    if goal in res.parked:
        return None
    index = cg.index
    # the goal is free for good after the last step anyone is in it: no
    # arrival counts before.  First: wait where the tour ends, then go, to
    # arrive just after that (the others have passed the way home too, as a
    # rule); else a search whose every state's estimate is at least that
    # (or it would try every wait of every way there), the deepest first
    # among equal estimates, then the nearest the goal
    clear = res.last.get(goal, -1)
    h0 = int(h[index[x0]])
    w = clear + 1 - t0 - h0
    if w > 0 and w <= max_wait and not any(res.busy(t0 + k, x0) for k in range(1, w + 1)):
        rest = _walk_to_from(cg, res, x0, t0 + w, goal, h, blocked, max_states,
                             max_wait - w, clear, left)
        if rest is not None:
            return [x0] * w + rest
    return _walk_to_from(cg, res, x0, t0, goal, h, blocked, max_states, max_wait, clear, left)


def _walk_to_from(cg: CellGraph, res: Reservations, x0: Cell, t0: int, goal: Cell,
                  h: np.ndarray, blocked: set[Cell], max_states: int, max_wait: int,
                  clear: int, left: list[int] | None = None) -> list[Cell] | None:
    """``left``: a budget of states shared with other searches; this one
    takes what it makes from it."""
    if left is not None:
        max_states = min(max_states, left[0])
    index = cg.index
    h0 = int(h[index[x0]])
    deadline = max(t0 + h0, clear) + max_wait
    parent: dict[tuple[Cell, int], tuple[Cell, int] | None] = {(x0, t0): None}
    heap = [(max(t0 + h0, clear), -t0, h0, x0)]
    closed = set()
    found = None
    while heap and len(parent) < max_states:
        _, negt, _, x = heapq.heappop(heap)
        t = -negt
        if (x, t) in closed:
            continue
        closed.add((x, t))
        if x == goal and res.can_park(x, t):
            found = unwind(parent, (x, t))
            break
        for y in moves(cg, res, x, t):
            if y in blocked and y != goal:
                continue
            s = (y, t + 1)
            hy = int(h[index[y]])
            if t + 1 + hy > deadline or s in parent:
                continue
            parent[s] = (x, t)
            heapq.heappush(heap, (max(t + 1 + hy, clear), -(t + 1), hy, y))
    if left is not None:
        left[0] -= len(parent)
    return found


def walk_home(free: np.ndarray, starts: list[Cell], paths: list[list[Cell]], *,
              max_states: int = 200_000, max_wait: int | None = None
              ) -> tuple[list[list[Cell]], list[int]]:
    """The timed paths ``paths`` (collision-free, each robot parked at its
    end), each followed by a walk back to its robot's start, where it parks
    (``--return`` in the paper's model); empty paths (dead robots) stay
    empty.  The walks are planned one robot after another against all the
    paths and the walks planned before, the longest round trip first; a
    robot not yet walked home waits at its path's end.  Returns the paths
    and each one's steps home.  Raises InputError if no order tried works."""
    n = len(paths)
    cg = CellGraph(free)
    ids = [i for i in range(n) if paths[i]]
    ends = {i: paths[i][-1] for i in ids}

    def far(i: int) -> int:
        (a, b), (c, d) = ends[i], starts[i]
        return len(paths[i]) + abs(a - c) + abs(b - d)

    # a robot that waits at its end on another's start walks home first
    after = {i: {j for j in ids if j != i and ends[j] == starts[i]} for i in ids}
    order = [ids[k] for k in _order(len(ids), [{ids.index(j) for j in after[i]} for i in ids],
                                    [far(i) for i in ids])]
    limit = max_wait if max_wait is not None else 4 * max((far(i) for i in ids), default=0) + 16
    rc = cg.cells
    hs: dict[int, np.ndarray] = {}
    for i in ids:
        (a, b), (c, d) = ends[i], starts[i]
        if abs(a - c) + abs(b - d) <= 1:   # (the tour's last move): the walk is the distance
            hs[i] = np.abs(rc[:, 0] - c) + np.abs(rc[:, 1] - d)
        else:                              # (a lead-in walked back): the walk over free cells
            dist = cg.bfs([cg.of(starts[i])])
            hs[i] = np.where(dist >= 0, dist, 1 << 30)
    for _attempt in range(2 * len(ids) + 2):
        res = Reservations()
        for i in ids:
            res.add(i, paths[i])
        out = [list(p) for p in paths]
        back = [0] * n
        failed = None
        for i in order:
            res.unpark(i, ends[i])
            leg = _walk_to(cg, res, ends[i], len(paths[i]) - 1, starts[i], hs[i], set(),
                           max_states, limit)
            if leg is None:
                failed = i
                break
            out[i] = paths[i] + leg[1:]
            back[i] = len(leg) - 1
            res.add(i, out[i])
        if failed is None:
            return out, back
        # blocked by robots walked home before it: first; by robots still
        # waiting at their ends: last
        rest = [i for i in order if i != failed]
        order = [failed] + rest if order[0] != failed else rest + [failed]
    raise InputError(f"robot {failed} at [{starts[failed][0]}, {starts[failed][1]}] finds no "
                     "way back to its start that keeps clear of the others")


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


__all__ = ["Reservations", "moves", "time_paths", "time_round_trips", "unwind", "walk_home"]
