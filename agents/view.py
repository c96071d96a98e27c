"""An agent's replicated view of the auction: who owns which vertex, each
robot's estimated cost C_p, and the log of awards that produced them.

The view is a pure function of the award log, so every agent that has applied
the same prefix holds the same view.  ``apply`` is idempotent by award number,
which lets agents that run in one process share one view (an optimisation of
the in-memory runtime that cannot change any result).

Besides ownership it keeps, incrementally, what lets the turn holder tell
that another robot is surely asleep without asking it (``surely_asleep``):
each robot's vertex set, its count of unassigned neighbours, and which robots
border which.
"""
from __future__ import annotations

import numpy as np

from protocol.messages import Award, Entry, Release, Reset
from stc.cuts import cut_vertices
from stc.ring import joined_round
from stc.tree import GraphTables


class OwnershipView:
    """``pace`` (issue 16, ``stc.speeds``): each robot's ticks per cell, so
    that a vertex's Fig. 3 cost c is c x pace[r] in robot r's cost (all 1
    without speeds).  ``root_costs``: each robot's cost with its root alone
    (``root_costs`` below), in ticks too."""

    def __init__(self, t: GraphTables, roots: list[int], root_costs: list[int],
                 pace: list[int] | tuple[int, ...] | None = None):
        self.t = t
        self.roots = list(roots)
        self.root_costs = list(root_costs)
        self.pace = list(pace) if pace else [1] * len(roots)
        self.log: list[Entry] = []
        self.snapshot: tuple[list[int], list[int]] | None = None  # (owner, cost) at the Reset
        # robots that left (released), or were never in the problem (no root:
        # a re-planning that only some robots take part in)
        self.gone: set[int] = {r for r, v in enumerate(roots) if v < 0}
        self.restores = 0              # Restore entries so far
        # who else keeps state derived from ownership (the chain search's
        # cache, agents.improver.SearchCache): told of every vertex that
        # changes hands (``moved(v, robots it touched)``) and of every reset
        self.watchers: list = []
        # award numbers by robot (as winner or loser), and of the special
        # entries: lets an agent sharing this view skip the awards that do
        # not concern it without looking at each (agents.agent._learn)
        self.touching: list[list[int]] = [[] for _ in roots]
        self.specials: list[int] = []
        self._stamp = 0   # the versions' clock: never goes back, not even at a Reset
        self._init()

    def _init(self) -> None:
        """Every robot owns its start vertex alone."""
        for w in self.watchers:
            w.reset()
        t, roots = self.t, self.roots
        n_vertices = len(t.nbr)
        root_costs = self.root_costs
        self.owner: list[int] = [-1] * n_vertices
        n = len(roots)
        self.members: list[set[int]] = [set() for _ in range(n)]
        self.unassigned_pairs = [0] * n          # (own vertex, unassigned neighbour) pairs
        self.borders: list[dict[int, int]] = [dict() for _ in range(n)]  # robot -> edge count
        # each robot's neighbour set V*_{s,i} (Eq. 9): vertex outside its set
        # -> how many of its vertices touch it
        self.frontier: list[dict[int, int]] = [dict() for _ in range(n)]
        self.cost: list[int] = list(root_costs)
        # each robot's count of vertices that are not plain (whose cost
        # depends on their edges): while 0, every tree on its area costs the
        # sum of its vertices, and its bids follow from the view (view_bid)
        self.nonplain = [0] * n
        # positions (x + iy) of the assigned vertices, in the order assigned
        # (for Eq. 10's sums: see agents.auctioneer.PsuCache)
        self.assigned_z = np.empty(n_vertices, dtype=complex)
        self.n_assigned = 0
        self.unassigned = n_vertices
        # surely_asleep's answers, each with the move count when it was
        # given: it stands until the robot or one bordering it is touched
        # (a move stamps the robots it touches, instead of clearing every
        # neighbour's answer at each move: that was a tenth of the work)
        self._asleep: list[bool | None] = [None] * n
        self._asleep_at = [0] * n
        self._touched_at = [0] * n
        self._moves = 0
        # a stamp, new whenever a robot's vertex set changes (here too: a
        # version seen before a Reset or Restore never comes again, so what
        # is kept by version, agents.quotes, cannot be taken for current)
        self._stamp += 1
        self.version = [self._stamp] * n
        self._cuts: dict[int, tuple[int, set[int]]] = {}
        for robot, v in enumerate(roots):
            if robot in self.gone:
                self.cost[robot] = 0
            else:
                self._move(v, -1, robot)

    @property
    def seq(self) -> int:
        """Number of awards applied (the number of the last auction)."""
        return len(self.log)

    def apply(self, a: Entry) -> None:
        if a.k <= len(self.log):
            return  # already applied (shared view, or a duplicate)
        if a.k != len(self.log) + 1:
            raise ValueError(f"entry {a.k} applied out of order (view at {len(self.log)})")
        if type(a) is not Award:
            if type(a) is Release:
                self.release(a.robot)
            elif type(a) is Reset:
                self._reset()
            else:
                self._restore()
            self.log.append(a)
            self.specials.append(a.k)
            return
        self.touching[a.winner].append(a.k)
        if a.loser >= 0 and a.loser != a.winner:
            self.touching[a.loser].append(a.k)
        prev = self.owner[a.vertex]
        if prev != a.winner:
            self._move(a.vertex, prev, a.winner)
            for u in a.more:
                self._move(u, prev, a.winner)
        self.cost[a.winner] = a.winner_cost
        self._asleep[a.winner] = None
        if a.loser >= 0 and a.loser != a.winner:
            self.cost[a.loser] = a.loser_cost
        self.log.append(a)

    def release(self, r: int) -> None:
        """Robot r left: its vertices are unassigned again, and the plan from
        before a regrowth can no longer be restored."""
        self.gone.add(r)
        owned = bool(self.members[r]) or (self.snapshot is not None and r in self.snapshot[0])
        for v in sorted(self.members[r]):
            self._move(v, r, -1)
        self.cost[r] = 0
        if owned:   # (a robot that never joined, or left before, changes no plan)
            self.snapshot = None
        # keep Eq. 10's positions to the assigned vertices only
        assigned = [v for v, o in enumerate(self.owner) if o >= 0]
        pos = self.t.g.pos
        self.assigned_z[:len(assigned)] = pos[assigned, 0] + 1j * pos[assigned, 1]
        self.n_assigned = len(assigned)
        self.forget_sleep()

    def _reset(self) -> None:
        """Keep a copy, and release all but the roots."""
        self.snapshot = (list(self.owner), list(self.cost))
        self._init()
        self.forget_sleep()

    def _restore(self) -> None:
        """Back to the copy, which the first Restore keeps (the chains then
        start from the paper's plan, which may win again)."""
        owner, cost = self.snapshot
        self._init()
        for v, o in enumerate(owner):
            if o >= 0 and self.owner[v] != o:
                self._move(v, -1, o)
        self.cost = list(cost)
        self.restores += 1
        if self.restores > 1:
            self.snapshot = None  # used up: the choice is made
        self.forget_sleep()

    def _move(self, v: int, old: int, new: int) -> None:
        """Vertex v changes hands (-1: unassigned); keep the pair counts exact.

        Every process keeps this view of all robots (issue 17: with 100
        agent processes it is most of their work), so the counts are updated
        by their net change, inline: a pair (v, u) only changes when u's
        owner o is old or new, or in the pairs that count robots' borders
        and unassigned neighbours."""
        owner = self.owner
        frontier, borders, upairs = self.frontier, self.borders, self.unassigned_pairs
        fo = frontier[old] if old >= 0 else None
        fn = frontier[new] if new >= 0 else None
        bo = borders[old] if old >= 0 else None
        bn = borders[new] if new >= 0 else None
        touched = set()
        for u in self.t.nbr[v]:
            if u < 0:
                continue
            o = owner[u]
            if o >= 0:
                touched.add(o)
                if o == old:      # v leaves o's set: it is in o's neighbour set now
                    f = frontier[o]
                    f[v] = f.get(v, 0) + 1
                elif o == new:    # v joins o's set: one pair fewer
                    f = frontier[o]
                    c = f[v] - 1
                    if c:
                        f[v] = c
                    else:
                        del f[v]
                if bo is not None and old != o:   # the border pair (old, o) goes
                    b = borders[o]
                    c = bo[o] - 1
                    if c:
                        bo[o] = c
                        b[old] -= 1
                    else:
                        del bo[o]
                        del b[old]
                if bn is not None and new != o:   # ... and (new, o) comes
                    bn[o] = bn.get(o, 0) + 1
                    b = borders[o]
                    b[new] = b.get(new, 0) + 1
                if old < 0:
                    upairs[o] -= 1
                elif new < 0:
                    upairs[o] += 1
                if fo is not None and old != o:
                    c = fo[u] - 1
                    if c:
                        fo[u] = c
                    else:
                        del fo[u]
                if fn is not None and new != o:
                    fn[u] = fn.get(u, 0) + 1
            else:                 # u unassigned
                if fo is not None:
                    upairs[old] -= 1
                    c = fo[u] - 1
                    if c:
                        fo[u] = c
                    else:
                        del fo[u]
                if fn is not None:
                    upairs[new] += 1
                    fn[u] = fn.get(u, 0) + 1
        plain = self.t.plain[v]
        if old >= 0:
            self.members[old].discard(v)
            self._stamp += 1
            self.version[old] = self._stamp
            touched.add(old)
            if not plain:
                self.nonplain[old] -= 1
        else:
            self.unassigned -= 1
            self.assigned_z[self.n_assigned] = self.t.z[v]
            self.n_assigned += 1
        if new >= 0:
            self.members[new].add(v)
            self._stamp += 1
            self.version[new] = self._stamp
            touched.add(new)
            if not plain:
                self.nonplain[new] += 1
        else:
            self.unassigned += 1   # (release: the caller redoes Eq. 10's positions)
        owner[v] = new
        for w in self.watchers:
            w.moved(v, touched)
        # Whose sleep could this change?  The two owners, the owners of v's
        # neighbours, and every robot bordering the two owners (their costs
        # and tree shapes changed): stamped here, read by surely_asleep.
        self._moves = m = self._moves + 1
        at = self._touched_at
        for r in touched:
            at[r] = m

    def removable(self, y: int) -> bool:
        """Rule 2's filter: y is not a cut vertex of its owner's vertex set.
        Mostly the ring round y tells at once; else the owner's cut vertices
        are found (once per change of its set)."""
        p = self.owner[y]
        if joined_round(self.owner, self.t.ring[y], p):
            return True
        return y not in self.cut_info(p)[0]

    def cut_info(self, p: int, with_prefix: bool = False):
        """Robot p's cut vertices, each with the parts of p's set that hang
        from it (away from p's start), found once per change of p's set by
        Tarjan's depth-first search from p's start: ``(cuts, order)`` where a
        hanging part is ``order[lo:hi]``."""
        hit = self._cuts.get(p)
        if hit is None or hit[0] != self.version[p]:
            hit = [self.version[p], *cut_vertices(self.members[p], self.t.nbr, self.owner, p,
                                                   self.roots[p]), None, None]
            self._cuts[p] = hit
        if not with_prefix:
            return hit[1], hit[2]
        if hit[3] is None:  # leaf-cost sums along the order, for piece costs
            leaf, acc, pre = self.t.leaf_min, 0, [0]
            for x in hit[2]:
                acc += leaf[x]
                pre.append(acc)
            hit[3] = pre
        return hit[1], hit[2], hit[3]

    def discovery(self, p: int) -> dict[int, int]:
        """Vertex -> its index in ``cut_info(p)``'s order (a hanging part is
        a range of these)."""
        self.cut_info(p)
        hit = self._cuts[p]
        if hit[4] is None:
            hit[4] = {x: i for i, x in enumerate(hit[2])}
        return hit[4]

    # -- sleep without asking ----------------------------------------------
    def growing(self) -> bool:
        """Does any robot still have an unassigned neighbour?"""
        return any(c > 0 for c in self.unassigned_pairs)

    def forget_sleep(self) -> None:
        self._asleep = [None] * len(self._asleep)

    def mark_asleep(self, j: int) -> None:
        """Robot j has just passed: it passes again until something round it
        changes (which forgets this, as for the oracle's own answers)."""
        self._asleep[j] = True
        self._asleep_at[j] = self._moves

    def participants(self, v: int) -> set[int]:
        """Whom an auction of v involves: its owner and the owners of its
        neighbours (with the auctioneer, who is one of those)."""
        owner = self.owner
        out = {owner[u] for u in self.t.nbr[v] if u >= 0 and owner[u] >= 0}
        if owner[v] >= 0:
            out.add(owner[v])
        return out

    def surely_asleep(self, j: int, k: int, max_iter: int, alive: list[bool]) -> bool:
        """True only if robot j, holding the turn now, would pass.

        Rule 1 needs an unassigned neighbour.  Rule 2 needs a removable
        neighbour of a live owner p, not p's start, with C_p above j's cost
        with that vertex; j's cost with it is at least C_j plus the vertex's
        own leaf cost, which the view knows.  When neither can hold, j sleeps;
        otherwise only j can tell (its exact cost increment needs its tree).
        """
        cached = self._asleep[j]
        if cached is not None:
            # (a change of j's borders touches j itself)
            since, at = self._asleep_at[j], self._touched_at
            if at[j] <= since and all(at[b] <= since for b in self.borders[j]):
                return cached
        val = self._surely_asleep(j, k, max_iter, alive)
        # Only a "True" stays true as k grows (past maxIter Rule 2 stops).
        self._asleep[j] = val
        self._asleep_at[j] = self._moves
        return val

    def _surely_asleep(self, j: int, k: int, max_iter: int, alive: list[bool]) -> bool:
        if self.unassigned_pairs[j] > 0:
            return False
        if k >= max_iter and not self.growing():
            return True
        owner, cost, t, roots = self.owner, self.cost, self.t, self.roots
        mine = cost[j]
        for y in self.frontier[j]:   # all assigned here (no unassigned pairs)
            p = owner[y]
            if p < 0 or cost[p] <= mine or not alive[p] or y == roots[p]:
                continue
            cy = t.cost[y]
            lb = min(cy[1 << d] for d, u in enumerate(t.nbr[y]) if u >= 0 and owner[u] == j)
            if cost[p] > mine + lb * self.pace[j] and self.removable(y):
                return False
        return True


def root_costs(t: GraphTables, roots: list[int], travel, pace) -> list[int]:
    """Each robot's cost with its root alone: its pace times its travel
    (issue 15) and its root's Fig. 3 cost (0 for a robot with no root,
    vertex -1: not in this problem)."""
    n = len(roots)
    travel = travel or (0,) * n
    pace = pace or (1,) * n
    return [p * (t.cost[v][0] + o) if v >= 0 else 0 for v, o, p in zip(roots, travel, pace)]
