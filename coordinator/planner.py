"""Planning in one process: the agents over the in-memory runtime."""
from __future__ import annotations

import time

from protocol.bus import InMemoryBus
from stc.graph import build_graph
from stc.grid import GridMap
from stc.metrics import reachable_cells
from stc.roots import Root, assign_roots

from .inprocess import make_agents, run_in_memory
from .models import ModelChoice, auctions_in_rounds, is_travel
from .plan import PlanResult, RunConfig, build_plan, default_max_iter


def _run(gm: GridMap, g, starts, cfg: RunConfig, max_iter: int, roots: list[Root],
         travel: tuple[int, ...] | None, t0: float, model: str) -> PlanResult:
    """One planning of ``model`` (coordinator.models' names)."""
    concurrent = auctions_in_rounds(cfg, model, len(starts))
    agents = make_agents(g, roots, auctioneer=cfg.auctioneer, max_iter=max_iter, batch=cfg.batch,
                         improve=cfg.improve, concurrent=concurrent,
                         travel=travel or (), speeds=cfg.speeds)
    bus = InMemoryBus()
    reports = run_in_memory(agents, bus)
    runtime = time.perf_counter() - t0
    auctions = max(a.applied for a in agents)  # awards: auctions and transfers
    res = build_plan(gm, g, starts, reports, [True] * len(starts), cfg, max_iter,
                     auctions=auctions, messages=0, runtime_s=runtime,
                     critical_path=bus.critical_path, roots=roots if travel is not None else None,
                     concurrent=concurrent)
    res.stats = {"deliveries": bus.delivered, "sent": bus.sent,
                 "passes": sum(a.stats["passes"] for a in agents)}
    return res


def plan_in_process(gm: GridMap, starts: list[tuple[int, int]], cfg: RunConfig) -> PlanResult:
    """The paper's model (areas hold their starts), and with the improvement
    phase the travel model too when it may pay (``coordinator.models``)."""
    t0 = time.perf_counter()
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)
    max_iter = cfg.max_iter if cfg.max_iter is not None else default_max_iter(
        int(reachable_cells(gm.free, starts).sum()))
    choice = ModelChoice(g, gm.free, starts, cfg)
    model = choice.first()
    while model is not None:
        if is_travel(model):
            e = choice.entries
            res = _run(gm, g, starts, cfg, max_iter, list(e.roots), e.travel, t0, model)
        else:
            res = _run(gm, g, starts, cfg, max_iter, roots, None, t0, model)
        model = choice.after(model, res)
    best = choice.best()
    best.plan["metrics"]["runtime_s"] = round(time.perf_counter() - t0, 4)
    return best
