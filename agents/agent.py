"""One robot as a sans-I/O state machine (Algorithms 1-3, distributed).

The auction of Algorithm 1 is sequential: one auction at a time, a single
turn that moves from robot to robot.  The agent holding the turn is the
auctioneer candidate; it decides from its own (current) view whether it is
asleep, picks v_a (Rules 1-3), asks only the robots that can bid non-zero
(the owner of v_a and the owners of its neighbours), awards the vertex and
hands the turn on.  Every decision is a pure function of the map, the starts,
the config and the award log, so any transport that delivers the messages
yields the same trees.

Awards reach the others lazily: the turn and each announcement carry the
awards since the last batch, and every ``batch`` auctions the auctioneer
sends one batch to all.  A message that arrives before the awards it depends
on is held until they are in.

The improvement phase (beyond the paper) is held by the robot that found
everyone asleep: it regrows every tree (each is its start alone then) and
searches the chains of transfers in its view, asking for quotes only where
the view cannot tell a robot's exact cost.  It works in steps, a batch of
vertices or one chain each, and sends itself the next step, so what comes in
meanwhile (a pause, a quote reply) is answered in between.

``handle(msg)`` returns a list of ``(destination, message)`` pairs, where the
destination is a robot id (mine: a step of my own, delivered locally after
what is queued), ``ALL`` or ``COORD``.
"""
from __future__ import annotations

import heapq
from bisect import bisect_right
from dataclasses import dataclass, field

from protocol.messages import (ALL, COORD, RELEASE, RESET, RESTORE, Announce, Award, Batch, Begin,
                               Bid, Done, Grow, Improve, Measure, Measured, Pause, Paused, Quote,
                               QuoteReply, Report, Resume, Turn)
from stc.graph import StcGraph
from stc.roots import Root
from stc.trajectory import coverage_walk
from stc.walk import ClosedWalk
from stc.tree import GraphTables, Removal, SpanningTree

from .auctioneer import PsuCache, choose_rule1, choose_rule2, rule1_candidates
from .improver import Geodesic, Transfer, find_chains, find_moves, plain_quote, roles
from .view import OwnershipView

PAUSE_REPEAT_S = 0.5  # a paused agent repeats its Paused this often

ROUND_ROBIN = "round-robin"
MIN_COST = "min-cost"
POLICIES = (ROUND_ROBIN, MIN_COST)


@dataclass(frozen=True)
class AgentConfig:
    robot: int
    roots: tuple[Root, ...]      # every robot's root (same on every agent)
    auctioneer: str = ROUND_ROBIN
    max_iter: int = 0
    batch: int = 64
    improve: bool = False        # chains of transfers once the auction sleeps
    max_transfers: int = 1 << 30  # a safety net; the phase ends on its own
    travel: tuple[int, ...] = ()  # each robot's walk to its root, part of its cost (stc.entries)


@dataclass
class _Auction:
    k: int
    vertex: int
    waiting: set[int]
    bids: dict[int, Bid] = field(default_factory=dict)


@dataclass
class _Improvement:
    k: int
    chains: list[list[Transfer]]
    sources: list[int] = field(default_factory=list)  # more top robots to start chains from
    more: int | list[int] | None = None  # the last search's sources, if it may find more chains
    tried: list[list[Transfer]] = field(default_factory=list)
    late: bool = False         # the chains come from the search for more
    moves: bool = False        # trying pairwise moves (no chain helped)
    next: int = 0
    attempt: int = 0
    chain: list[Transfer] | None = None
    waiting: set[int] = field(default_factory=set)
    quotes: dict[int, QuoteReply] = field(default_factory=dict)


Out = list[tuple[int, object]]
MORE_CHAINS = 4   # chains to look for once the first one found was turned down


