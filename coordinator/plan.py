"""Assembling ``plan.json`` (format ``astc-plan/1``) from the robots' reports.

Writing it is ``outputs.files.write_plan``'s job."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from protocol.messages import Report
from stc.graph import StcGraph
from stc.grid import GridMap
from stc.metrics import compute_metrics, free_pockets, reachable_cells
from stc.roots import assign_roots, retime_lead_ins

FORMAT = "astc-plan/1"


@dataclass(frozen=True)
class RunConfig:
    auctioneer: str = "round-robin"
    max_iter: int | None = None   # None: 0.375 |G_f| (section 4.4)
    seed: int | None = None       # the seed of random starts, if any
    transport: str = "in-process"
    batch: int = 64
    improve: bool = False         # run the improvement phase after the paper's auction


def default_max_iter(reachable_free_cells: int) -> int:
    return max(1, math.ceil(0.375 * reachable_free_cells))


@dataclass
class PlanResult:
    plan: dict
    pockets: list[int] = field(default_factory=list)  # unreachable free areas (cells)
    stats: dict = field(default_factory=dict)


def build_plan(gm: GridMap, g: StcGraph, starts: list[tuple[int, int]], reports: dict[int, Report],
               alive: list[bool], cfg: RunConfig, max_iter: int, *, auctions: int, messages: int,
               runtime_s: float) -> PlanResult:
    reach = reachable_cells(gm.free, [s for s, a in zip(starts, alive) if a])
    live = [alive[i] and reports.get(i) is not None for i in range(len(starts))]
    walked = retime_lead_ins(gm.free, assign_roots(g, starts),
                             [[tuple(x) for x in reports[i].path] if live[i] else []
                              for i in range(len(starts))])
    robots = []
    paths, est = [], []
    for i, s in enumerate(starts):
        rep = reports.get(i)
        if live[i]:
            tree = [[g.name(a), g.name(b)] for a, b in rep.edges]
            path = [[int(r), int(c)] for r, c in walked[i]]
            paths.append([tuple(x) for x in path])
            est.append(float(rep.cost))
            robots.append({"id": i, "start": [int(s[0]), int(s[1])], "alive": True, "tree": tree,
                           "estimated_cost": float(rep.cost), "path": path})
        else:
            robots.append({"id": i, "start": [int(s[0]), int(s[1])], "alive": False, "tree": [],
                           "estimated_cost": 0.0, "path": []})
    n_alive = sum(1 for r in robots if r["alive"])
    m = compute_metrics(paths, est, int(reach.sum()), n_alive)
    metrics = {
        "makespan": int(m["makespan"]),
        "lower_bound": round(m["lower_bound"], 6),
        "coverage_rate": round(m["coverage_rate"], 6),
        "repeated_coverage": round(m["repeated_coverage"], 6),
        "bias_ratio": round(m["bias_ratio"], 6),
        "auctions": int(auctions),
        "messages": int(messages),
        "runtime_s": round(runtime_s, 4),
    }
    plan = {
        "format": FORMAT,
        "map": {"name": gm.name, "rows": gm.rows, "cols": gm.cols, "grid": gm.grid_strings(),
                "resolution_m": gm.resolution_m,
                "origin_m": list(gm.origin_m) if gm.origin_m is not None else None},
        "robots": robots,
        "metrics": metrics,
        "config": {"auctioneer": cfg.auctioneer, "max_iter": int(max_iter), "seed": cfg.seed,
                   "transport": cfg.transport,
                   "algorithm": "a-stc+improve" if cfg.improve else "a-stc"},
    }
    return PlanResult(plan, free_pockets(gm.free, reach))

