"""STC circumnavigation: one robot's spanning tree -> a closed coverage path.

Each vertex contributes a ring of its four corner sub-cells (TL, TR, BR, BL);
each tree edge splices two rings (it drops the two ring edges along the
shared border and adds the two crossing edges).  The result is one cycle
around the tree that passes every corner once: on mega cells that are wholly
free, a Hamiltonian cycle (Gabriely and Rimon, 2002).  Corners that are
blocked, or belong to the other half of a diagonal mega cell, are skipped;
where the two cells on either side of a skipped corner are not neighbours the
robot takes the shortest way between them through its own cells.  That is the
only source of repeated cells, and it keeps every move between 4-neighbours,
inside the robot's own vertices and off obstacles.
"""
from __future__ import annotations

from .graph import CORNER_DC, CORNER_DR, CROSSINGS, StcGraph
from .walk import ClosedWalk

Cell = tuple[int, int]


def tour_cycle(g: StcGraph, mask: dict[int, int], start_vertex: int, start_cell: Cell) -> list[Cell]:
    """The real cells of the spliced ring cycle, in order, from ``start_cell``."""
    verts = sorted(mask)
    idx = {v: i for i, v in enumerate(verts)}
    n = 4 * len(verts)
    # adj[node] = [next, prev] around the ring, clockwise.
    adj = [[0, 0] for _ in range(n)]
    for i in range(len(verts)):
        b = 4 * i
        for c in range(4):
            adj[b + c][0] = b + (c + 1) % 4
            adj[b + c][1] = b + (c - 1) % 4
    nbr = g.nbr

    def replace(a: int, old: int, new: int) -> None:
        slot = adj[a]
        slot[0 if slot[0] == old else 1] = new

    for v in verts:
        m = mask[v]
        for d in range(4):
            if not m >> d & 1:
                continue
            u = int(nbr[v, d])
            if v > u:
                continue  # each edge once
            bv, bu = 4 * idx[v], 4 * idx[u]
            (a1, t1), (a2, t2) = CROSSINGS[d]
            # ring edges along the shared border: v's side d and u's side OPP[d]
            va, vb = bv + a1, bv + a2
            ua, ub = bu + t1, bu + t2
            # v: a1-a2 ring edge becomes a1-t1 and a2-t2 crossings
            replace(va, vb, ua)
            replace(vb, va, ub)
            replace(ua, ub, va)
            replace(ub, ua, vb)

    mega = g.mega
    cells_mask = g.cells

    def cell(node: int) -> Cell | None:
        v = verts[node >> 2]
        c = node & 3
        if not int(cells_mask[v]) >> c & 1:
            return None
        return (2 * int(mega[v, 0]) + CORNER_DR[c], 2 * int(mega[v, 1]) + CORNER_DC[c])

    sr, sc = start_cell
    R, C = int(mega[start_vertex, 0]), int(mega[start_vertex, 1])
    corner = [(CORNER_DR[k], CORNER_DC[k]) for k in range(4)].index((sr - 2 * R, sc - 2 * C))
    first = 4 * idx[start_vertex] + corner
    out = [start_cell]
    prev, cur = first, adj[first][0]
    while cur != first:
        x = cell(cur)
        if x is not None:
            out.append(x)
        nxt = adj[cur][0] if adj[cur][0] != prev else adj[cur][1]
        prev, cur = cur, nxt
    return out


def coverage_walk(g: StcGraph, mask: dict[int, int], start_vertex: int,
                  start_cell: Cell) -> ClosedWalk:
    """The closed tour of the tree ``mask`` from ``start_cell``, as a walk
    that can still be shortened (beyond the paper, ``stc.walk``)."""
    return ClosedWalk(tour_cycle(g, mask, start_vertex, start_cell))


def coverage_path(g: StcGraph, mask: dict[int, int], start_vertex: int, start_cell: Cell,
                  lead_in: list[Cell] | None = None, shorten: bool = False) -> list[Cell]:
    """The robot's path: ``lead_in`` (cells walked before reaching its own
    vertices, when its start cell lies in another robot's vertex), then the
    closed tour of its tree from ``start_cell``.  The final move back to the
    start is not listed (plan format).  ``shorten`` (beyond the paper) cuts
    the tour's detours where a reordering of its cells allows."""
    walk = coverage_walk(g, mask, start_vertex, start_cell)
    if shorten:
        walk.shorten()
    return list(lead_in or []) + walk.cells()


__all__ = ["coverage_path", "coverage_walk", "tour_cycle"]
