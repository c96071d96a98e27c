"""The agent's part in the paper's auction (Algorithms 1-3), distributed.

The auction of Algorithm 1 is sequential: one auction at a time, a single
turn that moves from robot to robot.  The agent holding the turn is the
auctioneer candidate; it decides from its own (current) view whether it is
asleep, picks v_a (Rules 1-3, ``agents.auctioneer``), asks only the robots
that can bid non-zero (the owner of v_a and the owners of its neighbours),
awards the vertex and hands the turn on.  Every decision is a pure function
of the map, the starts, the config and the award log, so any transport that
delivers the messages yields the same trees.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from protocol.messages import ALL, Announce, Award, Batch, Bid, Turn

from .auctioneer import PsuCache, choose_rule1, choose_rule2, rule1_candidates, view_bid

ROUND_ROBIN = "round-robin"
MIN_COST = "min-cost"
POLICIES = (ROUND_ROBIN, MIN_COST)


@dataclass
class AuctionInProgress:
    k: int
    vertex: int
    waiting: set[int]
    bids: dict[int, Bid] = field(default_factory=dict)


class AuctionRole:
    """Mixin of ``Agent``: owns ``auction`` (the one I hold as auctioneer),
    ``psu`` (Eq. 10's sums) and ``spec`` (my loss, prepared at bid time)."""

    def _init_auction(self) -> None:
        self.auction: AuctionInProgress | None = None
        self.psu = PsuCache(self.g.pos, self.me)
        self.spec = None   # (award number, vertex, Removal) of the bid I just made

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
        c0, pace = self.t.cost, self.pace
        return min(self.members, key=lambda r: (c0[self.root_vertices[r]][0] * pace[r], r))

    def _resume_holder(self) -> int:
        """Who holds the turn after the last award, as the auction itself
        would have it (passes that followed are re-run): with round-robin the
        robot after the last auctioneer, with min-cost the cheapest."""
        if self.cfg.auctioneer != ROUND_ROBIN:
            return self._first_holder(current=True)
        last = next((a.by for a in reversed(self.view.log) if type(a) is Award and a.by >= 0),
                    None)
        if last is None:
            return self.members[0]
        later = [r for r in self.members if r > last]
        return later[0] if later else self.members[0]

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

    def _take_turn(self, k: int, passes: int, out) -> None:
        while True:
            v = self._choose(k)
            if v is None:
                self.stats["passes"] += 1
                nxt, passes = self._next_holder(k, passes + 1)
                if nxt == self.me:
                    continue  # everyone else passed: my turn again
                self._hand_on(k, nxt, passes, out)
                return
            if self._start_auction(k, v, out):
                return  # waiting for bids
            k = self._award(out)
            nxt, passes = self._next_holder(k, 0)
            if nxt != self.me:
                self._hand_on(k, nxt, passes, out)
                return

    def _hand_on(self, k: int, nxt: int | None, passes: int, out) -> None:
        if nxt is None:
            self._end(k, out)
            return
        tail = self._tail()
        out.append((nxt, Turn(k, passes, tail)))
        if self.cfg.hints and tail:
            # Beyond the paper (issue 17): the robot likely to hold the turn
            # after ``nxt`` gets the log now, and catches its view up while
            # ``nxt`` holds the turn, instead of when the turn reaches it (the
            # critical path).  Only a hint: a guess that turns out wrong, or a
            # hint that is lost, changes nothing but when work is done.
            after = self._likely_after(nxt, k)
            if after is not None:
                out.append((after, Batch(tail)))

    def _likely_after(self, r: int, k: int) -> int | None:
        """Who would hold the turn after robot r, if r's auction woke nobody
        (round-robin only; None when that is me, or unclear)."""
        if self.cfg.auctioneer != ROUND_ROBIN:
            return None
        members, view = self.members, self.view
        i = members.index(r)
        for j in members[i + 1:] + members[:i]:
            if j == self.me:
                return None
            if not view.surely_asleep(j, k, self.cfg.max_iter, self.alive):
                return j
        return None

    def _start_auction(self, k: int, v: int, out) -> bool:
        """Announce v_a to those who can bid non-zero; False if nobody can."""
        owner = self.view.owner
        bidders = {owner[u] for u in self.t.nbr[v] if u >= 0 and owner[u] >= 0}
        if owner[v] >= 0:
            bidders.add(owner[v])
        bidders.discard(self.me)
        bidders = {b for b in bidders if self.alive[b]}
        auction = AuctionInProgress(k, v, set(bidders))
        auction.bids[self.me] = self._bid(k, v)
        self.auction = auction
        if self.cfg.improve:
            # Beyond the paper (issue 17: fewer hops): a bid the view tells
            # exactly (agents.auctioneer.view_bid) is not asked for, as in
            # rounds.  The paper's auction alone (--paper) asks every bidder
            # (Algorithm 3); the bids, and so the plan, are the same.
            for j in sorted(bidders):
                bid = view_bid(self.view, j, k, v)
                if bid is not None:
                    auction.bids[j] = bid
                    auction.waiting.discard(j)
            bidders = auction.waiting
        if not bidders:
            return False
        tail = self._tail()
        for b in sorted(bidders):
            out.append((b, Announce(k, self.me, v, tail)))
        self.stats["announces"] += len(bidders)
        return True

    def _on_bid(self, bid: Bid, out) -> None:
        if self.cfg.concurrent:
            self._on_round_bid(bid, out)
            return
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

    def _award(self, out) -> int:
        """Line 14 of Algorithm 1: the highest bid wins; apply and log it."""
        award = self._winner(self.auction)
        self.auction = None
        self._learn((award,), out)
        self.stats["auctions"] += 1
        if award.k % self.cfg.batch == 0:
            out.append((ALL, self._batch(award.k)))
        return award.k

    def _winner(self, a: AuctionInProgress) -> Award:
        """The award of auction ``a``: the highest bid wins."""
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
        return Award(a.k + 1, a.vertex, win.bidder, win.cost, prev, loser_cost, (), self.me)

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

    def _on_announce(self, msg: Announce, out) -> None:
        out.append((msg.auctioneer, self._bid(msg.k, msg.vertex)))
        self.stats["bids"] += 1
