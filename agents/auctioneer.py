"""How an auctioneer picks the auction vertex v_a (section 3.1, Rules 1-3)."""
from __future__ import annotations

from collections import deque

import numpy as np

from protocol.messages import Award
from stc.tree import GraphTables, SpanningTree

from .view import OwnershipView


class PsuCache:
    """Eq. 10's P_su for the auctioneer's unassigned neighbour vertices.

    P_su(i, v) sums the distances from v to every vertex owned by another
    robot.  Sums are computed once when v becomes a candidate and then moved
    along with the award log at the agent's own turns, so a turn costs
    O(candidates x new awards) instead of O(candidates x |G_s|).  They only
    change at the agent's own turns, from the log, so the values depend on
    the auction's history alone, never on message timing.
    """

    def __init__(self, pos: np.ndarray, me: int):
        self.pos = pos
        self.me = me
        self.seq = 0
        self.vals: dict[int, float] = {}

    def values(self, cands: list[int], view: OwnershipView) -> list[float]:
        me = self.me
        log = view.log
        if self.vals and self.seq < len(log):
            moved, signs = [], []
            for a in log[self.seq:]:
                before = a.loser >= 0 and a.loser != me
                after = a.winner != me
                if before != after:
                    moved.append(a.vertex)
                    signs.append(1.0 if after else -1.0)
            if moved:
                keys = list(self.vals)
                Y = self.pos[keys]
                U = self.pos[moved]
                d = np.sqrt(((Y[:, None, :] - U[None, :, :]) ** 2).sum(axis=2))
                delta = d @ np.asarray(signs)
                for key, dv in zip(keys, delta.tolist()):
                    self.vals[key] += dv
        self.seq = len(log)
        want = set(cands)
        for key in [k for k in self.vals if k not in want]:
            del self.vals[key]
        new = [c for c in cands if c not in self.vals]
        if new:
            own = view.owner_np
            P = self.pos[(own >= 0) & (own != me)]
            Y = self.pos[new]
            sums = np.sqrt(((Y[:, None, :] - P[None, :, :]) ** 2).sum(axis=2)).sum(axis=1)
            for key, s in zip(new, sums.tolist()):
                self.vals[key] = s
        return [self.vals[c] for c in cands]


def removable(owner: list[int], t: GraphTables, y: int, p: int) -> bool:
    """Rule 2's filter: does the graph on Tr_p minus y stay connected?

    Only y's neighbours in Tr_p can be cut apart, so search from one of them
    until the others are reached (usually a few steps away, round a corner).
    """
    nbr = t.nbr
    nb = [u for u in nbr[y] if u >= 0 and owner[u] == p]
    if len(nb) <= 1:
        return True
    targets = set(nb[1:])
    seen = {y, nb[0]}
    q = deque([nb[0]])
    while q:
        x = q.popleft()
        for u in nbr[x]:
            if u >= 0 and u not in seen and owner[u] == p:
                if u in targets:
                    targets.discard(u)
                    if not targets:
                        return True
                seen.add(u)
                q.append(u)
    return False


def rule1_candidates(tree: SpanningTree, view: OwnershipView, t: GraphTables) -> list[int]:
    """Rule 1: unassigned neighbours, those with unchanged costs (V*_us) first."""
    owner = view.owner
    us, uc = [], []
    for y in tree.frontier:
        if owner[y] < 0:
            (uc if t.changed[y] else us).append(y)
    return sorted(us or uc)


def choose_rule1(cands: list[int], psu: PsuCache, view: OwnershipView) -> int:
    """The candidate with maximum P_su (Eq. 10); ties go to the lowest vertex."""
    vals = psu.values(cands, view)
    best = max(range(len(cands)), key=lambda i: (vals[i], -cands[i]))
    return cands[best]


def choose_rule2(me: int, tree: SpanningTree, view: OwnershipView, t: GraphTables,
                 roots: list[int], pos: np.ndarray, alive: list[bool]) -> int | None:
    """Rules 2 and 3: an assigned neighbour to take over, or None (sleep).

    Candidates are neighbours owned by other robots whose removal keeps the
    owner's tree connected (another robot's start vertex is never a
    candidate: its owner would bid infinity).  P_sa is the owner's cost
    (Eq. 11); the auctioneer sleeps when no P_sa is above its own estimated
    length, which we read as its length with the vertex (C*_i, the cost
    behind its own bid), so that every auction it holds can move the vertex.  Ties go to the vertex nearest the auctioneer's tree (Eq. 12), then
    to the lowest vertex.
    """
    owner, cost = view.owner, view.cost
    mine = cost[me]
    by_cost: dict[int, list[int]] = {}
    for y in tree.frontier:
        p = owner[y]
        if p >= 0 and p != me and alive[p] and cost[p] > mine and y != roots[p]:
            # The auctioneer's own bid is 1/C*_i: when the owner's 1/C_p is not
            # below it the vertex cannot move to the auctioneer, and repeating
            # that auction would change nothing, forever (with the min-cost
            # policy the same robot would hold every turn).
            if cost[p] > tree.attach_option(y)[0]:
                by_cost.setdefault(cost[p], []).append(y)
    own_pos = None
    for c in sorted(by_cost, reverse=True):
        group = by_cost[c]
        if len(group) > 1:
            if own_pos is None:
                own_pos = pos[list(tree.mask)]
            Y = pos[group]
            dist = np.sqrt(((Y[:, None, :] - own_pos[None, :, :]) ** 2).sum(axis=2)).sum(axis=1)
            order = sorted(range(len(group)), key=lambda i: (dist[i], group[i]))
            group = [group[i] for i in order]
        for y in group:
            if removable(owner, t, y, owner[y]):
                return y
    return None

__all__ = ["PsuCache", "removable", "rule1_candidates", "choose_rule1", "choose_rule2", "Award"]
