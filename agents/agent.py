"""One robot as a sans-I/O state machine (Algorithms 1-3, distributed).

``handle(msg)`` turns one incoming message into outgoing ones: a list of
``(destination, message)`` pairs, where the destination is a robot id
(mine: a step of my own, delivered locally after what is queued), ``ALL`` or
``COORD``.  No sockets, clocks or randomness inside: the caller passes the
time where it matters (``tick``).

The agent's concerns live in their own modules, one mixin each:
``log`` (the award log), ``auction`` (Algorithms 1-3), ``membership``
(the run's start, epochs, pause/resume) and ``improvement`` (the
improvement phase's protocol).  Its phase and every transition are in
``phase``.  Here: what each message does, and the report at the end.
"""
from __future__ import annotations

from dataclasses import dataclass

from protocol.messages import (ALL, COORD, Announce, Batch, Begin, Bid, Done, Grow, Improve, Measure,
                               Measured, Pause, Quote, QuoteReply, Report, Result, Resume, Round,
                               Turn)
from stc.graph import StcGraph
from stc.roots import Root
from stc.speeds import paces
from stc.tree import GraphTables, SpanningTree

from .auction import POLICIES, ROUND_ROBIN, AuctionRole
from .improvement import ImprovementRole
from .log import LogKeeper
from .membership import MembershipRole
from .phase import Phase, advance
from .rounds import RoundRole
from .view import OwnershipView, root_costs

Out = list[tuple[int, object]]


@dataclass(frozen=True)
class AgentConfig:
    robot: int
    roots: tuple[Root, ...]      # every robot's root (same on every agent)
    auctioneer: str = ROUND_ROBIN
    max_iter: int = 0
    batch: int = 64
    improve: bool = False        # chains of transfers once the auction sleeps
    concurrent: bool = False     # auctions in rounds (agents.rounds), not one at a time
    max_transfers: int = 1 << 30  # a safety net; the phase ends on its own
    travel: tuple[int, ...] = ()  # each robot's walk to its root, part of its cost (stc.entries)
    # issue 16: every robot's speed in cells/s (same on every agent; () all 1):
    # costs are times, in ticks of stc.speeds (each robot's pace per cell)
    speeds: tuple[float, ...] = ()
    # issue 17: in the one-at-a-time auction, send the log ahead to the robot
    # likely to hold the turn after the next (agents.auction._hand_on); for
    # agents with views of their own (one per process), never --paper
    hints: bool = False


# Messages that carry a log position ``k``: acted on once my log is at k
# (held until then; a copy from the past is dropped, but for a Quote, which
# is answered at any position from k on: agents.quotes).
_AT_K = (Turn, Announce, Done, Improve, Quote, Grow, Measure, Round)
# Steps taken once per epoch: a duplicate is dropped.
_ONCE = (Turn, Grow, Improve, Round)


