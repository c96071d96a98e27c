"""Lower bounds on the makespan that depend on where the robots start.

The paper's LB (free cells / robots) ignores the starts.  But in an STC-style
plan every robot owns a connected set of vertices holding its start, the sets
are disjoint, and its closed tour visits each of its cells, so its path has at
least as many steps as it has cells, and an even number of them (a closed walk
on the grid).  Where a few vertices C cut off a part K of the map, the only
robots that can cover K and C are the ones starting in K and the owners of C's
vertices (a robot from outside must cross C to reach K), so

    makespan >= (cells of K and C) / (robots starting in K + |C|).

``CutBound`` tries every cut of one or two vertices (the cut vertices of G
and of G minus each vertex, ``stc.cuts``).  The cut structure
depends on the map alone, so it is found once and then scored for many sets
of starts.  The bound holds for any planner whose robots own disjoint
connected areas, the paper's A-STC included.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .cuts import cut_vertices
from .graph import StcGraph


def _steps(cells: float) -> int:
    """The fewest steps of a closed tour over ``cells`` cells: one cell is a
    path of 1, more make a closed walk on the grid, whose length is even."""
    k = math.ceil(cells - 1e-9)
    return k if k <= 1 else k + k % 2


@dataclass(frozen=True)
class Bound:
    makespan: int     # no plan with disjoint connected areas does better
    cut: tuple        # the cut's vertices as plan.json names ((): none, LB over the robots)
    cells: int        # cells of the part and the cut
    robots: int       # robots that can cover them


def _scan(nbr: list[list[int]], owner: list[int], reach: list[int]):
    """Depth-first searches of the vertices with ``owner`` 0 (the reached part
    minus any skipped vertex), one per component: the order, each
    component's range of it, and for each cut vertex b the ranges of the
    parts b cuts off, with its component's range.  The first child subtree
    of a search's root is not listed: it is the rest of the component."""
    order: list[int] = []
    comps, cuts = [], []
    seen: set[int] = set()
    for s in reach:
        if owner[s] != 0 or s in seen:
            continue
        c_cuts, c_order = cut_vertices(set(), nbr, owner, 0, s)
        lo = len(order)
        order += c_order
        seen.update(c_order)
        comps.append((lo, len(order)))
        for b, parts in c_cuts.items():
            cuts.append((b, [(lo + p, lo + q) for p, q in parts], (lo, len(order))))
    return order, comps, cuts


class CutBound:
    """The makespan bound from one- and two-vertex cuts of G_s's part that the
    starts reach (``reach``: its vertices).  A part of G - {a, b} counts only
    if it touches both a and b; a part that touches one of them alone is cut
    off by that one, which bounds it at least as well."""

    def __init__(self, g: StcGraph, reach: list[int]):
        self.g = g
        weight = {v: bin(int(g.cells[v])).count("1") for v in reach}
        self.total = sum(weight.values())
        # per search (of G, then of G minus each vertex a): its order and parts
        self.scans: list[tuple[list[int], list[tuple[int, tuple, list[tuple[int, int, int]]]]]] = []
        lists = [[int(u) for u in g.nbr[v]] for v in range(g.size)]
        owner = [-1] * g.size
        for v in reach:
            owner[v] = 0
        for a in [-1, *reach]:
            if a >= 0:
                owner[a] = -1
            order, comps, cuts = _scan(lists, owner, reach)
            if a >= 0:
                owner[a] = 0
            self.scans.append((order, _pieces(a, order, comps, cuts, weight, lists)))

    def bound(self, roots: list[int]) -> Bound:
        n = len(roots)
        best = Bound(_steps(self.total / n), (), self.total, n)
        rootset = set(roots)
        for order, pieces in self.scans:
            k = np.zeros(len(order) + 1, dtype=np.int64)
            k[1:] = np.cumsum([v in rootset for v in order])
            for cells, cut, ranges in pieces:
                robots = min(sum(sgn * int(k[q] - k[p]) for p, q, sgn in ranges) + len(cut), n)
                m = _steps(cells / robots)
                if m > best.makespan:
                    best = Bound(m, tuple(self.g.name(x) for x in cut), cells, robots)
        return best


def _pieces(a: int, order: list[int], comps, cuts, weight: dict[int, int], nbr: list[list[int]]):
    """The parts one search found, as (cells of part and cut, cut, signed
    ranges of the order whose starts count): with no vertex skipped
    (``a`` = -1), each component and each part a cut vertex b cuts off;
    with a skipped, each part of G - {a, b} that touches a."""
    w = np.zeros(len(order) + 1, dtype=np.int64)
    w[1:] = np.cumsum([weight[v] for v in order])
    touch = np.zeros(len(order) + 1, dtype=np.int64)  # a's neighbours
    if a >= 0:
        near_a = set(nbr[a])
        touch[1:] = np.cumsum([v in near_a for v in order])
    pos = {v: i for i, v in enumerate(order)}
    # the starts may reach several components: each is covered by its own robots
    out = [] if a >= 0 else [(int(w[q] - w[p]), (), [(p, q, 1)]) for p, q in comps]
    for b, parts, (lo, hi) in cuts:
        cut = (a, b) if a >= 0 else (b,)
        wc = sum(weight[x] for x in cut)
        ib = pos[b]
        rest = [(lo, hi, 1), (ib, ib + 1, -1)] + [(p, q, -1) for p, q in parts]
        for ranges in [[(p, q, 1)] for p, q in parts] + [rest]:
            cells = sum(sgn * int(w[q] - w[p]) for p, q, sgn in ranges)
            near = sum(sgn * int(touch[q] - touch[p]) for p, q, sgn in ranges)
            if cells > 0 and (a < 0 or near > 0):
                out.append((cells + wc, cut, ranges))
    return out


def reachable_vertices(g: StcGraph, roots: list[int]) -> list[int]:
    """Vertices joined to a root, in the order they are found."""
    seen = set(roots)
    out = list(dict.fromkeys(roots))
    i = 0
    while i < len(out):
        for u in g.nbr[out[i]]:
            u = int(u)
            if u >= 0 and u not in seen:
                seen.add(u)
                out.append(u)
        i += 1
    return out


def start_bound(g: StcGraph, roots: list[int]) -> Bound:
    """The cut bound for one set of root vertices."""
    return CutBound(g, reachable_vertices(g, roots)).bound(roots)
