"""An independent check of a plan (``astc-swarm check plan.json``).

It trusts nothing but the map's grid and the robots' starts and paths: it
re-derives every metric from the paths and fails a plan that misses a free
cell reachable from a live robot, jumps, leaves the map, enters an obstacle,
or puts two robots in one cell at one time step (a robot that has finished
stays parked in its last cell; a robot may wait, repeating a cell).  With
travel (issue 15), a robot's path after its ``travel`` steps stays in its
own cells (up to its last ``home`` steps, the way back, when it has them).
When the plan says ``config.return: true`` (``--return``), every live
path must end at its robot's start.  It also checks the trees against the
STC graph: real edges, each tree connected and acyclic, trees disjoint.
With speeds (issue 16: ``robots[].speed``, cells per second) each must be
a positive number, ``metrics.mission_time_s`` must be the longest path's
time, and when the speeds differ, collisions are checked in time: robot i
holds step k of its path from k / speed_i to (k + 1) / speed_i (in the
integer ticks of ``stc.speeds``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .graph import build_graph
from .metrics import compute_metrics, reachable_cells
from .speeds import mission_time, paces, timed_conflicts, uniform

TOLERANCE = 1e-6


@dataclass
class CheckResult:
    problems: list[str] = field(default_factory=list)
    metrics: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.problems


def _grid(plan: dict) -> np.ndarray:
    m = plan["map"]
    rows, cols = int(m["rows"]), int(m["cols"])
    grid = m["grid"]
    if len(grid) != rows or any(len(row) != cols for row in grid):
        raise ValueError(f"map grid is not {rows}x{cols}")
    return np.array([[ch == "." for ch in row] for row in grid], dtype=bool).reshape(rows, cols)


def check_plan(plan: dict, max_problems: int = 20) -> CheckResult:
    """Check a plan; a malformed plan is a failed check, never an exception."""
    try:
        return _check(plan, max_problems)
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as e:
        res = CheckResult()
        what = f"missing field {e}" if isinstance(e, KeyError) else str(e)
        res.problems.append(f"malformed plan: {type(e).__name__}: {what}"[:200])
        return res


def _check(plan: dict, max_problems: int) -> CheckResult:
    res = CheckResult()
    bad = res.problems

    def fail(msg: str) -> None:
        if len(bad) < max_problems:
            bad.append(msg)

    if plan.get("format") != "astc-plan/1":
        fail(f"format is {plan.get('format')!r}, expected 'astc-plan/1'")
        return res
    try:
        free = _grid(plan)
    except (KeyError, ValueError, TypeError) as e:
        fail(f"bad map: {e}")
        return res
    rows, cols = free.shape
    robots = plan.get("robots", [])
    alive = [r for r in robots if r.get("alive", True)]
    paths: list[list[tuple[int, int]]] = []
    walkers: list[dict] = []    # the robot of each path
    for rob in robots:
        rid = rob.get("id")
        path = [tuple(int(v) for v in x) for x in rob.get("path", [])]
        start = tuple(int(v) for v in rob.get("start", (-1, -1)))
        if not rob.get("alive", True):
            if path:
                fail(f"robot {rid} is dead but has a path")
            continue
        if not path:
            fail(f"robot {rid} is alive but has no path")
            continue
        if path[0] != start:
            fail(f"robot {rid}: path starts at {list(path[0])}, not at its start {list(start)}")
        for t, (r, c) in enumerate(path):
            if not (0 <= r < rows and 0 <= c < cols):
                fail(f"robot {rid}: step {t} at {[r, c]} is off the map")
            elif not free[r, c]:
                fail(f"robot {rid}: step {t} at {[r, c]} is on an obstacle")
        for t in range(1, len(path)):
            a, b = path[t - 1], path[t]
            # a step to a 4-neighbour, or a wait (the same cell again, issue 15)
            if abs(a[0] - b[0]) + abs(a[1] - b[1]) > 1:
                fail(f"robot {rid}: jump from {list(a)} to {list(b)} at step {t}")
        paths.append(path)
        walkers.append(rob)

    speeds = _speeds(walkers, fail)
    if speeds is None or uniform(speeds):
        _check_collisions([r["id"] for r in alive], paths, fail)
    else:
        for msg in timed_conflicts([r["id"] for r in walkers], paths, paces(speeds)):
            fail(msg)
    if plan.get("config", {}).get("return") is True:
        _check_return(robots, fail)

    starts = [tuple(int(v) for v in r["start"]) for r in alive]
    starts = [s for s in starts if 0 <= s[0] < rows and 0 <= s[1] < cols]
    reach = reachable_cells(free, starts)
    covered = np.zeros_like(free)
    for p in paths:
        for r, c in p:
            if 0 <= r < rows and 0 <= c < cols:
                covered[r, c] = True
    missed = np.argwhere(reach & ~covered)
    if len(missed):
        fail(f"{len(missed)} reachable free cells not covered, e.g. {missed[0].tolist()}")

    _check_trees(free, robots, fail)
    _check_travel(free, robots, fail)

    est = [float(r.get("estimated_cost", 0)) for r in alive]
    res.metrics = compute_metrics(paths, est, int(reach.sum()), len(alive))
    if speeds is not None:
        res.metrics["mission_time_s"] = mission_time(paths, speeds)
    claimed = plan.get("metrics", {})
    for key, val in res.metrics.items():
        if key in claimed and abs(float(claimed[key]) - val) > TOLERANCE * max(1.0, abs(val)) + 1e-6:
            fail(f"metric {key} is {claimed[key]} in the plan but {val:.6g} from the paths")
    return res


def _speeds(robots: list[dict], fail) -> list[float] | None:
    """The robots' speeds (1 where not given); None if none is given or one
    is not a positive number (named)."""
    if not any("speed" in r for r in robots):
        return None
    out = []
    for r in robots:
        v = r.get("speed", 1)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < float("inf"):
            fail(f"robot {r.get('id')}: speed {v!r} is not a positive number of cells per second")
            return None
        out.append(float(v))
    return out


def _check_collisions(ids, paths, fail) -> None:
    seen: dict[tuple[int, int, int], int] = {}
    for rid, p in zip(ids, paths):
        for t, x in enumerate(p):
            key = (t, x[0], x[1])
            other = seen.get(key)
            if other is not None:
                fail(f"robots {other} and {rid} are both in {list(x)} at step {t}")
            else:
                seen[key] = rid
    # A finished robot stays parked in its last cell.
    visits: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for rid, p in zip(ids, paths):
        for t, x in enumerate(p):
            visits.setdefault(x, []).append((t, rid))
    for rid, p in zip(ids, paths):
        if not p:
            continue
        end = len(p) - 1
        for t, other in visits.get(p[-1], []):
            if other != rid and t > end:
                fail(f"robot {other} enters {list(p[-1])} at step {t}, where robot {rid} "
                     f"is parked since step {end}")
    # Two robots swapping cells in one step would pass through each other.
    moves = {}
    for rid, p in zip(ids, paths):
        for t in range(1, len(p)):
            moves[(t, p[t - 1], p[t])] = rid
    for (t, a, b), rid in moves.items():
        other = moves.get((t, b, a))
        if other is not None and other != rid and rid < other:
            fail(f"robots {rid} and {other} swap {list(a)} and {list(b)} at step {t}")


def _check_return(robots: list[dict], fail) -> None:
    """``config.return``: every live robot ends at its start (and parks there);
    its ``home`` steps, if given, are steps of its path."""
    for rob in robots:
        path = rob.get("path", [])
        if not rob.get("alive", True) or not path:
            continue
        start = [int(v) for v in rob["start"]]
        if [int(v) for v in path[-1]] != start:
            fail(f"robot {rob['id']}: the plan returns, but its path ends at "
                 f"{[int(v) for v in path[-1]]}, not at its start {start}")
        if "home" in rob and not 0 <= int(rob["home"]) < len(path):
            fail(f"robot {rob['id']}: home {rob['home']} is not a step of its path")


def _check_travel(free: np.ndarray, robots: list[dict], fail) -> None:
    """Issue 15: a robot with ``travel`` walks (and waits) that many steps,
    through any free cells, then covers its own cells only: from
    ``path[travel]`` on, the path stays in its tree's vertices, the first of
    them in its ``entry`` vertex.  (``root``: its tree's root.)"""
    if not any("travel" in r for r in robots):
        return
    g = build_graph(free)
    for rob in robots:
        if not rob.get("alive", True) or "travel" not in rob:
            continue
        rid, k = rob["id"], int(rob["travel"])
        path = [tuple(int(v) for v in x) for x in rob.get("path", [])]
        if not 0 <= k < len(path):
            fail(f"robot {rid}: travel {k} is not a step of its path")
            continue
        verts = {g.vertex_by_name(x) for e in rob.get("tree", []) for x in e}
        for key in ("entry", "tour_start"):
            if key in rob:
                verts.add(g.vertex_by_name(rob[key]))
        own = {x for v in verts for x in g.unit_cells(v)}
        # (--return: the last ``home`` steps walk back through any free cells)
        end = len(path) - int(rob.get("home", 0))
        if not k < end <= len(path):
            fail(f"robot {rid}: travel {k} and home {rob.get('home')} leave no tour")
            continue
        out = [x for x in path[k:end] if x not in own]
        if out:
            fail(f"robot {rid}: after its travel it leaves its own cells, e.g. at {list(out[0])}")
        elif "tour_start" in rob and \
                g.vertex_of_cell[path[k]] != g.vertex_by_name(rob["tour_start"]):
            fail(f"robot {rid}: its tour starts at {list(path[k])}, not in its tour_start vertex")
        tree_verts = {g.vertex_by_name(x) for e in rob.get("tree", []) for x in e}
        if "entry" in rob and tree_verts and g.vertex_by_name(rob["entry"]) not in tree_verts:
            fail(f"robot {rid}: its entry {rob['entry']} (its tree's root) is not in its tree")


def _check_trees(free: np.ndarray, robots: list[dict], fail) -> None:
    g = build_graph(free)
    owner: dict[int, int] = {}
    for rob in robots:
        if not rob.get("alive", True):
            if rob.get("tree"):
                fail(f"robot {rob['id']} is dead but owns a tree")
            continue
        rid = rob["id"]
        try:
            edges = [(g.vertex_by_name(a), g.vertex_by_name(b)) for a, b in rob.get("tree", [])]
        except (KeyError, IndexError, TypeError, ValueError) as e:
            fail(f"robot {rid}: bad tree vertex ({e})")
            continue
        verts: set[int] = set()
        adj: dict[int, list[int]] = {}
        for a, b in edges:
            if b not in (int(u) for u in g.nbr[a]):
                fail(f"robot {rid}: tree edge {g.name(a)}-{g.name(b)} is not an STC edge")
            verts.update((a, b))
            adj.setdefault(a, []).append(b)
            adj.setdefault(b, []).append(a)
        if not edges:
            continue
        if len(edges) != len(verts) - 1:
            fail(f"robot {rid}: tree has {len(edges)} edges on {len(verts)} vertices (not a tree)")
        first = next(iter(verts))
        seen, stack = {first}, [first]
        while stack:
            x = stack.pop()
            for y in adj[x]:
                if y not in seen:
                    seen.add(y)
                    stack.append(y)
        if seen != verts:
            fail(f"robot {rid}: tree is not connected")
        for v in verts:
            if v in owner:
                fail(f"robots {owner[v]} and {rid} both hold vertex {g.name(v)}")
            owner[v] = rid
