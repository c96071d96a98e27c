"""All agents in one process over the in-memory bus (``--in-process``).

The agents are the very same state machines that run one per process over
Zenoh; here they share one ownership view, which is only an optimisation:
the view is a pure function of the award log, and an agent reads it only
when it holds the turn, when the log is complete.
"""
from __future__ import annotations

from agents.agent import Agent, AgentConfig
from agents.view import OwnershipView, root_costs
from protocol.bus import InMemoryBus, connect_agent
from protocol.messages import ALL, COORD, Begin, Report
from stc.graph import StcGraph
from stc.roots import Root
from stc.speeds import paces
from stc.tree import GraphTables


def make_agents(g: StcGraph, roots: list[Root], *, auctioneer: str, max_iter: int,
                batch: int = 64, shared_view: bool = True, improve: bool = False,
                concurrent: bool = False, travel: tuple[int, ...] = (),
                speeds: tuple[float, ...] | None = None, hints: bool = False) -> list[Agent]:
    t = GraphTables(g)
    rv = [r.vertex for r in roots]
    speeds = tuple(speeds or ())
    pace = paces(speeds, len(roots))
    view = (OwnershipView(t, rv, root_costs(t, rv, travel, pace), pace)
            if shared_view else None)
    out = []
    for i in range(len(roots)):
        if rv[i] < 0:
            continue   # not in this problem (a re-planning some robots take part in)
        cfg = AgentConfig(robot=i, roots=tuple(roots), auctioneer=auctioneer,
                          max_iter=max_iter, batch=batch, improve=improve,
                          concurrent=concurrent, travel=tuple(travel), speeds=speeds,
                          hints=hints)
        out.append(Agent(g, t, cfg, view=view))
    return out


def run_in_memory(agents: list[Agent], bus: InMemoryBus | None = None,
                  max_deliveries: int | None = None) -> dict[int, Report]:
    """Run the auction to the end; returns each robot's report."""
    bus = bus or InMemoryBus()
    reports: dict[int, Report] = {}

    def coordinator(sender: int, msg: object, epoch: int = 0) -> None:
        if isinstance(msg, Report):
            reports[msg.robot] = msg

    bus.attach(COORD, coordinator)
    for a in agents:
        connect_agent(bus, a)
    bus.send(COORD, ALL, Begin(tuple(sorted(a.me for a in agents))))
    bus.run(max_deliveries)
    missing = sorted(a.me for a in agents if a.me not in reports and not a.dropped)
    if missing:   # (nothing is lost in one process: a protocol bug)
        raise RuntimeError(f"the in-process run ended without the reports of robots {missing}")
    return reports

