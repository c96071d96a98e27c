"""How an auctioneer picks the auction vertex v_a (section 3.1, Rules 1-3)."""
from __future__ import annotations

from collections import deque

import numpy as np

from protocol.messages import Award, Bid
from stc.ring import joined_round
from stc.tree import GraphTables, SpanningTree

from .view import OwnershipView


class PsuCache:
    """Eq. 10's P_su for the auctioneer's unassigned neighbour vertices.

    P_su(i, v) sums the distances from v to every vertex owned by another
    robot.  A sum is computed when v becomes a candidate (all assigned
    vertices, minus the auctioneer's own) and then moved along with the award
    log at the agent's own turns, so a turn costs O(candidates x new awards).
    Sums change only at the agent's own turns, from the log, so the values
    depend on the auction's history alone, never on message timing.
    """

    def __init__(self, pos: np.ndarray, me: int):
        self.pos = pos
        self.zpos = pos[:, 0] + 1j * pos[:, 1]
        self.me = me
        self.seq = 0
        self.vals: dict[int, float] = {}

    def values(self, cands: list[int], view: OwnershipView, own: list[int],
               keep=()) -> list[float]:
        """P_su of ``cands``; sums of ``keep`` (other candidates that may come
        back) stay cached."""
        me = self.me
        log = view.log
        if self.vals and self.seq < len(log):
            moved, signs = [], []
            for a in log[self.seq:]:
                if type(a) is not Award:
                    continue  # Reset/Restore/Release: not moves of one vertex
                before = a.loser >= 0 and a.loser != me
                after = a.winner != me
                if before != after:
                    for u in (a.vertex, *a.more):
                        moved.append(u)
                        signs.append(1.0 if after else -1.0)
            if moved:
                keys = list(self.vals)
                d = np.abs(self.zpos[keys][:, None] - self.zpos[moved][None, :])
                delta = d @ np.asarray(signs)
                for key, dv in zip(keys, delta.tolist()):
                    self.vals[key] += dv
        self.seq = len(log)
        want = set(cands)
        want.update(keep)
        for key in [k for k in self.vals if k not in want]:
            del self.vals[key]
        new = [c for c in cands if c not in self.vals]
        if new:
            # as complex numbers, |a - y| is one vectorised hypot
            zpos = view.assigned_z[:view.n_assigned]
            own_z = self.zpos[own]
            ys = self.zpos[new][:, None]
            total = np.abs(zpos[None, :] - ys).sum(axis=1)
            mine = np.abs(own_z[None, :] - ys).sum(axis=1)
            for key, a, b in zip(new, total.tolist(), mine.tolist()):
                self.vals[key] = a - b
        return [self.vals[c] for c in cands]


def removable(owner: list[int], t: GraphTables, y: int, p: int) -> bool:
    """Rule 2's filter: does the graph on Tr_p minus y stay connected?

    Only y's neighbours in Tr_p can be cut apart.  Mostly they are joined
    round y's eight surrounding vertices, which is checked first.  Otherwise
    one search grows from each of them, in turns, until all have met (yes)
    or one group runs out of vertices first (no): the work is bounded by the
    smaller side of a cut, not by the size of the tree.
    """
    nbr = t.nbr
    ny = nbr[y]
    nb = [u for u in ny if u >= 0 and owner[u] == p]
    if len(nb) <= 1:
        return True
    if joined_round(owner, t.ring[y], p):
        return True
    k = len(nb)
    group = list(range(k))          # union-find over the searches

    def find(i: int) -> int:
        while group[i] != i:
            group[i] = group[group[i]]
            i = group[i]
        return i

    label = {y: -1}
    queues = []
    for i, u in enumerate(nb):
        label[u] = i
        queues.append(deque([u]))
    groups = k
    while True:
        for i in range(k):
            q = queues[i]
            if not q:
                g = find(i)
                if all(not queues[j] for j in range(k) if find(j) == g):
                    return False  # this side is exhausted and met nobody
                continue
            x = q.popleft()
            for u in nbr[x]:
                if u < 0 or owner[u] != p:
                    continue
                j = label.get(u)
                if j is None:
                    label[u] = i
                    q.append(u)
                elif j >= 0:
                    a, b = find(i), find(j)
                    if a != b:
                        group[a] = b
                        groups -= 1
                        if groups == 1:
                            return True


def rule1_candidates(tree: SpanningTree, view: OwnershipView,
                     t: GraphTables) -> tuple[list[int], list[int]]:
    """Rule 1: unassigned neighbours, those with unchanged costs (V*_us)
    first.  Returns the candidates and the other unassigned neighbours."""
    owner = view.owner
    us, uc = [], []
    for y in tree.frontier:
        if owner[y] < 0:
            (uc if t.changed[y] else us).append(y)
    if us:
        return sorted(us), uc
    return sorted(uc), []


def choose_rule1(cands: list[int], psu: PsuCache, view: OwnershipView, own: list[int],
                 keep=()) -> int:
    """The candidate with maximum P_su (Eq. 10); ties go to the lowest vertex."""
    vals = psu.values(cands, view, own, keep)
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
            dx = Y[:, 0, None] - own_pos[None, :, 0]
            dy = Y[:, 1, None] - own_pos[None, :, 1]
            dist = np.sqrt(dx * dx + dy * dy).sum(axis=1)
            order = sorted(range(len(group)), key=lambda i: (dist[i], group[i]))
            group = [group[i] for i in order]
        for y in group:
            if view.removable(y):
                return y
    return None

def view_bid(view: OwnershipView, j: int, k: int, v: int) -> Bid | None:
    """Robot j's bid for v (Algorithm 3) from the view alone, when that is
    exact: v and all of j's area are plain vertices (Fig. 3: their cost does
    not depend on their edges), so any tree on j's area costs the sum of its
    vertices, C*_j = C_j + c(v), and losing v costs c(v) unless v is j's
    start or a cut vertex of j's set (then j bids infinity, as its tree
    would); c(v) in j's time (its pace, ``stc.speeds``).  None when only
    j's tree can tell: j must be asked."""
    t = view.t
    if not t.plain[v] or view.nonplain[j]:
        return None
    cj, cv = view.cost[j], t.cost[v][0] * view.pace[j]
    owner = view.owner[v]
    if owner == j:
        if v == view.roots[j] or not view.removable(v):
            return Bid(k, j, v, True, cj, -1)
        return Bid(k, j, v, False, cj, cj - cv)
    if v in view.frontier[j]:
        return Bid(k, j, v, False, cj + cv, -1)
    return Bid(k, j, v, False, 0, -1)


__all__ = ["PsuCache", "removable", "rule1_candidates", "choose_rule1", "choose_rule2", "view_bid"]
