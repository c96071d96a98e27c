"""Concurrent auctions in rounds (beyond the paper; the default, ``--paper``
keeps Algorithm 1's one auction at a time).

Two auctions commute when their participants are disjoint (the auctioneer,
v_a's owner and the owners of v_a's neighbours: only they can bid non-zero).
So the auction runs in rounds, each a set of auctions at once:

1. The round's leader (the lowest member) broadcasts ``Round(k, r, S)``
   with the entries since the last round: S is every member its view does
   not show to be surely asleep.  Everyone's log is then at k.
2. Each auctioneer in S picks v_a by Rules 1-3 from its tree and the view at
   k, as in Algorithm 1, and holds its auction: it computes the bids the
   view can tell exactly (plain vertices, ``auctioneer.view_bid``), asks
   the other bidders (``Announce``/``Bid``), and sends the award it decided,
   or a pass, to the leader (``Result``).
3. The leader takes the results in the round's priority order (round-robin:
   the auctioneers from the log position onwards, in id order; min-cost: the
   cheapest first) and keeps each award none of whose participants an award
   kept before it changed (its winner and its loser): so the costs each
   kept award states are exact, and every tree stays what its awards say.
   (A participant whose bid lost an earlier award is unchanged by it.  This
   is not quite the same auctions one after another: a robot that an earlier
   award in the round made a neighbour of v did not bid for v.  Holding
   those too was tried: about 15 % more rounds, and slightly longer plans.)
   The others are held again in a later round.  It logs the kept awards and
   starts the next round; when S would be empty every robot is asleep and
   the auction ends (``_end``).

Every choice is a function of the log at k and the trees it implies, and the
leader waits for every result of a round, so the plan is a pure function of
map, starts and config, the same on every transport and under any message
delay, loss or duplication.  Per round the critical path is the Round, an
Announce and a Bid where the view cannot tell a bid, and the Result.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from protocol.messages import ALL, Announce, Award, Batch, Bid, Result, Round

from .auction import ROUND_ROBIN, AuctionInProgress
from .auctioneer import view_bid


@dataclass
class RoundInProgress:
    """The leader's tally of round r."""
    k: int
    r: int
    auctioneers: tuple[int, ...]
    results: dict[int, Result] = field(default_factory=dict)


class RoundRole:
    """Mixin of ``Agent``: owns ``round`` (the leader's tally), ``rounds``
    (how many the leader has started) and ``round_tail`` (the log position
    the last Round carried entries up to)."""

    def _init_rounds(self) -> None:
        self.round: RoundInProgress | None = None
        self.rounds = 0
        self.round_tail = 0
        self.my_round: tuple[int, int] | None = None  # (k, r) of the auction I hold

    # -- the leader ---------------------------------------------------------------
    def _start_round(self, k: int, out) -> None:
        """As the leader, with my log at k: the next round, or the end."""
        view, members = self.view, self.members
        cands = tuple(j for j in members
                      if not view.surely_asleep(j, k, self.cfg.max_iter, self.alive))
        if not cands:
            self.round = None
            if k > self.round_tail:
                # the last round's awards, which no Round will carry: from
                # here on the log travels in batches and tails, which take
                # for granted that everyone has it up to here
                out.append((ALL, Batch(tuple(self.view.log[self.round_tail:k]))))
                self.round_tail = k
            self._end(k, out)
            return
        r = self.rounds
        self.rounds += 1
        self.round = RoundInProgress(k, r, cands)
        tail = tuple(self.view.log[self.round_tail:k]) if k > self.round_tail else ()
        self.round_tail = k
        out.append((ALL, Round(k, r, cands, tail)))
        if self.me in cands:
            self._round_auction(k, r, out)

    def _on_result(self, res: Result, out) -> None:
        rd = self.round
        if (rd is None or res.k != rd.k or res.r != rd.r or res.auctioneer not in rd.auctioneers
                or res.auctioneer in rd.results):
            return  # not for the round in progress (or a copy)
        if res.award and not (type(res.award[0]) is Award and res.award[0].k == rd.k + 1):
            return  # malformed: the auctioneer's award is entry k + 1 of the round
        rd.results[res.auctioneer] = res
        if len(rd.results) == len(rd.auctioneers):
            self._close_round(rd, out)

    def _priority(self, rd: RoundInProgress) -> list[int]:
        a = sorted(rd.auctioneers)
        if self.cfg.auctioneer == ROUND_ROBIN:
            # rotated by the log position, not the round's number: a round a
            # pause cut short, or a new leader, must not shift the order
            i = rd.k % len(a)
            return a[i:] + a[:i]
        cost = self.view.cost
        return sorted(a, key=lambda j: (cost[j], j))

    def _close_round(self, rd: RoundInProgress, out) -> None:
        """Every result is in: keep the awards that commute, log them, and
        start the next round."""
        view = self.view
        changed: set[int] = set()        # the robots the awards kept so far change
        kept = []
        for j in self._priority(rd):
            res = rd.results[j]
            if not res.award:
                view.mark_asleep(j)      # it passed: it passes until things change round it
                continue
            a = res.award[0]
            if changed and (view.participants(a.vertex) | {j}) & changed:
                continue                 # an input of it changed before it: held again later
            changed.add(a.winner)
            if a.loser >= 0:
                changed.add(a.loser)
            kept.append(a)
        self.round = None
        k = rd.k
        for a in kept:
            k += 1
            self._learn((a._replace(k=k),), out)
        self.stats["auctions"] += len(kept)
        self.stats["rounds"] += 1
        self._start_round(k, out)

    # -- an auctioneer of the round ---------------------------------------------
    def _on_round(self, msg: Round, out) -> None:
        if self.me in msg.auctioneers and self.me != self._leader():
            self._round_auction(msg.k, msg.r, out)

    def _leader(self) -> int:
        return self.members[0]

    def _round_auction(self, k: int, r: int, out) -> None:
        """My auction of round r, on the log at k (Algorithms 1-3)."""
        v = self._choose(k)
        if v is None:
            self.stats["passes"] += 1
            self._send_result(Result(k, r, self.me, ()), out)
            return
        view = self.view
        bids = {self.me: self._bid(k, v)}
        ask = []
        for j in sorted(view.participants(v) - {self.me}):
            if not self.alive[j]:
                continue
            b = view_bid(view, j, k, v)
            if b is None:
                ask.append(j)
            else:
                bids[j] = b
        self.auction = AuctionInProgress(k, v, set(ask), bids)
        self.my_round = (k, r)
        if not ask:
            self._round_award(out)
            return
        for j in ask:   # (they have the log at k from the Round, or will hold this for it)
            out.append((j, Announce(k, self.me, v, ())))
        self.stats["announces"] += len(ask)

    def _on_round_bid(self, bid: Bid, out) -> None:
        a = self.auction
        if a is None or bid.k != a.k or bid.vertex != a.vertex or bid.bidder not in a.waiting:
            return
        a.waiting.discard(bid.bidder)
        a.bids[bid.bidder] = bid
        if not a.waiting:
            self._round_award(out)

    def _round_award(self, out) -> None:
        a = self.auction
        self.auction = None
        k, r = self.my_round
        self.my_round = None
        self._send_result(Result(k, r, self.me, (self._winner(a),)), out)

    def _send_result(self, res: Result, out) -> None:
        # (the leader's own result, too, as a step of its own: a round that
        # it closes starts the next, which must not nest in this one)
        out.append((self._leader(), res))
