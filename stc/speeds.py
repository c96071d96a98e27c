"""Mixed fleets (issue 16, item 3): robots of different speeds, and costs in time.

A robot's speed is in cells per second (``--speeds v0,v1,...``; 1 by default).
Everything the robots compare (the trees' costs, bids, awards, quotes, the
improvement phase's path lengths) is an integer, so each robot's cost is its
time in integer *ticks*: its cells times its *pace*, the ticks it takes per
cell::

    pace_i = round(K / (speed_i / slowest)) / g      K = 720720 = lcm(1, ..., 16)

where g is the greatest common divisor of the rounded values.  Only the
ratios count (80 and 160 cells/s are 1 and 2).  720720 / r is an integer for
every ratio r = p/q with p in 1..16 (and whatever q divides it by), so simple
ratios are exact: speeds 1 and 2 give paces 2 and 1, 1 and 1.5 give 3 and 2,
0.5 and 1 give 2 and 1.  Other ratios are rounded to 1 part in about 10^6 of
K / r.  Dividing by g keeps the numbers small and makes a fleet
of equal speeds (whatever the speed) pace 1 everywhere: its plans are the
very same as before speeds existed.  A tick is g / K seconds (exactly, for
exact paces): ``ticks_per_second``.

The plan's times come from the speeds themselves, not the paces: a robot's
time is len(path) / speed (``mission_time``), and its path is timed in ticks
(``timed_conflicts``: each cell of the path held for one pace).
"""
from __future__ import annotations

