"""An independent check of a mission's timeline (issue 16, "Done when").

It trusts only the map's grid, the robots' starts and the timeline (and the
failures, when given): every free cell reachable from the starts must be
entered; each robot starts at its start at t=0, steps only to a free
4-neighbouring cell (or stays), and never goes back in time; no two robots
are in one cell at once (a robot is in its last-entered cell until its next
entry; a robot that stopped, finished or dead, stays there, a dead robot
being an obstacle where it died); no two robots swap cells at one instant;
and a robot lost at time t enters nothing after t.  Given the robots'
speeds (cells/s), none enters cells faster than its speed: a new cell 1/speed
at least after the one before (a mixed fleet's slow robots too).  A failure may name cells
past the dead robot's last entry where it may stand (it drove on unheard:
``Failure.may_be_in``): nobody may enter them after it was lost either.
Cells that a dead robot cut off for good (it stopped in the only way to
them, or may stand there, and no live robot is beyond it) are counted
(``cut_off``), not missed.  Problems are one line each, like ``stc.checker``.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from stc.checker import CheckResult
from stc.metrics import reachable_cells

from .timeline import Entry, Failure, TimelineError, read_failures, read_timeline

Cell = tuple[int, int]
SPEED_SLACK = 0.0015   # s: a timeline's times are whole milliseconds


def check_timeline(entries: Sequence[Entry], free: np.ndarray, starts: dict[int, Cell],
                   failures: Sequence[Failure] = (), *, tolerance: float = 0.0,
                   grace: float = 0.0, max_problems: int = 20,
                   speeds: dict[int, float] | None = None,
                   complete: bool = True) -> CheckResult:
    """``starts``: robot id -> start cell, for the robots that executed.
    ``tolerance`` (s): entries this close in time count as one instant (for
    clocks of whole milliseconds).  ``grace`` (s): a robot that enters the
    cell where a robot stopped for good (its last entry), within ``grace``
    of that robot's failure being seen (before or after: it may have died
    a little before it was seen), bumped into it before any re-plan could
    reach it (a robot close behind another that dies): such entries are
    counted (``metrics["bumps"]``), not problems.  Any other is a problem,
    as is every meeting of two live robots.  ``speeds``: robot id -> cells/s
    (the plan's ``robots[].speed``), the fastest each may go.  ``complete``
    False: a mission stopped before its end (Ctrl-C): cells never entered
    are no problem (everything else still is)."""
    res = CheckResult()
    bad = res.problems

    def fail(msg: str) -> None:
        if len(bad) < max_problems:
            bad.append(msg)

    free = np.asarray(free, dtype=bool)
    rows, cols = free.shape
    died: dict[int, float] = {}
    may_be_in: dict[Cell, tuple[int, float]] = {}   # cell -> (dead robot, since)
    for f in failures:
        died[f.robot] = min(f.t, died.get(f.robot, f.t))
        for x in f.may_be_in:
            may_be_in.setdefault(tuple(x), (f.robot, f.t))
    by_robot: dict[int, list[Entry]] = {r: [] for r in starts}
    for e in entries:
        if e.robot not in by_robot:
            fail(f"robot {e.robot} is in the timeline but has no start")
            continue
        by_robot[e.robot].append(e)

    covered = np.zeros_like(free)
    bumps: list[str] = []   # (entries a re-plan could not have kept out: counted)
    for r, es in by_robot.items():
        start = tuple(starts[r])
        if not es:
            fail(f"robot {r} has no entry (its start at t=0)")
            continue
        if (es[0].row, es[0].col) != start or es[0].t != 0:
            fail(f"robot {r}: first entry {[es[0].row, es[0].col]} at t={es[0].t:g}, "
                 f"not its start {list(start)} at t=0")
        prev = None
        for e in es:
            cell = (e.row, e.col)
            if not (0 <= e.row < rows and 0 <= e.col < cols):
                fail(f"robot {r}: t={e.t:g} at {list(cell)} is off the map")
                prev = None
                continue
            if not free[cell]:
                fail(f"robot {r}: t={e.t:g} at {list(cell)} is on an obstacle")
            covered[cell] = True
            if prev is not None:
                if e.t < prev.t:
                    fail(f"robot {r}: t={e.t:g} comes after t={prev.t:g}")
                if abs(e.row - prev.row) + abs(e.col - prev.col) > 1:
                    fail(f"robot {r}: jump from {[prev.row, prev.col]} to {list(cell)} "
                         f"at t={e.t:g}")
                v = (speeds or {}).get(r)
                # (times of whole milliseconds, and sums of floats: 1.5 ms slack)
                if v and cell != (prev.row, prev.col) and \
                        e.t - prev.t < 1 / v - max(tolerance, SPEED_SLACK):
                    fail(f"robot {r}: enters {list(cell)} at t={e.t:g}, {e.t - prev.t:.3f} s "
                         f"after {[prev.row, prev.col]}: faster than its {v:g} cells/s")
            if r in died and e.t > died[r] + tolerance:
                fail(f"robot {r} was lost at t={died[r]:g} but enters {list(cell)} at t={e.t:g}")
            where = may_be_in.get(cell)
            if where is not None and where[0] != r and e.t > where[1] + tolerance:
                msg = (f"robot {r} enters {list(cell)} at t={e.t:g}, where robot {where[0]}, "
                       f"lost at t={where[1]:g}, may stand")
                if e.t <= where[1] + grace:
                    bumps.append(msg)   # (on its way before any re-plan could reach it)
                else:
                    fail(msg)
            prev = e

    reach = reachable_cells(free, [tuple(s) for s in starts.values()
                                   if 0 <= s[0] < rows and 0 <= s[1] < cols])
    # Cells a dead robot cut off for good (it stopped in the door to them, or
    # may stand there, and no live robot is behind it) nobody could enter
    # after: counted.
    lost = np.zeros_like(free)
    if died:
        open_ = free.copy()
        for r in died:
            if by_robot.get(r):
                open_[by_robot[r][-1].row, by_robot[r][-1].col] = False
        for x in may_be_in:
            if 0 <= x[0] < rows and 0 <= x[1] < cols:
                open_[x] = False
        ends = [(es[-1].row, es[-1].col) for r, es in by_robot.items()
                if es and r not in died and open_[es[-1].row, es[-1].col]]
        lost = reach & ~covered & ~reachable_cells(open_, ends) if ends else reach & ~covered
    missed = np.argwhere(reach & ~covered & ~lost)
    if len(missed) and complete:
        fail(f"{len(missed)} reachable free cells never entered, e.g. {missed[0].tolist()}")

    _check_occupancy(by_robot, tolerance, fail, died, grace, bumps)
    n_entries = sum(len(es) for es in by_robot.values())
    n_cov = int((covered & reach).sum())
    res.metrics = {
        "reachable": int(reach.sum()),
        "covered": n_cov,
        "coverage_rate": n_cov / int(reach.sum()) if reach.any() else 1.0,
        "entries": n_entries,
        "repeated": n_entries - int(covered.sum()),
        "completion_s": max((e.t for es in by_robot.values() for e in es), default=0.0),
        "bumps": len(bumps),
        "cut_off": int(lost.sum()),
    }
    return res


def _check_occupancy(by_robot: dict[int, list[Entry]], tol: float, fail,
                     died: dict[int, float] | None = None, grace: float = 0.0,
                     bumps: list[str] | None = None) -> None:
    """Sweep the entries in time order, keeping who is in each cell.  Entries
    within ``tol`` of each other are one instant: everyone moving then leaves
    first, then arrives (following a robot out of a cell is no meeting).
    Entering a dead robot's cell up to ``grace`` after its failure was seen
    is a bump (``bumps``), not a problem (see ``check_timeline``)."""
    died = died or {}
    events = sorted((e.t, r, i) for r, es in by_robot.items() for i, e in enumerate(es))
    where: dict[int, Cell] = {}
    holder: dict[Cell, int] = {}
    k = 0
    while k < len(events):
        t0 = events[k][0]
        group: dict[int, list[Cell]] = {}
        while k < len(events) and events[k][0] <= t0 + tol:
            _, r, i = events[k]
            e = by_robot[r][i]
            group.setdefault(r, []).append((e.row, e.col))
            k += 1
        for r in group:
            if r in where and holder.get(where[r]) == r:
                del holder[where[r]]
        moves: dict[tuple[Cell, Cell], int] = {}
        for r, cells in group.items():
            prev = where.get(r)
            for c in cells:
                if c == prev:
                    continue
                o = holder.get(c)
                if o is not None and o != r:
                    msg = f"robots {o} and {r} are both in {list(c)} at t={t0:g}"
                    if bumps is not None and _bump(by_robot[o], died.get(o), c, t0, grace):
                        bumps.append(msg)
                    else:
                        fail(msg)
                if prev is not None:
                    moves[(prev, c)] = r
                prev = c
            holder.setdefault(prev, r)
            where[r] = prev
        for (a, b), r in moves.items():
            o = moves.get((b, a))
            if o is not None and o != r and r < o:
                fail(f"robots {r} and {o} swap {list(a)} and {list(b)} at t={t0:g}")


def _bump(es: list[Entry], died: float | None, cell: Cell, t: float, grace: float) -> bool:
    """Is entering ``cell`` at ``t`` a bump into robot ``es``'s, dead there?
    Only where it stopped for good (its last entry), after it got there, and
    within ``grace`` of its failure being seen, before or after."""
    if died is None or not es:
        return False
    last = es[-1]
    return ((last.row, last.col) == cell and t >= last.t
            and died - grace <= t <= died + grace)


def mission_speeds(robots: list[dict], execution: dict | None) -> dict[int, float] | None:
    """Each robot's speed on the mission plan.json's ``execution`` records
    (cells/s): its ``speed`` for all, or, for a mixed fleet (``ticks_per_s``),
    each robot's ``robots[].speed``; None without an ``execution`` (the
    timeline came from elsewhere, at a speed the plan does not say)."""
    ex = execution or {}
    if ex.get("speed"):
        return {int(r["id"]): float(ex["speed"]) for r in robots}
    if ex.get("ticks_per_s"):
        return {int(r["id"]): float(r["speed"]) for r in robots if r.get("speed")}
    return None


def check_files(timeline_csv: str | Path, plan_json: str | Path,
                failures_csv: str | Path | None = None, **kw) -> CheckResult:
    """Read the files and check; a file that cannot be read is a problem, not an exception."""
    try:
        plan = json.loads(Path(plan_json).read_text())
        m = plan["map"]
        free = np.array([[ch == "." for ch in row] for row in m["grid"]], dtype=bool)
        if free.shape != (int(m["rows"]), int(m["cols"])):
            raise ValueError(f"map grid is not {m['rows']}x{m['cols']}")
        entries = read_timeline(timeline_csv)
        failures = read_failures(failures_csv) if failures_csv is not None else []
        in_timeline = {e.robot for e in entries}
        # The robots that executed: the plan's robots with a path, and any
        # other plan robot that shows up in the timeline.
        starts = {int(r["id"]): (int(r["start"][0]), int(r["start"][1]))
                  for r in plan["robots"] if r.get("path") or int(r["id"]) in in_timeline}
        kw.setdefault("speeds", mission_speeds(plan["robots"], plan.get("execution")))
        # (a mission stopped by Ctrl-C did not cover everything, by design)
        kw.setdefault("complete", (plan.get("execution") or {}).get("interrupted_s") is None)
    except TimelineError as e:
        return CheckResult(problems=[str(e)])
    except (OSError, KeyError, IndexError, TypeError, ValueError) as e:
        what = f"missing field {e}" if isinstance(e, KeyError) else str(e)
        return CheckResult(problems=[f"{plan_json}: {type(e).__name__}: {what}"[:200]])
    return check_timeline(entries, free, starts, failures, **kw)


def _stopped_at(plan_json) -> float | None:
    """plan.json's ``execution.interrupted_s`` (None: none, or unreadable)."""
    try:
        return (json.loads(Path(plan_json).read_text()).get("execution") or {}).get(
            "interrupted_s")
    except (OSError, ValueError, AttributeError):
        return None


def main(argv: list[str] | None = None) -> int:
    """``python -m execution.check timeline.csv plan.json [failures.csv]``:
    one line per problem, exit code 1 if any (2 for bad usage)."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) not in (2, 3):
        print("usage: python -m execution.check timeline.csv plan.json [failures.csv]",
              file=sys.stderr)
        return 2
    missing = [a for a in args if not Path(a).is_file()]
    if missing:
        print(f"{missing[0]}: no such file", file=sys.stderr)
        return 2
    res = check_files(*args)
    for p in res.problems:
        print(p)
    if res.ok:
        m = res.metrics
        stopped = _stopped_at(args[1])
        print(f"ok: {m['covered']}/{m['reachable']} reachable cells entered, "
              + (f"stopped (Ctrl-C) at t={stopped:g} s" if stopped is not None
                 else f"done at t={m['completion_s']:g} s"))
    return 0 if res.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