class Agent:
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
        self.travel = cfg.travel or (0,) * n
        self.tree = SpanningTree(tables, self.root_vertices[self.me], self.travel[self.me])
        self.view = view if view is not None else OwnershipView(
            tables, self.root_vertices,
            [tables.cost[v][0] + o for v, o in zip(self.root_vertices, self.travel)])
        self.psu = PsuCache(graph.pos, self.me)
        self.alive = [True] * n
        self.members = list(range(n))
        self.applied = 0                   # awards this agent has processed
        self.early: dict[int, Award] = {}  # awards received past a gap
        self.lagging: list[Award] = []     # applied to my tree, not yet to my view
        self.lazy = False                  # while answering an announcement
        self.held: list[object] = []       # messages waiting for earlier awards
        self.auction: _Auction | None = None
        self.improving: _Improvement | None = None
        self.attempts = 0
        self.saved_tree: SpanningTree | None = None  # my tree before the regrowth
        self._walks: list[tuple[tuple, ClosedWalk]] = []  # (tree's mask, its tour)
        # regrowth, for each tree I grow: distances from its start, its frontier nearest first
        self.geos: dict[int, Geodesic] = {}
        self.grow_heaps: dict[int, list] = {}
        self.floor: int | None = None                # the lowest the top cost can go
        self.regrow_trees: dict[int, SpanningTree] | None = None  # every tree, when I regrow all
        self.restored = False
        self.measured: dict[int, Measured] | None = None  # the holder's tally
        # membership (fault tolerance): the epoch, and what a pause holds back
        self.epoch = 0
        self.paused = False
        self.paused_at: float | None = None          # when the last Paused went out
        self.pause_since = 0                          # the coordinator has the log up to here
        self.future: list[tuple[object, int]] = []   # from a later epoch than mine
        self.acted: set = set()                      # turns already taken (duplicates)
        self.started = False
        self.dropped = False                          # the others declared me dead
        self.regrown = False                          # a RESET is in the log
        self.spec: tuple[int, int, Removal] | None = None  # loss prepared at bid time
        self.done = False
        self.report: Report | None = None
        self.stats = {"auctions": 0, "passes": 0, "skipped": 0, "announces": 0, "bids": 0,
                      "grown": 0, "transfers": 0, "chains_tried": 0, "late_chains": 0,
                      "stale": 0, "duplicates": 0}

    # -- entry point --------------------------------------------------------
    def handle(self, msg: object, epoch: int = 0, now: float = 0.0) -> Out:
        """Turn one incoming message, sent in membership epoch ``epoch``,
        into outgoing ones.  ``now`` is the caller's clock (only used to pace
        re-sent pause answers)."""
        out: Out = []
        if self.dropped:
            return out
        if isinstance(msg, (Pause, Resume)):
            self._flush()
        if isinstance(msg, Pause):
            self._on_pause(msg, now, out)
        elif isinstance(msg, Resume):
            self._on_resume(msg, out)
        elif epoch < self.epoch:
            self.stats["stale"] += 1      # from before the last membership change
        elif epoch > self.epoch or self.paused:
            self.future.append((msg, epoch))  # after a Resume I have not seen yet
        else:
            self._dispatch(msg, out)
        return out

    def tick(self, now: float) -> Out:
        """Time passes: while paused, say so again now and then (a Paused or
        the Resume may have been lost)."""
        out: Out = []
        self._flush()
        if self.paused and not self.dropped and (self.paused_at is None or
                                                  now - self.paused_at >= PAUSE_REPEAT_S):
            self.paused_at = now
            out.append((COORD, self._paused_msg()))
        return out

    def _dispatch(self, msg: object, out: Out) -> None:
        if isinstance(msg, Announce) and not self.done:
            # A bid needs my tree only: the awards that do not touch it wait
            # until the bid is out (idle) or I next read the view.
            self.lazy = True
            try:
                self._learn(msg.tail, out)
                if msg.k > self.applied:
                    self.held.append(msg)
                elif msg.k == self.applied:
                    self._act(msg, out)
            finally:
                self.lazy = False
            return
        self._flush()
        if isinstance(msg, (Turn, Grow, Improve)):
            key = (self.epoch, type(msg).__name__, msg.k, getattr(msg, "passes", 0))
            if key in self.acted:
                self.stats["duplicates"] += 1
                return
        if self.done and not isinstance(msg, (Batch,)):
            return
        if isinstance(msg, Bid):
            self._on_bid(msg, out)
        elif isinstance(msg, QuoteReply):
            self._on_quote_reply(msg, out)
        elif isinstance(msg, Measured):
            self._on_measured(msg, out)
        elif isinstance(msg, Batch):
            self._learn(msg.awards, out)
        elif isinstance(msg, (Turn, Announce, Done, Improve, Quote, Grow, Measure)):
            self._learn(msg.tail, out)
            if msg.k > self.applied:
                self.held.append(msg)
            elif msg.k == self.applied:
                self._act(msg, out)
            # else: a stale duplicate of something already acted on
        elif isinstance(msg, Begin):
            if self.started:
                return
            self.started = True
            self.members = sorted(msg.robots)
            if self.me not in self.members:
                self.dropped = True
                return
            for r in range(len(self.alive)):
                if r not in self.members:   # never joined: its start is free
                    self.alive[r] = False
                    self.view.release(r)
            if self._first_holder() == self.me:
                self._take_turn(0, 0, out)

    def _act(self, msg: object, out: Out) -> None:
        if not isinstance(msg, Announce):
            self._flush()
        if isinstance(msg, (Turn, Grow, Improve)):
            key = (self.epoch, type(msg).__name__, msg.k, getattr(msg, "passes", 0))
            if key in self.acted:
                self.stats["duplicates"] += 1   # a copy that was held with the first
                return
            self.acted.add(key)
        if isinstance(msg, Turn):
            self._take_turn(msg.k, msg.passes, out)
        elif isinstance(msg, Announce):
            out.append((msg.auctioneer, self._bid(msg.k, msg.vertex)))
            self.stats["bids"] += 1
        elif isinstance(msg, Done):
            self._finish(out)
        elif isinstance(msg, Grow):
            self._grow_turn(msg.k, out)
        elif isinstance(msg, Improve):
            self._improve_turn(msg.k, out)
        elif isinstance(msg, Measure):
            out.append((msg.holder, self._measure(msg.k)))
        elif isinstance(msg, Quote):
            ok, gain, final = self._quote(msg.gains, msg.gives)
            out.append((msg.initiator, QuoteReply(msg.k, self.me, msg.attempt, ok, gain, final)))

    # -- the award log ------------------------------------------------------
    def _learn(self, awards, out: Out) -> None:
        applied = self.applied
        early = self.early
        me = self.me
        view = self.view
        log = view.log
        if awards:
            # Tails and batches are runs of consecutive awards: skip what I
            # have without looking at it.
            i0 = applied + 1 - awards[0].k
            if (i0 > 0 and awards[-1].k - awards[0].k == len(awards) - 1
                    and (i0 >= len(awards) or awards[i0 - 1].k == applied)):
                awards = awards[i0:]
            # Sharing a view that has them all already (in one process):
            # only the awards that concern my tree (and the log's special
            # entries) need me; for the others only my log position moves.
            if (awards and not early and awards[0].k == applied + 1
                    and awards[-1].k <= len(log)
                    and awards[-1].k - awards[0].k == len(awards) - 1):
                first, last = awards[0].k, awards[-1].k
                mine, special = view.touching[me], view.specials
                i, j = bisect_right(mine, applied), bisect_right(special, applied)
                for k in sorted(mine[i:bisect_right(mine, last, i)]
                                + special[j:bisect_right(special, last, j)]):
                    self._take(awards[k - first])
                self.applied = applied = last
                awards = ()
        # The common case: awards in order, right after what I have.
        for i, a in enumerate(awards):
            k = a.k
            if k <= applied:
                continue
            if k != applied + 1:
                for b in awards[i:]:
                    if b.k > applied:
                        early.setdefault(b.k, b)
                break
            self._take(a)
            applied = k
        while applied + 1 in early:
            a = early.pop(applied + 1)
            self._take(a)
            applied = a.k
        if self.held:
            ready = [m for m in self.held if m.k <= applied]
            self.held = [m for m in self.held if m.k > applied]
            for m in ready:
                # (an earlier one may have moved the log on: then m is stale)
                if m.k == self.applied:
                    self._act(m, out)

    def _take(self, a: Award) -> None:
        """The next award in my log."""
        if a.winner == self.me or a.loser == self.me or a.winner < 0:
            self._flush()
            self._apply(a)
        elif self.lazy:
            self.lagging.append(a)  # not about my tree: the view can wait
            self.applied = a.k
        else:
            self._flush()
            self.view.apply(a)      # (a no-op when a shared view has it already)
            self.applied = a.k

    def _flush(self) -> None:
        """Bring the view up to my log position.  Awards that do not touch my
        tree wait in ``lagging``: a bidder answers from its tree alone, and
        catches its view up afterwards (``idle``) or before it next reads it."""
        if self.lagging:
            view = self.view
            for a in self.lagging:
                view.apply(a)
            self.lagging = []

    def idle(self) -> None:
        """Nothing else to do right now: catch the view up."""
        self._flush()

    def _apply(self, a: Award) -> None:
        """An award that concerns my own tree (I won or lost the vertex)."""
        self.view.apply(a)
        me = self.me
        if a.winner < 0:
            self._phase(a)
            return
        tree = self.tree
        if a.winner == me and a.vertex not in tree:
            if a.more:
                tree.add_many((a.vertex, *a.more))
            else:
                cost, d = tree.attach_option(a.vertex)
                tree.add(a.vertex, d)
        elif a.loser == me and a.winner != me:
            spec = self.spec
            rem = spec[2] if spec and spec[0] == a.k and spec[1] == a.vertex else None
            # (a transfer's removal is planned again: the same as quoted,
            # plan_removal being a function of the tree and the piece)
            tree.apply_removal(rem or tree.plan_removal(a.vertex, a.more))
        self.spec = None
        self.applied = a.k
        said = a.winner_cost if a.winner == me else a.loser_cost
        if tree.cost != said:
            raise AssertionError(f"robot {me}: cost {tree.cost} but award {a.k} says {said}")

    def _batch(self, k: int) -> Batch:
        """The batch of awards that ends with award k."""
        self._flush()
        return Batch(tuple(self.view.log[k - self.cfg.batch:k]))

    def _tail(self) -> tuple[Award, ...]:
        self._flush()
        b = self.cfg.batch
        return tuple(self.view.log[(self.applied // b) * b:self.applied])

    # -- the turn (Algorithm 1) --------------------------------------------
    def _next_holder(self, k: int, passes: int) -> tuple[int | None, int]:
        """Who holds the turn next, after ``passes`` consecutive passes, and
        the pass count it gets; None when every robot has passed (all asleep).

        Robots the view shows to be surely asleep pass right here, without a
        message: they would pass anyway, so the plan is the same.
        """
        members = self.members
        n = len(members)
        view = self.view
        current = self.me
        while passes < n:
            if self.cfg.auctioneer == ROUND_ROBIN:
                later = [r for r in members if r > current]
                cand = later[0] if later else members[0]
            else:
                cost = view.cost
                cand = sorted(members, key=lambda r: (cost[r], r))[passes]
            if cand == self.me or not view.surely_asleep(cand, k, self.cfg.max_iter, self.alive):
                return cand, passes
            self.stats["skipped"] += 1
            passes += 1
            current = cand
        return None, passes

    def _first_holder(self, current: bool = False) -> int:
        """The first auctioneer, from the initial state (not the view, which
        agents sharing one view may already have moved on), or, after a
        membership change, from the current costs."""
        if self.cfg.auctioneer == ROUND_ROBIN:
            return self.members[0]
        if current:
            cost = self.view.cost
            return min(self.members, key=lambda r: (cost[r], r))
        c0 = self.t.cost
        return min(self.members, key=lambda r: (c0[self.root_vertices[r]][0], r))

    def _resume_holder(self) -> int:
        """Who holds the turn after the last award, as the auction itself
        would have it (passes that followed are re-run): with round-robin the
        robot after the last auctioneer, with min-cost the cheapest."""
        if self.cfg.auctioneer != ROUND_ROBIN:
            return self._first_holder(current=True)
        last = next((a.by for a in reversed(self.view.log) if a.winner >= 0 and a.by >= 0), None)
        if last is None:
            return self.members[0]
        later = [r for r in self.members if r > last]
        return later[0] if later else self.members[0]

    # -- membership changes (fault tolerance) --------------------------------
    def _paused_msg(self) -> Paused:
        self._flush()
        lo = min(self.pause_since, self.applied)
        return Paused(self.epoch, self.me, self.applied, tuple(self.view.log[lo:self.applied]))

    def _on_pause(self, msg: Pause, now: float, out: Out) -> None:
        """Stop where I am: drop the auction, chain or tally in progress (the
        coordinator restarts from the log, in a new epoch)."""
        if msg.epoch < self.epoch or (msg.epoch == self.epoch and not self.paused):
            return  # an old pause, or one I am already past
        self.epoch = msg.epoch
        self.pause_since = msg.since
        self.paused = True
        self.auction = None
        self.improving = None
        self.measured = None
        self.regrow_trees = None  # the others' trees are theirs again: a regrowth resumes by turns
        self.grow_heaps = {}
        self.held = []
        self.spec = None
        self.future = [(m, e) for m, e in self.future if e >= self.epoch]
        self.paused_at = now
        out.append((COORD, self._paused_msg()))

    def _on_resume(self, msg: Resume, out: Out) -> None:
        if msg.epoch < self.epoch or (msg.epoch == self.epoch and not self.paused):
            return  # old, or a copy of one I have acted on
        self.epoch = msg.epoch
        self.paused = False
        self.members = sorted(msg.members)
        if self.me not in self.members:
            self.dropped = True  # declared dead while I was away: stay out
            return
        self.done = False
        self.report = None
        self._learn(msg.entries, out)
        k = self.applied
        if self.me == self.members[0]:
            # the lowest member restarts the phase the log is in
            if self.restored and self._next_grower() is None:
                self._done(k, out)      # the paper's plan was chosen: that is final
            elif self.regrown:          # (after a death: grow into its area first)
                self._grow_turn(k, out)
            else:
                holder = self._resume_holder()
                if holder == self.me:
                    self._take_turn(k, 0, out)
                else:
                    out.append((holder, Turn(k, 0, self._tail())))
        later, self.future = self.future, []
        for m, e in later:
            out.extend(self.handle(m, e))

    def _choose(self, k: int) -> int | None:
        """Algorithm 2: the auction vertex, or None when asleep.

        The auction stops at maxIter, but only once no robot has an
        unassigned neighbour: the paper sets maxIter large enough for every
        vertex to be auctioned, and where it is not, the auction goes on (all
        rules) until they are, so the plan always covers every reachable cell.
        """
        cands, keep = rule1_candidates(self.tree, self.view, self.t)
        if cands:
            return choose_rule1(cands, self.psu, self.view, list(self.tree.mask), keep)
        if k >= self.cfg.max_iter and not self.view.growing():
            return None
        return choose_rule2(self.me, self.tree, self.view, self.t, self.root_vertices,
                            self.g.pos, self.alive)

    def _take_turn(self, k: int, passes: int, out: Out) -> None:
        while True:
            v = self._choose(k)
            if v is None:
                self.stats["passes"] += 1
                nxt, passes = self._next_holder(k, passes + 1)
                if nxt == self.me:
                    continue  # everyone else passed: my turn again
                if nxt is None:
                    self._end(k, out)
                else:
                    out.append((nxt, Turn(k, passes, self._tail())))
                return
            if self._start_auction(k, v, out):
                return  # waiting for bids
            k = self._award(out)
            nxt, passes = self._next_holder(k, 0)
            if nxt != self.me:
                self._hand_on(k, nxt, passes, out)
                return

    def _hand_on(self, k: int, nxt: int | None, passes: int, out: Out) -> None:
        if nxt is None:
            self._end(k, out)
        else:
            out.append((nxt, Turn(k, passes, self._tail())))

    def _start_auction(self, k: int, v: int, out: Out) -> bool:
        """Announce v_a to those who can bid non-zero; False if nobody can."""
        owner = self.view.owner
        bidders = {owner[u] for u in self.t.nbr[v] if u >= 0 and owner[u] >= 0}
        if owner[v] >= 0:
            bidders.add(owner[v])
        bidders.discard(self.me)
        bidders = {b for b in bidders if self.alive[b]}
        auction = _Auction(k, v, set(bidders))
        auction.bids[self.me] = self._bid(k, v)
        self.auction = auction
        if not bidders:
            return False
        tail = self._tail()
        for b in sorted(bidders):
            out.append((b, Announce(k, self.me, v, tail)))
        self.stats["announces"] += len(bidders)
        return True

    def _on_bid(self, bid: Bid, out: Out) -> None:
        a = self.auction
        if a is None or bid.k != a.k or bid.vertex != a.vertex or bid.bidder not in a.waiting:
            return  # not for the auction in progress
        a.waiting.discard(bid.bidder)
        a.bids[bid.bidder] = bid
        if a.waiting:
            return
        k = self._award(out)
        nxt, passes = self._next_holder(k, 0)
        if nxt == self.me:
            self._take_turn(k, passes, out)
        else:
            self._hand_on(k, nxt, passes, out)

    def _award(self, out: Out) -> int:
        """Line 14 of Algorithm 1: the highest bid wins; apply and log it."""
        a = self.auction
        self.auction = None
        prev = self.view.owner[a.vertex]

        def rank(b: Bid):
            # infinite > any 1/C > 0; equal bids keep the vertex where it is,
            # then go to the lowest robot id
            tier = 2 if b.infinite else (1 if b.cost > 0 else 0)
            return (tier, -b.cost if tier == 1 else 0, b.bidder == prev, -b.bidder)

        win = max(a.bids.values(), key=rank)
        if prev >= 0 and prev != win.bidder:
            loser_cost = a.bids[prev].cost_if_lose
        else:
            loser_cost = win.cost
        award = Award(a.k + 1, a.vertex, win.bidder, win.cost, prev, loser_cost, (), self.me)
        self._learn((award,), out)
        self.stats["auctions"] += 1
        if award.k % self.cfg.batch == 0:
            out.append((ALL, self._batch(award.k)))
        return award.k

    # -- bidding (Algorithm 3) ---------------------------------------------
    def _bid(self, k: int, v: int) -> Bid:
        tree = self.tree
        if v == tree.root:
            return Bid(k, self.me, v, True, tree.cost, -1)
        if v in tree:
            rem = tree.plan_removal(v)
            if rem is None:  # cannot give it up and stay connected
                return Bid(k, self.me, v, True, tree.cost, -1)
            self.spec = (k + 1, v, rem)
            return Bid(k, self.me, v, False, tree.cost, rem.cost)
        if v in tree.frontier:
            cost, _ = tree.attach_option(v)
            return Bid(k, self.me, v, False, cost, -1)
        return Bid(k, self.me, v, False, 0, -1)

    # -- the improvement phase (agents.improver) ----------------------------
    def _most_loaded(self) -> int:
        cost = self.view.cost
        return max(self.members, key=lambda r: (cost[r], -r))

    def _hand_improve(self, k: int, out: Out) -> None:
        """The next chain search, by me: a search needs the view alone,
        which I hold, so the phase's turn stays here (the robots on a chain
        whose cost the view cannot tell are asked for quotes).  Each search
        is a step of its own: I send it to myself, and answer what came in
        meanwhile first."""
        out.append((self.me, Improve(k, ())))

    def _top_floor(self) -> int:
        """No plan's top cost is below the average of the vertices' cheapest
        (leaf) costs: no vertex costs less in any tree (Fig. 3)."""
        if self.floor is None:
            leaf = self.t.leaf_min
            total = sum(leaf[v] for v, o in enumerate(self.view.owner) if o >= 0)
            total += sum(self.travel[r] for r in self.members)
            self.floor = -(-total // len(self.members))
        return self.floor

    def _improve_turn(self, k: int, out: Out) -> None:
        if self.stats["transfers"] >= self.cfg.max_transfers:
            self._done(k, out)
            return
        r0 = self._most_loaded()
        cost = self.view.cost
        if cost[r0] <= self._top_floor():
            self._improvement_over(k, out)   # the top cannot come down any further
            return
        # Chains from the most loaded robot first, then from the other robots
        # at its (the top) cost: relieving any of them lowers the count at the top.
        others = [r for r in self.members if r != r0 and cost[r] == cost[r0]]
        self.improving = _Improvement(k, find_chains(self.view, r0, self.alive), others, more=r0)
        self._try_next_chain(out)

    def _try_next_chain(self, out: Out) -> None:
        imp = self.improving
        while True:
            while imp.next < len(imp.chains):
                chain = imp.chains[imp.next]
                imp.next += 1
                self.attempts += 1
                imp.attempt = self.attempts
                self.stats["chains_tried"] += 1
                imp.tried.append(chain)
                rl = roles(chain)
                # My quote from my tree; where the view can tell a robot's
                # exact cost (plain vertices only), from the view; the other
                # robots on the chain are asked.
                imp.quotes = {}
                for r, (gains, gives) in rl.items():
                    q = (self._quote(gains, gives) if r == self.me else
                         plain_quote(self.view, r, gains, gives))
                    if q is not None:
                        imp.quotes[r] = QuoteReply(imp.k, r, imp.attempt, *q)
                if not all(q.ok for q in imp.quotes.values()):
                    continue
                imp.chain = chain
                imp.waiting = {r for r in rl if r not in imp.quotes}
                if not imp.waiting:
                    if self._carry_out(imp, out):
                        return
                    continue
                tail = self._tail()
                for r in sorted(imp.waiting):
                    gains, gives = rl[r]
                    out.append((r, Quote(imp.k, self.me, imp.attempt, gains, gives, tail)))
                return
            if imp.more is not None:
                # The search stops at its first chain (which nearly always
                # goes through); when the quotes turned it down, a few more.
                imp.chains = [c for c in find_chains(self.view, imp.more, self.alive,
                                                     max_chains=MORE_CHAINS)
                              if c not in imp.tried]
                imp.more = None
                imp.late = True
                imp.next = 0
                continue
            if imp.sources:
                # the other robots at the top cost, searched from at once
                imp.chains = find_chains(self.view, imp.sources, self.alive)
                imp.more = imp.sources
                imp.late = False
                imp.sources = []
                imp.next = 0
                continue
            if imp.moves:
                break
            # No chain helps the top: let loads diffuse elsewhere instead.
            imp.moves = True
            imp.chains = find_moves(self.view, self.alive)
            imp.next = 0
        self.improving = None
        self._improvement_over(imp.k, out)

    def _quote(self, gains: tuple[int, ...], gives: tuple[int, ...]) -> tuple[bool, int, int]:
        """My exact cost after gaining the piece ``gains`` then giving the
        piece ``gives``, computed the way the awards will be applied."""
        tree = self.tree
        if gains:
            if any(v in tree for v in gains) or gains[0] not in tree.frontier:
                return False, -1, -1
            tree = tree.copy()
            if not tree.add_many(gains):
                return False, -1, -1
        cost_gain = tree.cost
        if not gives:
            return True, cost_gain, cost_gain
        rem = tree.plan_removal(gives[0], gives[1:])
        if rem is None:
            return False, -1, -1
        return True, cost_gain, rem.cost

    def _improves(self, imp: _Improvement) -> bool:
        """Does the quoted chain strictly lower (max cost, robots at the max,
        sum of squared costs)?  A chain must take its first robot (at the top
        cost) below it with nobody else ending above it or climbing to it; a pairwise
        move must leave both robots below the giver's old cost and lower the
        sum of squares."""
        cost = self.view.cost
        qs = imp.quotes
        if not all(q.ok for q in qs.values()):
            return False
        if not imp.moves:
            first = imp.chain[0][1]  # the top robot the chain relieves
            top = cost[first]
            return all(q.cost_final < top or (q.robot != first and q.cost_final <= cost[q.robot])
                       for q in qs.values())
        (_, giver, taker), = imp.chain
        old = cost[giver]
        a, b = qs[giver].cost_final, qs[taker].cost_final
        return a < old and b < old and a * a + b * b < old * old + cost[taker] ** 2

    def _on_quote_reply(self, q: QuoteReply, out: Out) -> None:
        imp = self.improving
        if imp is None or q.k != imp.k or q.attempt != imp.attempt or q.robot not in imp.waiting:
            return
        imp.waiting.discard(q.robot)
        imp.quotes[q.robot] = q
        if imp.waiting:
            return
        if not self._carry_out(imp, out):
            self._try_next_chain(out)  # not an improvement: the next candidate

    def _carry_out(self, imp: _Improvement, out: Out) -> bool:
        """Every quote is in: log the chain's transfers and hand the phase's
        turn on, if the chain improves the plan (else False)."""
        if not self._improves(imp):
            return False
        awards = []
        k = imp.k
        for piece, giver, taker in imp.chain:
            k += 1
            awards.append(Award(k, piece[0], taker, imp.quotes[taker].cost_gain, giver,
                                imp.quotes[giver].cost_final, piece[1:]))
        self.improving = None
        self._learn(tuple(awards), out)
        self.stats["transfers"] += len(awards)
        self.stats["late_chains"] += imp.late
        b = self.cfg.batch
        for a in awards:
            if a.k % b == 0:
                out.append((ALL, self._batch(a.k)))
        self._hand_improve(k, out)
        return True

    # -- regrowth (improvement phase, step 1) ---------------------------------
    def _phase(self, a: Award) -> None:
        """RESET: keep my tree, start again from my start vertex; RESTORE:
        back; RELEASE: robot ``a.vertex`` has left, its vertices are free."""
        if a.winner == RELEASE:
            self.grow_heaps = {}    # its vertices are free again: look at the frontiers anew
            self.floor = None
            r = a.vertex
            self.alive[r] = False
            if r in self.members:
                self.members.remove(r)
            if r == self.me:
                self.dropped = True
            self.psu.vals.clear()   # P_su sums are recomputed from the view
            self.applied = a.k
            return
        if a.winner == RESET:
            self.regrown = True
            self.saved_tree = self.tree.copy()
            self.tree = SpanningTree(self.t, self.root_vertices[self.me], self.travel[self.me])
            self.geos, self.grow_heaps = {}, {}
        else:
            self.tree = self.saved_tree.copy()
            self.restored = True
        self.spec = None
        self.applied = a.k

    def _log_special(self, k: int, what: int, out: Out) -> int:
        a = Award(k + 1, 0, what, 0, -1, 0)
        self._learn((a,), out)
        b = self.cfg.batch
        if a.k % b == 0:
            out.append((ALL, self._batch(a.k)))
        return a.k

    def _next_grower(self) -> int | None:
        """The cheapest robot that still has an unassigned neighbour."""
        pairs, cost = self.view.unassigned_pairs, self.view.cost
        best = min(((cost[r], r) for r in self.members if pairs[r] > 0), default=None)
        return None if best is None else best[1]

    def _grow_turn(self, k: int, out: Out) -> None:
        """A batch of the regrowth: of every tree, when I grow them all,
        else of mine (by turns, after a death) while I am the cheapest
        grower.  Then the next batch (to myself: see Improve), the next
        grower's turn, or, when nobody has an unassigned neighbour left,
        step 2: chains of transfers."""
        trees = self.regrow_trees or {self.me: self.tree}
        k, nxt = self._regrow(k, trees, out, self.cfg.batch)
        if nxt is None:
            self.regrow_trees = None
            self.grow_heaps = {}
            self._hand_improve(k, out)
        elif nxt in trees:
            out.append((self.me, Grow(k, ())))
        else:
            out.append((nxt, Grow(k, self._tail())))

    def _regrow(self, k: int, trees: dict[int, SpanningTree], out: Out,
                limit: int) -> tuple[int, int | None]:
        """Grow the trees I hold while the cheapest grower is one of them,
        at most ``limit`` vertices; return the log position and the cheapest
        grower (None: nobody has an unassigned neighbour left).

        The regrowth is balanced (the cheapest robot grows) and compact:
        unchanged-cost vertices before changed-cost ones (Rule 1's
        preference), then the vertex nearest the robot's start along the map
        (``Geodesic``: round areas, as the cells of a geodesic Voronoi
        partition), then the lowest vertex.  Which vertex a robot takes
        depends on its tree, the map and the log only, so whoever holds the
        tree grows it the same way: its owner, or the holder of all of them.
        """
        t, view, me = self.t, self.view, self.me
        owner, nbr, changed = view.owner, t.nbr, t.changed
        heaps = self.grow_heaps
        while True:
            r = self._next_grower()
            if r is None or r not in trees or limit == 0:
                return k, r
            limit -= 1
            tree = trees[r]
            geo = self.geos.get(r)
            if geo is None:
                geo = self.geos[r] = Geodesic(t, tree.root)
            heap = heaps.get(r)
            if heap is None:
                # a frontier only grows during the regrowth, so one heap of
                # it, with vertices others took skipped as they come up,
                # keeps the order
                heap = [(changed[y], geo(y), y) for y in tree.frontier if owner[y] < 0]
                heapq.heapify(heap)
                heaps[r] = heap
            while heap and owner[heap[0][2]] >= 0:
                heapq.heappop(heap)
            if not heap:
                raise AssertionError(f"robot {r} has an unassigned neighbour but no frontier")
            y = heapq.heappop(heap)[2]
            cost, d = tree.attach_option(y)
            k += 1
            self._learn((Award(k, y, r, cost, -1, 0),), out)  # (adds y to my own tree)
            if r != me:
                tree.add(y, d)
            for u in nbr[y]:
                if u >= 0 and owner[u] < 0 and tree.frontier.get(u) == 1:
                    heapq.heappush(heap, (changed[u], geo(u), u))  # new to the frontier
            self.stats["grown"] += 1
            if k % self.cfg.batch == 0:
                out.append((ALL, self._batch(k)))

    # -- termination --------------------------------------------------------
    def _end(self, k: int, out: Out) -> None:
        """Every robot is asleep: the paper's auction is over."""
        cost = self.view.cost
        if self.cfg.improve and max(cost[r] for r in self.members) > self._top_floor():
            # Improvement, step 1: regrow compact, balanced areas from the
            # starts (the paper's plan is kept to fall back on).  Every tree
            # is its start alone now, so I can grow them all as their owners
            # would, with no turn to pass round; each owner grows its own
            # from the awards (and checks the cost each one states).
            k = self._log_special(k, RESET, out)
            trees = {r: SpanningTree(self.t, self.root_vertices[r], self.travel[r])
                     for r in self.members}
            trees[self.me] = self.tree
            self.regrow_trees = trees
            self._grow_turn(k, out)
        else:
            self._done(k, out)

    def _improvement_over(self, k: int, out: Out) -> None:
        """No chain or move helps any more.  Keep the result only if its
        paths beat the paper's plan (longest path, then total length, so
        repeated coverage too): every robot measures both of its own, as STC
        tours (the kept one is shortened at the end, ``stc.walk``: measuring
        both shortened took twice the time and chose the same plans on
        Table 2)."""
        if self.view.snapshot is None:
            self._done(k, out)
            return
        self.measured = {self.me: self._measure(k)}
        out.append((ALL, Measure(k, self.me, self._tail())))
        if len(self.measured) == len(self.members):
            self._decide(k, out)

    def _measure(self, k: int) -> Measured:
        lead = len(self.cfg.roots[self.me].lead_in) + self.travel[self.me]
        return Measured(k, self.me, lead + self._walk(self.tree).length,
                        lead + self._walk(self.saved_tree).length)

    def _walk(self, tree: SpanningTree) -> ClosedWalk:
        """The STC tour of ``tree`` as a walk.  The last two are kept: the
        paper's tree is measured after each chain pass, and the plan's tree
        was just measured."""
        key = tuple(sorted(tree.mask.items()))
        for got, walk in self._walks:
            if got == key:
                return walk
        root = self.cfg.roots[self.me]
        walk = coverage_walk(self.g, tree.mask, root.vertex, root.entry)
        self._walks = [(key, walk), *self._walks[:1]]
        return walk

    def _on_measured(self, m: Measured, out: Out) -> None:
        if self.measured is None or m.k != self.view.seq or m.robot in self.measured:
            return
        self.measured[m.robot] = m
        if len(self.measured) == len(self.members):
            self._decide(m.k, out)

    def _decide(self, k: int, out: Out) -> None:
        ms = self.measured.values()
        now = (max(m.now for m in ms), sum(m.now for m in ms))
        before = (max(m.before for m in ms), sum(m.before for m in ms))
        self.measured = None
        if not now < before:
            k = self._log_special(k, RESTORE, out)
            if self.view.snapshot is not None:
                # The regrown areas lost: the chains from the paper's own
                # partition instead (measured against it again).
                self._hand_improve(k, out)
                return
        self._done(k, out)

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
        self.done = True
        out.append((COORD, self.report))
