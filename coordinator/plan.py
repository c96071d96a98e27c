"""Assembling ``plan.json`` (format ``astc-plan/1``) from the robots' reports.

Writing it is ``outputs.files.write_plan``'s job."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from protocol.messages import Report
from stc.errors import InputError
from stc.graph import StcGraph
from stc.grid import GridMap
from stc.metrics import compute_metrics, free_pockets, reachable_cells
from stc.roots import Root, assign_roots, retime_lead_ins
from stc.speeds import mission_time, paces, retime, uniform
from stc.timing import time_paths, time_round_trips, walk_home

FORMAT = "astc-plan/1"


@dataclass(frozen=True)
class RunConfig:
    auctioneer: str = "round-robin"
    max_iter: int | None = None   # None: 0.375 |G_f| (section 4.4)
    seed: int | None = None       # the seed of random starts, if any
    transport: str = "in-process"
    batch: int = 64
    improve: bool = False         # run the improvement phase after the paper's auction
    # auctions in rounds (agents.rounds), not one at a time; None (the
    # default): in rounds with the improvement phase (in the travel model
    # from TRAVEL_ROUNDS_MIN robots), else one at a time, as the paper (in_rounds)
    concurrent: bool | None = None
    # issue 15: may robots travel to their areas?  "auto" (the default, with the
    # improvement phase): the better plan of both models when travel may pay;
    # "never": areas hold their starts; "always": the travel model alone
    travel: str = "auto"
    # issue 16: each robot's speed in cells/s (None: all 1); the robots'
    # costs, bids and comparisons are then times (stc.speeds)
    speeds: tuple[float, ...] | None = None
    # issue 15's --return: every path ends at its robot's start (a timed walk
    # home after its tour), and the makespan counts it
    return_home: bool = False


TRAVEL_MODES = ("auto", "never", "always")


# The smallest fleet whose travel model auctions in rounds (in_rounds).
TRAVEL_ROUNDS_MIN = 18


def in_rounds(cfg: RunConfig, model: str | None = None, robots: int = 0) -> bool:
    """Are the auctions of ``model`` ("start" or "travel") held in rounds
    (agents.rounds) for a fleet of ``robots``?  By default (``concurrent``
    None) in rounds with the improvement phase; the travel model's auction
    of a small fleet keeps one at a time, where rounds plan worse on average
    (issue 17's rule: the concurrent mode is the default where its plans are
    as good), and the default plans it in rounds as well, keeping the better
    plan (coordinator.models.TRAVEL_ROUNDS: better on some starts).
    Measured with the travel model alone (``--travel always``), one at a time
    against rounds: the docked warehouse (10 robots) 196 against 214, docked
    office (4) 382 against 384, outdoor (4) 228 against 236; from 18 robots
    up equal on all 33 instances tried (every real map docked, NewYork1 with
    its starts, the 20 mazes of the bench), with 1/4 to 1/16 of the critical
    path (NewYork1: 1,187 hops against 19,191); 6-8 robots (Table 2's start
    seeds, 20 each): the sums of the makespans -0.8 % to +0.6 % per row.
    The threshold is the smallest fleet measured equal (none between 11 and
    17 was tried).  A round of a small fleet holds few auctions, so it saves
    little there anyway."""
    if cfg.concurrent is not None:
        return cfg.concurrent
    return cfg.improve and (model != "travel" or robots >= TRAVEL_ROUNDS_MIN)


def checked_faults() -> str | None:
    """``ASTC_FAULTS`` (fault injection in the agents' buses and the
    simulation, protocol.bus.FaultyBus), refused if bad (InputError, one line
    naming the item) before anything runs; None if unset."""
    import os

    from protocol.bus import FaultyBus

    faults = os.environ.get("ASTC_FAULTS")
    if faults:
        try:
            FaultyBus.parse(faults)
        except ValueError as e:
            raise InputError(str(e)) from None
    return faults or None


def default_max_iter(reachable_free_cells: int) -> int:
    return max(1, math.ceil(0.375 * reachable_free_cells))


@dataclass
class PlanResult:
    plan: dict
    pockets: list[int] = field(default_factory=list)  # unreachable free areas (cells)
    stats: dict = field(default_factory=dict)


def build_plan(gm: GridMap, g: StcGraph, starts: list[tuple[int, int]], reports: dict[int, Report],
               alive: list[bool], cfg: RunConfig, max_iter: int, *, auctions: int, messages: int,
               runtime_s: float, critical_path: int | None = None,
               roots: list[Root] | None = None, concurrent: bool | None = None) -> PlanResult:
    """``roots``: the travel model's entries (stc.entries); None: the roots
    of the paper's model (areas hold their starts).  ``concurrent``: were the
    auctions in rounds (None: as ``in_rounds`` says for the model)?"""
    reach = reachable_cells(gm.free, [s for s, a in zip(starts, alive) if a])
    live = [alive[i] and reports.get(i) is not None for i in range(len(starts))]
    reported = [[tuple(x) for x in reports[i].path] if live[i] else []
                for i in range(len(starts))]
    travel_steps = None
    home_steps = None   # --return: the steps of each robot's walk home
    if roots is None:
        walked = retime_lead_ins(gm.free, assign_roots(g, starts), reported)
        if cfg.return_home:
            walked, home_steps = walk_home(gm.free, list(starts), walked)
    else:
        # travel: every live robot's tour (after its lead-in), timed afresh
        ids = [i for i in range(len(starts)) if live[i]]
        tours = [reported[i][len(roots[i].lead_in):] for i in ids]
        if cfg.return_home:
            timed, pre, post = time_round_trips(gm.free, [starts[i] for i in ids], tours)
        else:
            (timed, pre), post = time_paths(gm.free, [starts[i] for i in ids], tours), None
        walked = [[] for _ in starts]
        travel_steps = [0] * len(starts)
        home_steps = [0] * len(starts) if post is not None else None
        for j, (i, p, k) in enumerate(zip(ids, timed, pre)):
            walked[i] = p
            travel_steps[i] = k
            if post is not None:
                home_steps[i] = post[j]
    speeds = tuple(cfg.speeds) if cfg.speeds else (1.0,) * len(starts)
    pace = paces(speeds)
    if not uniform(speeds):
        # paths timed in steps may meet once each robot keeps its own pace
        # (--return is refused with mixed speeds: RunConfig users check it)
        walked, travel_steps = retime(walked, pace, travel_steps)
    robots = []
    paths, est = [], []
    for i, s in enumerate(starts):
        rep = reports.get(i)
        if live[i]:
            tree = [[g.name(a), g.name(b)] for a, b in rep.edges]
            path = [[int(r), int(c)] for r, c in walked[i]]
            paths.append([tuple(x) for x in path])
            cost = rep.cost / pace[i]   # (the robots' costs are in ticks: back to cells)
            est.append(cost)
            rob = {"id": i, "start": [int(s[0]), int(s[1])], "alive": True, "tree": tree,
                   "estimated_cost": cost, "path": path}
            if roots is not None:
                # issue 15: the steps (walks and waits) before the tour, the
                # vertex the tour starts in, and the tree's root
                k = int(travel_steps[i])
                rob["travel"] = k
                # (``entry`` is the tree's root, as plan-format.md foresaw it;
                # the tour may start in another vertex of the area, nearer)
                rob["entry"] = g.name(roots[i].vertex)
                rob["tour_start"] = g.name(int(g.vertex_of_cell[tuple(walked[i][k])]))
            if home_steps is not None:
                # --return: the steps (walks and waits) after the tour, back to the start
                rob["home"] = int(home_steps[i])
            robots.append(rob)
        else:
            robots.append({"id": i, "start": [int(s[0]), int(s[1])], "alive": False, "tree": [],
                           "estimated_cost": 0.0, "path": []})
        robots[-1]["speed"] = speeds[i]   # cells per second
    n_alive = sum(1 for r in robots if r["alive"])
    m = compute_metrics(paths, est, int(reach.sum()), n_alive)
    metrics = {
        "makespan": int(m["makespan"]),
        "lower_bound": round(m["lower_bound"], 6),
        "coverage_rate": round(m["coverage_rate"], 6),
        "repeated_coverage": round(m["repeated_coverage"], 6),
        "bias_ratio": round(m["bias_ratio"], 6),
        # issue 16: the longest path's time, len(path) / speed (makespan stays in cells)
        "mission_time_s": round(mission_time([walked[i] for i in range(len(starts)) if live[i]],
                                             [speeds[i] for i in range(len(starts)) if live[i]]),
                                6),
        "auctions": int(auctions),
        "messages": int(messages),
        "runtime_s": round(runtime_s, 4),
    }
    if critical_path is not None:
        # the longest chain of messages each sent after the one before arrived
        metrics["critical_path_hops"] = int(critical_path)
    plan = {
        "format": FORMAT,
        "map": {"name": gm.name, "rows": gm.rows, "cols": gm.cols, "grid": gm.grid_strings(),
                "resolution_m": gm.resolution_m,
                "origin_m": list(gm.origin_m) if gm.origin_m is not None else None},
        "robots": robots,
        "metrics": metrics,
        "config": {"auctioneer": cfg.auctioneer, "max_iter": int(max_iter), "seed": cfg.seed,
                   "transport": cfg.transport,
                   "algorithm": "a-stc+improve" if cfg.improve else "a-stc",
                   "auctions": ("concurrent" if (concurrent if concurrent is not None else
                                                 in_rounds(cfg, "start" if roots is None
                                                           else "travel", len(starts)))
                                else "sequential"),
                   "model": "travel" if roots is not None else "start"},
    }
    if cfg.improve:
        plan["config"]["travel"] = cfg.travel   # what was asked; "model" says what was chosen
    if cfg.return_home:
        plan["config"]["return"] = True   # every live path ends at its start
    return PlanResult(plan, free_pockets(gm.free, reach))

