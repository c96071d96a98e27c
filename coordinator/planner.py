"""Planning in one process: the agents over the in-memory runtime."""
from __future__ import annotations

import time

from protocol.bus import InMemoryBus
from stc.entries import choose_entries, walking_bound
from stc.graph import build_graph
from stc.grid import GridMap
from stc.metrics import reachable_cells
from stc.roots import Root, assign_roots

from .inprocess import make_agents, run_in_memory
from .plan import TRAVEL_MODES, PlanResult, RunConfig, build_plan, default_max_iter


def _run(gm: GridMap, g, starts, cfg: RunConfig, max_iter: int, roots: list[Root],
         travel: tuple[int, ...] | None, t0: float) -> PlanResult:
    agents = make_agents(g, roots, auctioneer=cfg.auctioneer, max_iter=max_iter, batch=cfg.batch,
                         improve=cfg.improve, concurrent=cfg.concurrent, travel=travel or ())
    bus = InMemoryBus()
    reports = run_in_memory(agents, bus)
    runtime = time.perf_counter() - t0
    auctions = max(a.applied for a in agents)  # awards: auctions and transfers
    res = build_plan(gm, g, starts, reports, [True] * len(starts), cfg, max_iter,
                     auctions=auctions, messages=0, runtime_s=runtime,
                     critical_path=bus.critical_path, roots=roots if travel is not None else None)
    res.stats = {"deliveries": bus.delivered, "sent": bus.sent,
                 "passes": sum(a.stats["passes"] for a in agents)}
    return res


def _key(res: PlanResult) -> tuple[int, int]:
    """Plans compare by makespan, then total length."""
    return (res.plan["metrics"]["makespan"], sum(len(r["path"]) for r in res.plan["robots"]))


def plan_in_process(gm: GridMap, starts: list[tuple[int, int]], cfg: RunConfig) -> PlanResult:
    """The paper's model (areas hold their starts); with the improvement
    phase (default ``travel="auto"``) also the travel model (``stc.entries``,
    issue 15) when it may pay, keeping the better plan (makespan, then total
    length); ``config.model`` says which.

    When does travel pay?  ``choose_entries`` estimates the travel model's
    makespan (its parts' largest walk plus Fig. 3 cost; pessimistic, 1.3-1.5
    LB on scattered starts).  The start model's makespan is at least 2E (the
    robot covering the cell farthest from every start walks a closed tour
    from its start through it).  So: no travel in the entries, the start
    model alone; 2E at least the estimate (a docked fleet), the travel model
    first, and the start model only if 2E is below its makespan; else the
    start model first, and the travel model only if that makespan is above
    a perfect balance of the parts and walks (``Entries.balanced``, its
    Fig. 3 costs scaled by the start plan's real path length per cost)."""
    if cfg.travel not in TRAVEL_MODES:
        raise ValueError(f"unknown travel mode {cfg.travel!r}")
    t0 = time.perf_counter()
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)
    max_iter = cfg.max_iter if cfg.max_iter is not None else default_max_iter(
        int(reachable_cells(gm.free, starts).sum()))

    def start_model() -> PlanResult:
        return _run(gm, g, starts, cfg, max_iter, roots, None, t0)

    if not cfg.improve or cfg.travel == "never":
        return start_model()
    entries = choose_entries(g, gm.free, starts)
    if not entries.travels:
        res = start_model()
        res.stats["travel_estimate"] = entries.estimate
        return res
    twice_e = 2 * walking_bound(gm.free, starts)
    first = None
    if cfg.travel == "auto" and twice_e < entries.estimate:
        first = start_model()
        robots = first.plan["robots"]
        scale = (sum(len(r["path"]) for r in robots)
                 / max(1.0, sum(r["estimated_cost"] for r in robots)))
        if first.plan["metrics"]["makespan"] <= entries.balanced(scale):
            first.stats["travel_estimate"] = entries.balanced(scale)
            return first
    other = _run(gm, g, starts, cfg, max_iter, list(entries.roots), entries.travel, t0)
    other.stats["travel_estimate"] = entries.estimate
    if first is None and cfg.travel == "auto" and twice_e < other.plan["metrics"]["makespan"]:
        first = start_model()
    best = other
    if first is not None:
        other.stats["start_model_makespan"] = first.plan["metrics"]["makespan"]
        if _key(first) <= _key(other):
            first.stats.update(travel_estimate=entries.estimate,
                               travel_model_makespan=other.plan["metrics"]["makespan"])
            best = first
    best.plan["metrics"]["runtime_s"] = round(time.perf_counter() - t0, 4)
    return best
