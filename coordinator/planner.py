"""Planning in one process: the agents over the in-memory runtime."""
from __future__ import annotations

import time

from stc.entries import choose_entries
from stc.graph import build_graph
from stc.grid import GridMap
from stc.metrics import reachable_cells
from stc.roots import Root, assign_roots

from protocol.bus import InMemoryBus

from .inprocess import make_agents, run_in_memory
from .plan import TRAVEL_MODES, PlanResult, RunConfig, build_plan, default_max_iter


def _run(gm: GridMap, g, starts, cfg: RunConfig, max_iter: int, roots: list[Root],
         travel: tuple[int, ...] | None, t0: float) -> PlanResult:
    agents = make_agents(g, roots, auctioneer=cfg.auctioneer, max_iter=max_iter, batch=cfg.batch,
                         improve=cfg.improve, travel=travel or ())
    bus = InMemoryBus()
    reports = run_in_memory(agents, bus)
    runtime = time.perf_counter() - t0
    auctions = max(a.applied for a in agents)  # awards: auctions and transfers
    res = build_plan(gm, g, starts, reports, [True] * len(starts), cfg, max_iter,
                     auctions=auctions, messages=0, runtime_s=runtime,
                     roots=roots if travel is not None else None)
    res.stats = {"deliveries": bus.delivered, "sent": bus.sent,
                 "passes": sum(a.stats["passes"] for a in agents)}
    return res


def _key(res: PlanResult) -> tuple[int, int]:
    """Plans compare by makespan, then total length."""
    return (res.plan["metrics"]["makespan"], sum(len(r["path"]) for r in res.plan["robots"]))


def plan_in_process(gm: GridMap, starts: list[tuple[int, int]], cfg: RunConfig) -> PlanResult:
    """The paper's model (areas hold their starts); with the improvement
    phase, also the travel model (``stc.entries``, issue 15) when its parts
    promise a shorter makespan than the first plan has, and the better plan
    (makespan, then total length) is kept: ``config.model`` says which."""
    if cfg.travel not in TRAVEL_MODES:
        raise ValueError(f"unknown travel mode {cfg.travel!r}")
    t0 = time.perf_counter()
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)
    max_iter = cfg.max_iter if cfg.max_iter is not None else default_max_iter(
        int(reachable_cells(gm.free, starts).sum()))
    travel = cfg.improve and cfg.travel != "never"
    if not travel or cfg.travel == "auto":
        res = _run(gm, g, starts, cfg, max_iter, roots, None, t0)
        if not travel:
            return res
    else:
        res = None
    entries = choose_entries(g, gm.free, starts)
    if not entries.travels or (res is not None and _key(res)[0] <= entries.estimate):
        if res is None:
            res = _run(gm, g, starts, cfg, max_iter, roots, None, t0)
        res.stats["travel_estimate"] = entries.estimate
        return res
    other = _run(gm, g, starts, cfg, max_iter, list(entries.roots), entries.travel, t0)
    other.stats["travel_estimate"] = entries.estimate
    if res is not None:
        other.stats["start_model_makespan"] = res.plan["metrics"]["makespan"]
    if res is None or _key(other) < _key(res):
        other.plan["metrics"]["runtime_s"] = round(time.perf_counter() - t0, 4)
        return other
    res.stats["travel_model_makespan"] = other.plan["metrics"]["makespan"]
    res.plan["metrics"]["runtime_s"] = round(time.perf_counter() - t0, 4)
    return res