class Agent(LogKeeper, AuctionRole, RoundRole, MembershipRole, ImprovementRole):
    def __init__(self, graph: StcGraph, tables: GraphTables, cfg: AgentConfig,
                 view: OwnershipView | None = None):
        if cfg.auctioneer not in POLICIES:
            raise ValueError(f"unknown auctioneer policy {cfg.auctioneer!r}")
        self.g = graph
        self.t = tables
        self.cfg = cfg
        self.me = cfg.robot
        n = len(cfg.roots)
        self.root_vertices = [r.vertex for r in cfg.roots]
        # (issue 15) a robot pays its walk to its root before its tour: an
        # offset in its tree's cost, so every cost compared includes it
        self.travel = cfg.travel or (0,) * n
        # (issue 16) a robot's cost is its time: its cells times its pace
        self.pace = paces(cfg.speeds, n)
        self.tree = self._new_tree(self.me)
        self.lagging = []   # (agents.log: what my view has yet to take)
        self._view = view if view is not None else OwnershipView(
            tables, self.root_vertices,
            root_costs(tables, self.root_vertices, self.travel, self.pace), self.pace)
        # (a robot with no root, vertex -1, is not in this problem at all)
        self.alive = [r.vertex >= 0 for r in cfg.roots]
        self.members = [r for r in range(n) if self.alive[r]]
        if not self.alive[self.me]:
            raise ValueError(f"robot {self.me} has no root in this problem")
        self.phase = Phase.WAITING
        self.report: Report | None = None
        self.stats = {"auctions": 0, "passes": 0, "skipped": 0, "announces": 0, "bids": 0,
                      "grown": 0, "transfers": 0, "chains_tried": 0, "late_chains": 0,
                      "stale": 0, "duplicates": 0, "rounds": 0}
        self._init_log()
        self._init_auction()
        self._init_rounds()
        self._init_membership()
        self._init_improvement()

    @property
    def view(self) -> OwnershipView:
        """My replicated view, caught up with my log first (the entries
        that waited in ``lagging``, agents.log): every reading goes through
        here, so a view that is never read is never brought up to date."""
        if self.lagging:
            self._flush()
        return self._view

    @property
    def catch_up_when_idle(self) -> bool:
        """Should my view take what waits while I have nothing else to do?
        In the one-at-a-time auction, yes: the turn comes to me and I must
        read it at once, on the critical path.  In rounds every process is
        busy at each round, and in the improvement phase (after the Reset)
        one robot holds the turn: the others' views wait until read, which
        may be never (issue 17)."""
        return not self.cfg.concurrent and not self.regrown and not self.done

    def _new_tree(self, r: int) -> SpanningTree:
        """Robot r's tree as it starts: its root alone (and its travel)."""
        return SpanningTree(self.t, self.root_vertices[r], self.travel[r], self.pace[r])

    # -- the phase (agents.phase) -----------------------------------------------
    def _to(self, event: str) -> None:
        self.phase = advance(self.phase, event)

    @property
    def started(self) -> bool:
        return self.phase is not Phase.WAITING

    @property
    def paused(self) -> bool:
        return self.phase is Phase.PAUSED

    @property
    def done(self) -> bool:
        return self.phase is Phase.DONE

    @property
    def dropped(self) -> bool:
        return self.phase is Phase.DROPPED

    # -- entry point --------------------------------------------------------
    def handle(self, msg: object, epoch: int = 0, now: float = 0.0) -> Out:
        """Turn one incoming message, sent in membership epoch ``epoch``,
        into outgoing ones.  ``now`` is the caller's clock (only used to pace
        re-sent pause answers)."""
        out: Out = []
        phase = self.phase
        if phase is Phase.DROPPED:
            return out
        if type(msg) is Pause:
            self._flush()
            self._on_pause(msg, now, out)
        elif type(msg) is Resume:
            self._flush()
            self._on_resume(msg, out)
        elif epoch < self.epoch:
            self.stats["stale"] += 1      # from before the last membership change
        elif (phase is Phase.WAITING and type(msg) is not Begin) or epoch > self.epoch \
                or phase is Phase.PAUSED:
            # before my Begin (my view does not know yet who is in the run),
            # or after a Resume I have not seen yet: later
            self.future.append((msg, epoch))
        else:
            self._dispatch(msg, out)
        return out

    def _dispatch(self, msg: object, out: Out) -> None:
        # (no catching up of the view here: a bid, a quote or a measure
        # needs my tree only, and whatever reads the view catches it up)
        typ = type(msg)
        if typ is Announce and not self.done:
            self._at_k(msg, out)
            return
        if typ in _ONCE and self._seen(msg):
            return
        if self.done and typ is not Batch:
            return
        name = _HANDLERS.get(typ)
        if name is not None:
            getattr(self, name)(msg, out)

    def _at_k(self, msg, out: Out) -> None:
        self._learn(msg.tail, out, lazy=True)
        if msg.k > self.applied:
            self.held.append(msg)
        elif msg.k == self.applied:
            self._act(msg, out)
        # else: a stale duplicate of something already acted on

    def _once_key(self, msg) -> tuple:
        # (a round may start at the log position of the one before, when
        # that one kept no award: its number tells them apart)
        return (self.epoch, type(msg).__name__, msg.k,
                msg.r if type(msg) is Round else getattr(msg, "passes", 0))

    def _seen(self, msg) -> bool:
        if self._once_key(msg) in self.acted:
            self.stats["duplicates"] += 1
            return True
        return False

    def _act(self, msg: object, out: Out) -> None:
        """A message whose log position my log has reached."""
        if self.done:
            return   # (a held copy of a Done, or a step from before it)
        typ = type(msg)
        if typ in _ONCE:
            if self._seen(msg):   # a copy that was held with the first
                return
            self.acted.add(self._once_key(msg))
        getattr(self, _ACTIONS[typ])(msg, out)

    def _on_batch(self, msg: Batch, out: Out) -> None:
        self._learn(msg.awards, out, lazy=True)

    def _on_turn(self, msg: Turn, out: Out) -> None:
        self._take_turn(msg.k, msg.passes, out)

    def _on_done(self, msg: Done, out: Out) -> None:
        self._finish(out)

    def _on_grow(self, msg: Grow, out: Out) -> None:
        self._grow_turn(msg.k, out)

    def _on_improve(self, msg: Improve, out: Out) -> None:
        self._improve_turn(msg.k, out)

    def _on_measure(self, msg: Measure, out: Out) -> None:
        out.append((msg.holder, self._measure(msg.k)))

    def _quote_at_k(self, msg: Quote, out: Out) -> None:
        """A quote may be asked ahead (``agents.quotes``): once my log has
        reached its position, I answer from my tree as it is.  If an award
        changed my tree since, the holder's view knows, and it will not use
        the answer."""
        self._learn(msg.tail, out, lazy=True)
        if msg.k > self.applied:
            self.held.append(msg)
        else:
            self._on_quote(msg, out)

    def _on_quote(self, msg: Quote, out: Out) -> None:
        ok, gain, final = self._quote(msg.gains, msg.gives)
        out.append((msg.initiator, QuoteReply(msg.k, self.me, msg.attempt, ok, gain, final)))

    # -- the end --------------------------------------------------------------
    def _done(self, k: int, out: Out) -> None:
        out.append((ALL, Done(k, self._tail())))
        self._finish(out)

    def _finish(self, out: Out) -> None:
        root = self.cfg.roots[self.me]
        # A lead-in that would meet another robot is re-timed by the
        # coordinator, which sees every path (stc.roots.retime_lead_ins).
        walk = self._walk(self.tree)
        if self.cfg.improve:
            self._walks = []   # a later measure (after a recovery) measures STC tours again
            walk.shorten()
        path = [*root.lead_in, *walk.cells()]
        self.report = Report(self.me, self.tree.cost, tuple(self.tree.edges()),
                             tuple(sorted(self.tree.mask)), tuple(path), k=self.applied)
        self._to("finish")
        out.append((COORD, self.report))


# What each message does once it may be dispatched (by method name, so that
# a method can be replaced on an agent or its class) ...
_HANDLERS = {
    Announce: "_at_k", Turn: "_at_k", Done: "_at_k", Improve: "_at_k", Quote: "_quote_at_k",
    Grow: "_at_k", Measure: "_at_k", Round: "_at_k",
    Batch: "_on_batch", Bid: "_on_bid", QuoteReply: "_on_quote_reply",
    Measured: "_on_measured", Begin: "_on_begin", Result: "_on_result",
}
# ... and, for those that carry a log position, once my log has reached it.
_ACTIONS = {
    Turn: "_on_turn", Announce: "_on_announce", Done: "_on_done", Grow: "_on_grow",
    Improve: "_on_improve", Measure: "_on_measure", Quote: "_on_quote", Round: "_on_round",
}
assert set(_ACTIONS) == set(_AT_K)