from math import gcd, lcm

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
    raw = _raw(speeds)
    g = gcd(*raw)
    return tuple(p // g for p in raw)


def _raw(speeds) -> list[int]:
    """K over each speed's ratio to the slowest, rounded."""
    slow = min(speeds)
    return [max(1, round(K * slow / v)) for v in speeds]


def ticks_per_second(speeds) -> float:
    """How many ticks make a second (1 without speeds: a tick is one cell of
    a robot at speed 1).  Exact when the paces are."""
    if not speeds:
        return 1.0
    return K * min(speeds) / gcd(*_raw(speeds))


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


def retime(paths: list[list], pace, travel: list[int] | None = None
           ) -> tuple[list[list], list[int] | None]:
    """Timed paths for a fleet of mixed paces (``timed_conflicts`` finds
    none), from paths timed in steps (``stc.roots.retime_lead_ins``,
    ``stc.timing.time_paths``: collision-free when every robot takes one
    step per tick).  Paths that do not meet in ticks are kept as they are.

    Else each robot keeps its cells in their order and only the times
    change, as an action dependency graph does when it executes a discrete
    multi-robot plan on robots of other speeds (Hoenig et al. 2016): the
    robots enter each cell in the order the step-timed paths enter it, each
    only once the one before has left.  Every robot moves as early as that
    and its own pace allow (an enter waits for whole steps of its own: a
    wait repeats a cell), so the robots keep the step plan's order in every
    cell; no two are in one cell at once, none passes through another (a
    swap in ticks would be one in the step plan), and a parked robot is the
    last in its cell.  ``travel``: the steps before each tour (issue 15),
    moved with the waits.  Raises InputError if the step plan's order has a
    cycle (robots moving round a ring in one step)."""
    n = len(paths)
    if not timed_conflicts(list(range(n)), paths, pace, limit=1):
        return paths, travel
    # visits: per robot, (cell, step entered); consecutive repeats are one visit
    visits: list[list[tuple[tuple, int]]] = []
    mark: list[list[int]] = []            # path index -> visit index
    for p in paths:
        vs, mk = [], []
        for k, x in enumerate(p):
            x = tuple(x)
            if not vs or vs[-1][0] != x:
                vs.append((x, k))
            mk.append(len(vs) - 1)
        visits.append(vs)
        mark.append(mk)
    # who was in each cell before each visit (the step plan's order)
    order: dict[tuple, list[tuple[int, int, int]]] = {}
    for i, vs in enumerate(visits):
        for j, (x, k) in enumerate(vs):
            order.setdefault(x, []).append((k, i, j))
    before: dict[tuple[int, int], tuple[int, int]] = {}   # (robot, visit) -> previous visitor's
    for got in order.values():
        got.sort()
        for (_, i0, j0), (_, i1, j1) in zip(got, got[1:]):
            if i0 != i1:
                before[(i1, j1)] = (i0, j0)
    # earliest enter ticks, robot by robot as far as the others allow
    enter: list[list[int]] = [[0] + [-1] * (len(vs) - 1) if vs else [] for vs in visits]
    nxt = [1] * n                              # each robot's next visit to time
    progress = True
    while progress:
        progress = False
        for i in range(n):
            vs, q, e = visits[i], pace[i], enter[i]
            while nxt[i] < len(vs):
                j = nxt[i]
                t = e[j - 1] + q
                prev = before.get((i, j))
                if prev is not None:
                    pi, pj = prev
                    if pj + 1 >= len(visits[pi]):
                        raise InputError(f"mixed speeds: robot {i} would enter {list(vs[j][0])} "
                                         f"where robot {pi} is parked")
                    left = enter[pi][pj + 1]   # when the one before leaves the cell
                    if left < 0:
                        break                  # not known yet
                    if left > t:
                        t += -(-(left - t) // q) * q
                e[j] = t
                nxt[i] += 1
                progress = True
    stuck = [i for i in range(n) if nxt[i] < len(visits[i])]
    if stuck:
        raise InputError(f"mixed speeds: robots {stuck} move round a ring in one step of the "
                         "step plan; no timing keeps its order")
    out = []
    for i in range(n):
        vs, q, e = visits[i], pace[i], enter[i]
        path = []
        for j, (x, _) in enumerate(vs):
            stay = (e[j + 1] - e[j]) // q if j + 1 < len(vs) else 1
            path.extend([list(x)] * stay)
        out.append(path)
    new_travel = None
    if travel is not None:
        new_travel = [enter[i][mark[i][k]] // pace[i] if paths[i] else k
                      for i, k in enumerate(travel)]
    return out, new_travel


__all__ = ["K", "check_speeds", "paces", "ticks_per_second", "uniform", "mission_time",
           "time_lower_bound", "timed_conflicts", "retime"]


MAX_MISSION_PACE = 16   # ticks per cell, at most, on a mission of a mixed fleet


def mission_paces(speeds) -> tuple[int, ...]:
    """The paces a mission of these speeds runs at (``paces``), or an
    InputError: a mission drives every robot on one tick clock, one path
    entry per tick (``tick_path``), so the slowest robot's pace is the
    length of its paths over its cells.  Speeds of simple ratios (1 and 2,
    1 and 1.5, 0.5, 1 and 2) keep the paces small."""
    got = paces(speeds)
    if got and max(got) > MAX_MISSION_PACE:
        # (the ticks the ratios need, at the least: 1 and 1.7 need 17, though
        # their rounded paces do not reduce that far)
        from fractions import Fraction

        ratios = [Fraction(min(speeds) / v).limit_denominator(10 ** 4) for v in speeds]
        need = lcm(*(x.denominator for x in ratios))
        if need <= MAX_MISSION_PACE:
            need = max(got)   # (near a simple ratio, not on it: 1 and 2.00001)
        raise InputError(f"--speeds for a mission: {', '.join(f'{v:g}' for v in speeds)} need "
                         f"{need} ticks per cell for the slowest robot, more than "
                         f"{MAX_MISSION_PACE}; give speeds of simpler ratios (e.g. 1 and 2, or "
                         "1 and 1.5)")
    return got


def tick_path(path, pace: int) -> list:
    """A path timed in the robot's own steps (``timed_conflicts``: entry k
    held during ticks [k pace, (k + 1) pace)) as one entry per tick."""
    return [x for x in path for _ in range(pace)]


def mission_clock(paths: dict, speeds) -> tuple[dict, dict | None, float]:
    """A mission's timed paths on one clock: (the paths, each robot's pace
    or None, steps per second).  One speed for all: the paths as they are,
    at that speed.  A mixed fleet: tick paths (``tick_path``), at
    ``ticks_per_second``, so every executor, the tracker and the hand-over
    count one step per tick."""
    if uniform(speeds):
        return dict(paths), None, float(speeds[0]) if speeds else 1.0
    pace = mission_paces(speeds)
    return ({r: tick_path(p, pace[r]) for r, p in paths.items()}, {r: pace[r] for r in paths},
            ticks_per_second(speeds))
