"""The in-memory runtime: every agent in one process, messages in one FIFO.

Delivery order is fixed (first sent, first delivered), so a run is fully
deterministic.  The agents are the very same state machines that run one per
process over Zenoh; here they share one ownership view, which is only an
optimisation (the view is a pure function of the award log, and an agent
reads it only when it holds the turn, when the log is complete).
"""
from __future__ import annotations

from collections import deque

from agents.agent import Agent, AgentConfig
from agents.view import OwnershipView
from protocol.codec import Limits, decode, encode
from protocol.messages import ALL, COORD, Begin, Report
from stc.graph import StcGraph
from stc.roots import Root
from stc.tree import GraphTables


class InMemoryNetwork:
    """Delivers in FIFO order; with ``shuffle`` (a ``random.Random``) it picks
    any pending message instead, and with ``wire`` (codec limits) every
    message is encoded and decoded on the way, as on the bus."""

    def __init__(self, agents: list[Agent], *, shuffle=None, wire: Limits | None = None):
        self.agents = {a.me: a for a in agents}
        self.queue: deque = deque()
        self.reports: dict[int, Report] = {}
        self.delivered = 0
        self.shuffle = shuffle
        self.wire = wire

    def post(self, src: int, out) -> None:
        for dest, msg in out:
            if self.wire is not None:
                _, _, msg = decode(encode(msg, src), self.wire)
            self.queue.append((src, dest, msg))

    def _next(self):
        q = self.queue
        if self.shuffle is None or len(q) == 1:
            return q.popleft()
        i = self.shuffle.randrange(len(q))
        q.rotate(-i)
        item = q.popleft()
        q.rotate(i)
        return item

    def run(self, max_deliveries: int | None = None) -> dict[int, Report]:
        members = tuple(sorted(self.agents))
        for r in members:
            self.post(r, self.agents[r].handle(Begin(members)))
        q = self.queue
        agents = self.agents
        while q:
            src, dest, msg = self._next()
            if dest == COORD:
                self.reports[msg.robot] = msg
                continue
            targets = [a for r, a in agents.items() if r != src] if dest == ALL else [agents[dest]]
            for a in targets:
                self.delivered += 1
                out = a.handle(msg)
                if out:
                    self.post(a.me, out)
            if max_deliveries is not None and self.delivered > max_deliveries:
                raise RuntimeError("in-memory run did not terminate")
        return self.reports


def make_agents(g: StcGraph, roots: list[Root], *, auctioneer: str, max_iter: int,
                batch: int = 64, shared_view: bool = True) -> list[Agent]:
    t = GraphTables(g)
    rv = [r.vertex for r in roots]
    view = OwnershipView(g.size, rv, [t.cost[v][0] for v in rv]) if shared_view else None
    out = []
    for i in range(len(roots)):
        cfg = AgentConfig(robot=i, roots=tuple(roots), auctioneer=auctioneer,
                          max_iter=max_iter, batch=batch)
        out.append(Agent(g, t, cfg, view=view))
    return out
