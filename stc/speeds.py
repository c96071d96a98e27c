"""Mixed fleets (issue 16, item 3): robots of different speeds, and costs in time.

A robot's speed is in cells per second (``--speeds v0,v1,...``; 1 by default).
Everything the robots compare (the trees' costs, bids, awards, quotes, the
improvement phase's path lengths) is an integer, so each robot's cost is its
time in integer *ticks*: its cells times its *pace*, the ticks it takes per
cell::

    pace_i = round(K / speed_i) / g      K = 720720 = lcm(1, ..., 16)

where g is the greatest common divisor of the rounded values.  720720 / v is
an integer for every speed v = p/q with p in 1..16 (and whatever q divides it
by), so simple ratios are exact: speeds 1 and 2 give paces 2 and 1, 1 and 1.5
give 3 and 2, 0.5 and 1 give 2 and 1.  Other speeds are rounded to 1 part in
about 10^6 of K / v.  Dividing by g keeps the numbers small and makes a fleet
of equal speeds (whatever the speed) pace 1 everywhere: its plans are the
very same as before speeds existed.  A tick is g / K seconds (exactly, for
exact paces): ``ticks_per_second``.

The plan's times come from the speeds themselves, not the paces: a robot's
time is len(path) / speed (``mission_time``), and its path is timed in ticks
(``timed_conflicts``: each cell of the path held for one pace).
"""
from __future__ import annotations

from math import gcd

from .errors import InputError

K = 720720
MAX_RATIO = 1000.0   # fastest / slowest: keeps every cost a small integer


def check_speeds(speeds, n: int) -> tuple[float, ...] | None:
    """The speeds of a run of n robots as a tuple (None: all 1), or an
    InputError naming what is wrong."""
    if speeds is None:
        return None
    speeds = tuple(float(v) for v in speeds)
    if len(speeds) != n:
        raise InputError(f"--speeds: {len(speeds)} speeds for {n} robots (one per robot)")
    for i, v in enumerate(speeds):
        if not v > 0 or v == float("inf"):
            raise InputError(f"--speeds: robot {i}'s speed {v:g} is not a positive number")
    if max(speeds) > MAX_RATIO * min(speeds):
        raise InputError(f"--speeds: the fastest robot is more than {MAX_RATIO:g} times faster "
                         "than the slowest")
    return speeds


