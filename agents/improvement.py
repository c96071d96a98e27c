"""The agent's part in the improvement phase (beyond the paper): the
regrowth, the chains of transfers and the measuring, as a protocol.  The
searches themselves are ``agents.improver``'s, on the view.

The phase is held by the robot that found everyone asleep: it regrows every
tree (each is its root alone then) and searches the chains of transfers in
its view, asking for quotes only where the view cannot tell a robot's exact
cost.  It works in steps, a batch of vertices or one chain each, and sends
itself the next step, so what comes in meanwhile (a pause, a quote reply) is
answered in between.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from fractions import Fraction

from protocol.messages import (ALL, Award, Grow, Improve, Measure, Measured, Quote, QuoteReply,
                               Reset, Restore)
from stc.trajectory import coverage_walk
from stc.tree import SpanningTree
from stc.walk import ClosedWalk

from .improver import Geodesic, SearchCache, Transfer, find_chains, find_moves, plain_quote, roles
from .quotes import QuoteBook

MORE_CHAINS = 4   # chains to look for once the first one found was turned down
AHEAD = 4         # chains quoted ahead, through robots the chain waited on does not touch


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
    need: dict[int, tuple] = field(default_factory=dict)   # robot waited on -> its quote's key
    quotes: dict[int, QuoteReply] = field(default_factory=dict)


class ImprovementRole:
    """Mixin of ``Agent``: owns the improvement phase's state: the chain in
    progress, the trees from before the regrowth, the regrowth's heaps, the
    tally of measures, the search cache, and the log's stage (``regrown``,
    ``restored``)."""

    def _init_improvement(self) -> None:
        self.improving: _Improvement | None = None
        self.attempts = 0
        self.saved_tree: SpanningTree | None = None  # my tree before the regrowth
        self._walks: list[tuple[tuple, ClosedWalk]] = []  # (tree's mask, its tour)
        # regrowth, for each tree I grow: distances from its start, its frontier nearest first
        self.geos: dict[int, Geodesic] = {}
        self.grow_heaps: dict[int, list] = {}
        self.floor: int | None = None                # the lowest the top cost can go
        self.regrow_trees: dict[int, SpanningTree] | None = None  # every tree, when I regrow all
        self.measured: dict[int, Measured] | None = None  # the holder's tally
        self.regrown = False                          # a Reset is in the log
        self.restored = False                         # a Restore is in the log
        self._search_cache: SearchCache | None = None
        self.quote_book = QuoteBook()                # the holder's quotes (agents.quotes)

    @property
    def search_cache(self) -> SearchCache:
        """Made on first use: only the phase's holder searches."""
        if self._search_cache is None:
            self._search_cache = SearchCache(self.view)
        return self._search_cache

    def _stop_improving(self) -> None:
        """A pause: drop the chain or the tally in progress; the others'
        trees are theirs again (a regrowth resumes by turns)."""
        self.improving = None
        self.measured = None
        self.regrow_trees = None
        self.grow_heaps = {}
        self.quote_book.clear()

    def _forget_growth(self) -> None:
        """A robot left: its vertices are free, look at the frontiers anew."""
        self.grow_heaps = {}
        self.floor = None
        self.quote_book.clear()

    def _reset(self) -> None:
        """A Reset in my log: keep my tree, start again from my root."""
        self.regrown = True
        self.saved_tree = self.tree.copy()
        self.tree = self._new_tree(self.me)
        self.geos, self.grow_heaps = {}, {}
        self.quote_book.clear()   # (every tree is new)

    def _restore(self) -> None:
        """A Restore in my log: back to my tree from before the regrowth."""
        self.tree = self.saved_tree.copy()
        self.restored = True
        self.quote_book.clear()

    # -- chains of transfers (steps 2-3) ---------------------------------------
    def _most_loaded(self) -> int:
        cost = self.view.cost
        return max(self.members, key=lambda r: (cost[r], -r))

    def _hand_improve(self, k: int, out) -> None:
        """The next chain search, by me: a search needs the view alone,
        which I hold, so the phase's turn stays here (the robots on a chain
        whose cost the view cannot tell are asked for quotes).  Each search
        is a step of its own: I send it to myself, and answer what came in
        meanwhile first."""
        out.append((self.me, Improve(k, ())))

    def _top_floor(self) -> int:
        """No plan's top cost is below the average of the vertices' cheapest
        (leaf) costs: no vertex costs less in any tree (Fig. 3).  In time
        (issue 16): robot r's cost is pace_r (travel_r + L_r) <= T, so the
        cells L + travel add up to at most T x the sum of 1 / pace_r; with
        every pace 1, the average."""
        if self.floor is None:
            leaf = self.t.leaf_min
            total = sum(leaf[v] for v, o in enumerate(self.view.owner) if o >= 0)
            total += sum(self.travel[r] for r in self.members)
            rate = sum(Fraction(1, self.pace[r]) for r in self.members)
            self.floor = math.ceil(total / rate)
        return self.floor

    def _improve_turn(self, k: int, out) -> None:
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
        chains = find_chains(self.view, r0, self.alive, cache=self.search_cache)
        self.improving = _Improvement(k, chains, others, more=r0)
        self._try_next_chain(out)

    def _try_next_chain(self, out) -> None:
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
                # exact cost (plain vertices only), from the view; else the
                # one asked for already, if still good (agents.quotes); the
                # other robots on the chain are asked.
                imp.quotes, imp.need = {}, {}
                book, version = self.quote_book, self.view.version
                for r, (gains, gives) in rl.items():
                    q = (self._quote(gains, gives) if r == self.me else
                         plain_quote(self.view, r, gains, gives))
                    if q is not None:
                        imp.quotes[r] = QuoteReply(imp.k, r, imp.attempt, *q)
                        continue
                    key = (r, gains, gives)
                    got = book.lookup(key, version[r])
                    if got is not None and got[2] is not None:
                        imp.quotes[r] = got[2]
                        book.reused += 1
                    else:
                        imp.need[r] = key
                if not all(q.ok for q in imp.quotes.values()):
                    continue
                imp.chain = chain
                imp.waiting = set(imp.need)
                if not imp.waiting:
                    if self._carry_out(imp, out):
                        return
                    continue
                tail = self._tail()
                for r in sorted(imp.need):
                    if not self._ask(imp.need[r], tail, out):
                        book.joined += 1
                self._ask_ahead(imp, tail, out)
                return
            if imp.more is not None:
                # The search stops at its first chain (which nearly always
                # goes through); when the quotes turned it down, a few more.
                imp.chains = [c for c in find_chains(self.view, imp.more, self.alive,
                                                     max_chains=MORE_CHAINS,
                                                     cache=self.search_cache)
                              if c not in imp.tried]
                imp.more = None
                imp.late = True
                imp.next = 0
                continue
            if imp.sources:
                # the other robots at the top cost, searched from at once
                imp.chains = find_chains(self.view, imp.sources, self.alive,
                                         cache=self.search_cache)
                imp.more = imp.sources
                imp.late = False
                imp.sources = []
                imp.next = 0
                continue
            if imp.moves:
                break
            # No chain helps the top: let loads diffuse elsewhere instead.
            imp.moves = True
            imp.chains = find_moves(self.view, self.alive, cache=self.search_cache)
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

    def _ask(self, key: tuple, tail, out) -> bool:
        """Ask robot ``key[0]`` for this quote, unless an ask of it still good
        is in the book (answered, or on its way: waited for, not asked again;
        should it be lost, the stall costs what the loss of a new one would,
        a recovery).  Did it ask?"""
        r, gains, gives = key
        book, version = self.quote_book, self.view.version[r]
        if book.lookup(key, version) is not None:
            return False
        attempt = book.ask(key, version)
        out.append((r, Quote(self.applied, self.me, attempt, gains, gives, tail)))
        return True

    def _ask_ahead(self, imp: _Improvement, tail, out) -> list[list[Transfer]]:
        """While the chain's quotes are on their way, ask for those of the
        chains the next steps will likely try if it goes through: from the
        most loaded robots it does not touch, through none of its robots nor
        each other's, so their quotes stay good until then.  (Asking ahead
        for the search for more, tried if it is turned down, cut few hops
        for many quotes and searches.)  Returns the chains asked for."""
        if imp.moves or AHEAD == 0:
            return []
        view, cost, book = self.view, self.view.cost, self.quote_book
        ahead = []
        busy = set(roles(imp.chain))
        floor = self._top_floor()
        free = list(self.alive)
        for r in busy:
            free[r] = False
        cache = self.search_cache.sharing(book.misses)
        found = tried = 0
        for s in sorted(self.members, key=lambda r: (-cost[r], r)):
            if found >= AHEAD or tried >= 2 * AHEAD or cost[s] <= floor:
                break
            if not free[s]:
                continue
            tried += 1
            # The chain asked ahead from s before, while none of its robots
            # changed (its quotes are in the book): no search again.
            chain = book.ahead_from(s, view.version, free)
            if chain is None:
                chains = find_chains(view, s, free, cache=cache, width=1)
                if not chains:
                    continue
                chain = chains[0]
            rl = roles(chain)
            asks = []
            for r, (gains, gives) in rl.items():
                if r == self.me:
                    continue
                q = plain_quote(view, r, gains, gives)
                if q is None:
                    asks.append((r, gains, gives))
                elif not q[0]:
                    break
            else:
                found += 1
                ahead.append(chain)
                book.asked_ahead(s, chain, {r: view.version[r] for r in rl})
                for r in rl:
                    free[r] = False
                for key in asks:
                    self._ask(key, tail, out)
        return ahead

    def _on_quote_reply(self, q: QuoteReply, out) -> None:
        key = self.quote_book.answer(q)
        imp = self.improving
        if key is None or imp is None or imp.need.get(q.robot) != key \
                or q.robot not in imp.waiting:
            return
        # (only the phase's holder logs entries, and it logs none while it
        # waits, so the robot cannot have changed since the step joined this
        # ask; checked all the same, as a step does, should that ever change)
        if self.quote_book.lookup(key, self.view.version[q.robot]) is None:
            return
        imp.waiting.discard(q.robot)
        imp.quotes[q.robot] = q
        if imp.waiting:
            return
        if not self._carry_out(imp, out):
            self._try_next_chain(out)  # not an improvement: the next candidate

    def _carry_out(self, imp: _Improvement, out) -> bool:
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

    # -- regrowth (step 1) ---------------------------------------------------
    def _next_grower(self) -> int | None:
        """The cheapest robot that still has an unassigned neighbour."""
        pairs, cost = self.view.unassigned_pairs, self.view.cost
        best = min(((cost[r], r) for r in self.members if pairs[r] > 0), default=None)
        return None if best is None else best[1]

    def _grow_turn(self, k: int, out) -> None:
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

    def _regrow(self, k: int, trees: dict[int, SpanningTree], out,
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
    def _end(self, k: int, out) -> None:
        """Every robot is asleep: the paper's auction is over."""
        cost = self.view.cost
        if self.cfg.improve and max(cost[r] for r in self.members) > self._top_floor():
            # Improvement, step 1: regrow compact, balanced areas from the
            # starts (the paper's plan is kept to fall back on).  Every tree
            # is its start alone now, so I can grow them all as their owners
            # would, with no turn to pass round; each owner grows its own
            # from the awards (and checks the cost each one states).
            k = self._log_entry(Reset(k + 1), out)
            trees = {r: self._new_tree(r) for r in self.members}
            trees[self.me] = self.tree
            self.regrow_trees = trees
            self._grow_turn(k, out)
        else:
            self._done(k, out)

    def _improvement_over(self, k: int, out) -> None:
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
        # the paths' times, in ticks (issue 16): cells times my pace
        lead = len(self.cfg.roots[self.me].lead_in) + self.travel[self.me]
        pace = self.pace[self.me]
        return Measured(k, self.me, pace * (lead + self._walk(self.tree).length),
                        pace * (lead + self._walk(self.saved_tree).length))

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

    def _on_measured(self, m: Measured, out) -> None:
        if self.measured is None or m.k != self.view.seq or m.robot in self.measured:
            return
        self.measured[m.robot] = m
        if len(self.measured) == len(self.members):
            self._decide(m.k, out)

    def _decide(self, k: int, out) -> None:
        ms = self.measured.values()
        now = (max(m.now for m in ms), sum(m.now for m in ms))
        before = (max(m.before for m in ms), sum(m.before for m in ms))
        self.measured = None
        if not now < before:
            k = self._log_entry(Restore(k + 1), out)
            if self.view.snapshot is not None:
                # The regrown areas lost: the chains from the paper's own
                # partition instead (measured against it again).
                self._hand_improve(k, out)
                return
        self._done(k, out)

