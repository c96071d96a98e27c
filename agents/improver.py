"""The improvement phase (beyond the paper): chains of transfers.

Once the paper's auction has gone to sleep, the most loaded robot r0 looks,
in its view, for a chain of neighbouring robots r0 -> r1 -> ... -> rm where
each hands one boundary vertex to the next and the last one is light enough
to take one more.  Every robot in between gains one vertex and loses one, so
only r0's load drops and rm's rises.  Each hand-over keeps both trees
connected (the vertex given away is never a cut vertex of the giver's set,
nor its start vertex) and every start stays in its own tree.

This is load balancing by transfers along augmenting paths, as in diffusion
and flow-based partition refinement (e.g. the "chains of moves" of
Kernighan-Lin style refinement and Cybenko's diffusive load balancing),
restricted here to moves that keep each robot's region connected.

The chain comes from the view, with costs estimated from the view; the
robots on it then quote their exact costs from their own trees, and the
chain is carried out only if r0 ends below its old cost and nobody else ends
above it or climbs to it.  That strictly lowers (max cost, number of robots
at the max), so the phase ends.
"""
from __future__ import annotations

from collections import deque

from stc.tree import GraphTables

from .view import OwnershipView

Transfer = tuple[int, int, int]  # (vertex, giver, taker)


def _gain_bound(t: GraphTables, owner: list[int], v: int, s: int) -> int:
    """A lower bound on what v adds to robot s's cost (its cheapest leaf cost)."""
    cv = t.cost[v]
    return min(cv[1 << d] for d, u in enumerate(t.nbr[v]) if u >= 0 and owner[u] == s)


def _saving(t: GraphTables, v: int) -> int:
    """What giving v away saves, at least (its cheapest cost as a leaf)."""
    return min(t.cost[v][1 << d] for d in range(4))


def boundary(view: OwnershipView, r: int) -> dict[int, list[int]]:
    """Robot r's vertices that touch another robot, by that robot (cached
    until an award touches r or its neighbours)."""
    hit = view._boundary.get(r)
    if hit is not None:
        return hit[1]
    owner, nbr = view.owner, view.t.nbr
    out: dict[int, list[int]] = {}
    for v in sorted(view.members[r]):
        for u in nbr[v]:
            if u >= 0:
                s = owner[u]
                if s >= 0 and s != r:
                    lst = out.setdefault(s, [])
                    if not lst or lst[-1] != v:
                        lst.append(v)
    view._boundary[r] = (view.version[r], out)
    return out


def find_chains(view: OwnershipView, r0: int, alive: list[bool], *, max_len: int = 8,
                max_chains: int = 6) -> list[list[Transfer]]:
    """Candidate chains from r0, shortest first, from the view alone."""
    t, owner, cost, roots = view.t, view.owner, view.cost, view.roots
    top = cost[r0]
    parent: dict[int, tuple[int, int] | None] = {r0: None}  # robot -> (giver, vertex)
    depth = {r0: 0}
    q = deque([r0])
    found: list[tuple[int, int, int]] = []   # (length, end cost, end robot)
    while q and len(found) < max_chains:
        r = q.popleft()
        if depth[r] >= max_len:
            continue
        came = parent[r]
        bnd = boundary(view, r)
        for s in sorted(bnd):
            if s in parent or not alive[s]:
                continue
            best = None
            for v in bnd[s]:
                if v == roots[r] or not view.removable(v):
                    continue
                if came is not None and not _still_attached(t, owner, came[1], r, v):
                    continue
                key = (_gain_bound(t, owner, v, s) - _saving(t, v), v)
                if best is None or key < best[0]:
                    best = (key, v)
            if best is None:
                continue
            v = best[1]
            parent[s] = (r, v)
            depth[s] = depth[r] + 1
            if cost[s] + _gain_bound(t, owner, v, s) < top:
                found.append((depth[s], cost[s], s))
                if len(found) >= max_chains:
                    break
            q.append(s)
    chains = []
    for _, _, s in sorted(found):
        chain = []
        x = s
        while parent[x] is not None:
            giver, v = parent[x]
            chain.append((v, giver, x))
            x = giver
        chains.append(chain[::-1])
    return chains


def _still_attached(t: GraphTables, owner: list[int], gained: int, r: int, give: int) -> bool:
    """After r gains ``gained``, giving away ``give`` must not strand it: the
    gained vertex needs another neighbour in r's set."""
    return any(u >= 0 and u != give and owner[u] == r for u in t.nbr[gained])


def roles(chain: list[Transfer]) -> dict[int, tuple[int, int]]:
    """robot -> (vertex it gains or -1, vertex it gives or -1)."""
    out: dict[int, tuple[int, int]] = {}
    for v, giver, taker in chain:
        g0, _ = out.get(giver, (-1, -1))
        out[giver] = (g0, v)
        _, l0 = out.get(taker, (-1, -1))
        out[taker] = (v, l0)
    return out