def paces(speeds, n: int | None = None) -> tuple[int, ...]:
    """Each robot's ticks per cell (see the module's docstring); all 1 without speeds."""
    if not speeds:
        return (1,) * (n or 0)
    raw = [max(1, round(K / v)) for v in speeds]
    g = gcd(*raw)
    return tuple(p // g for p in raw)


def ticks_per_second(speeds) -> float:
    """How many ticks make a second (1 without speeds: a tick is one cell of
    a robot at speed 1).  Exact when the paces are."""
    if not speeds:
        return 1.0
    raw = [max(1, round(K / v)) for v in speeds]
    return K / gcd(*raw)


def uniform(speeds) -> bool:
    """Do all robots have one speed (so every pace is 1)?"""
    return not speeds or len(set(speeds)) == 1


def mission_time(paths, speeds) -> float:
    """The longest path's time in seconds: max of len(path) / speed."""
    speeds = speeds or [1.0] * len(paths)
    return max((len(p) / v for p, v in zip(paths, speeds) if p), default=0.0)


def time_lower_bound(free_cells: int, speeds) -> float:
    """The speed-weighted LB: every free cell entered once, by a fleet whose
    speeds add up: free cells / total speed (seconds)."""
    total = sum(speeds)
    return free_cells / total if total else 0.0


def timed_conflicts(ids, paths, pace, limit: int = 20) -> list[str]:
    """Collisions of timed paths in ticks: robot i holds ``path[k]`` during
    ticks [k pace_i, (k + 1) pace_i) and stays parked in its last cell from
    then on.  Two robots in one cell at once, two robots that swap two cells
    at the same tick, or a robot entering a cell where another is parked is a
    conflict.  With equal paces this is ``stc.checker``'s check by steps."""
    out: list[str] = []
    spans: dict[tuple[int, int], list[tuple[int, float, int]]] = {}
    moves: dict[tuple[int, tuple, tuple], int] = {}
    for rid, p, q in zip(ids, paths, pace):
        if not p:
            continue
        k = 0
        while k < len(p):
            j = k
            while j + 1 < len(p) and p[j + 1] == p[k]:
                j += 1            # a wait: one span
            end = float("inf") if j == len(p) - 1 else (j + 1) * q
            spans.setdefault(tuple(p[k]), []).append((k * q, end, rid))
            if j + 1 < len(p):
                moves[((j + 1) * q, tuple(p[j]), tuple(p[j + 1]))] = rid
            k = j + 1
    for cell, got in spans.items():
        got.sort()
        reach_end, who = -1.0, -1
        for t0, t1, rid in got:
            if t0 < reach_end and rid != who:
                out.append(f"robots {who} and {rid} are both in {list(cell)} at tick {t0}")
                if len(out) >= limit:
                    return out
            if t1 > reach_end:
                reach_end, who = t1, rid
    for (t, a, b), rid in moves.items():
        other = moves.get((t, b, a))
        if other is not None and other != rid and rid < other:
            out.append(f"robots {rid} and {other} swap {list(a)} and {list(b)} at tick {t}")
            if len(out) >= limit:
                break
    return out


class _Cells:
    """The ticks each cell is held: sorted (from, to) spans per cell (``to``
    inf: parked there), and the moves (tick, from, to)."""

    def __init__(self):
        self.spans: dict[tuple, list[tuple[int, float]]] = {}
        self.moves: set[tuple] = set()

    def free(self, x, t0: int, t1: float) -> bool:
        return not any(a < t1 and t0 < b for a, b in self.spans.get(x, ()))

    def add(self, x, t0: int, t1: float) -> None:
        self.spans.setdefault(x, []).append((t0, t1))

    def remove(self, x, t0: int, t1: float) -> None:
        self.spans[x].remove((t0, t1))


def _follow(res: _Cells, seq: list, p: int, max_wait: int) -> list | None:
    """``seq`` (no cell twice in a row) walked from tick 0 at pace p, as
    early as the others allow, waiting whole steps in place where the next
    cell is taken; the path (a wait repeats a cell), or None when waiting is
    not possible (someone comes through the cell waited in) or too long."""
    out = [seq[0]]
    t = 0                       # when the robot entered out[-1]
    if not res.free(seq[0], 0, p):
        return None
    waited = 0
    for cur, nxt in zip(seq, seq[1:]):
        t += p                  # the earliest it can leave cur
        while not res.free(nxt, t, t + p) or (t, nxt, cur) in res.moves:
            if waited >= max_wait or not res.free(cur, t, t + p):
                return None
            out.append(cur)
            t += p
            waited += 1
        out.append(nxt)
    if not res.free(seq[-1], t, float("inf")):
        return None             # someone comes through where it would park
    return out


def _reserve(res: _Cells, path: list, p: int) -> None:
    for k, x in enumerate(path):
        last = k == len(path) - 1
        res.add(x, k * p, float("inf") if last else (k + 1) * p)
        if not last and path[k + 1] != x:
            res.moves.add(((k + 1) * p, x, path[k + 1]))


def retime(paths: list[list], pace, travel: list[int] | None = None
           ) -> tuple[list[list], list[int] | None]:
    """Timed paths for a fleet of mixed paces (``timed_conflicts`` finds
    none), from paths timed in steps (``stc.roots.retime_lead_ins``,
    ``stc.timing.time_paths``: collision-free when every robot takes one
    step per tick).  Paths that do not meet in ticks are kept as they are.
    Else every robot walks its cells in the same order, one robot after
    another (prioritized, as ``stc.timing``): a robot that passes another's
    start goes after it, else the longest first; each waits whole steps of
    its own where the next cell is taken.  A robot that cannot is moved to
    the front and the timing restarts.  ``travel``: the steps before each
    tour (issue 15), moved along with the waits.  Raises InputError if no
    order works."""
    ids = list(range(len(paths)))
    if not timed_conflicts(ids, paths, pace, limit=1):
        return paths, travel
    n = len(paths)
    seqs, marks = [], []
    for p in paths:
        seq, mark = [], []
        for x in p:
            if not seq or seq[-1] != x:
                seq.append(x)
            mark.append(len(seq) - 1)      # path index -> index in seq
        seqs.append(seq)
        marks.append(mark)
    starts = {tuple(s[0]): i for i, s in enumerate(seqs) if s}
    after = [set() for _ in range(n)]      # after[i]: robots that go before i
    for i, seq in enumerate(seqs):
        for x in seq[1:]:
            j = starts.get(tuple(x))
            if j is not None and j != i:
                after[i].add(j)
    est = [len(s) * q for s, q in zip(seqs, pace)]
    order, left = [], set(i for i in range(n) if seqs[i])
    while left:
        ready = [j for j in left if not (after[j] & left)] or list(left)
        j = min(ready, key=lambda j: (-est[j], j))
        order.append(j)
        left.discard(j)
    limit = 4 * max(len(s) for s in seqs if s) + 16
    for _attempt in range(n + 1):
        res = _Cells()
        waiting = {i: (tuple(seqs[i][0]), 0, float("inf")) for i in order}
        for i, (x, a, b) in waiting.items():
            res.add(x, a, b)           # not timed yet: on its start
        out: list[list | None] = [None] * n
        failed = None
        for i in order:
            res.remove(*waiting.pop(i))
            got = _follow(res, [tuple(x) for x in seqs[i]], pace[i], limit)
            if got is None:
                failed = i
                break
            _reserve(res, got, pace[i])
            out[i] = got
        if failed is None:
            for i in range(n):
                if out[i] is None:
                    out[i] = paths[i]
            new_travel = None
            if travel is not None:
                new_travel = []
                for i, k in enumerate(travel):
                    if not paths[i]:
                        new_travel.append(k)
                        continue
                    j = marks[i][k]    # the tour's first cell, in seq
                    arrived, seen = 0, 0
                    for t in range(1, len(out[i])):
                        if out[i][t] != out[i][t - 1]:
                            seen += 1
                            if seen == j:
                                arrived = t
                                break
                    new_travel.append(arrived if j else 0)
            return [list(p) for p in out], new_travel
        order = [failed] + [i for i in order if i != failed]
    raise InputError(f"mixed speeds: robot {failed} finds no timing of its path that keeps clear "
                     "of the others")


__all__ = ["K", "check_speeds", "paces", "ticks_per_second", "uniform", "mission_time",
           "time_lower_bound", "timed_conflicts", "retime"]
