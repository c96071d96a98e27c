"""Planning in one process: the agents over the in-memory runtime."""
from __future__ import annotations

import time

from stc.graph import build_graph
from stc.grid import GridMap
from stc.metrics import reachable_cells
from stc.roots import assign_roots

from protocol.bus import InMemoryBus

from .inprocess import make_agents, run_in_memory
from .plan import PlanResult, RunConfig, build_plan, default_max_iter


def plan_in_process(gm: GridMap, starts: list[tuple[int, int]], cfg: RunConfig) -> PlanResult:
    t0 = time.perf_counter()
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)
    max_iter = cfg.max_iter if cfg.max_iter is not None else default_max_iter(
        int(reachable_cells(gm.free, starts).sum()))
    agents = make_agents(g, roots, auctioneer=cfg.auctioneer, max_iter=max_iter, batch=cfg.batch,
                         improve=cfg.improve, concurrent=cfg.concurrent)
    bus = InMemoryBus()
    reports = run_in_memory(agents, bus)
    runtime = time.perf_counter() - t0
    auctions = max(a.applied for a in agents)  # awards: auctions and transfers
    res = build_plan(gm, g, starts, reports, [True] * len(starts), cfg, max_iter,
                     auctions=auctions, messages=0, runtime_s=runtime,
                     critical_path=bus.critical_path)
    res.stats = {"deliveries": bus.delivered, "sent": bus.sent,
                 "passes": sum(a.stats["passes"] for a in agents)}
    return res
