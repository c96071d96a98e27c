"""The improvement phase (beyond the paper): chains of transfers.

Once the paper's auction has gone to sleep, the most loaded robot r0 looks,
in its view, for a chain of neighbouring robots r0 -> r1 -> ... -> rm where
each hands a piece of its area to the next and the last one is light enough
to take it.  A piece is one boundary vertex, plus, when that vertex is a cut
vertex of the giver's set, whatever hangs from it (away from the giver's
start).  Robots in between gain a piece and give one, so mostly only r0's
load drops and rm's rises.  Each hand-over keeps both areas connected (the
giver keeps its start's side, the taker touches the piece) and every start
stays in its own tree.

This is load balancing by transfers along augmenting paths, as in diffusion
and flow-based partition refinement (e.g. the "chains of moves" of
Kernighan-Lin style refinement and Cybenko's diffusive load balancing),
restricted here to moves that keep each robot's region connected.

The chain comes from the view, with costs estimated from the view; the
exact costs come from the view too where a robot's area and the piece it
gains are plain vertices (``plain_quote``), else the robot quotes them from
its own tree, and the chain is carried out only if r0 ends below its old
cost and nobody else ends above it or climbs to it.  That strictly lowers
(max cost, number of robots at the max), so the phase ends.
"""
from __future__ import annotations

import heapq
from collections import ChainMap, deque

from stc.ring import joined_round
from stc.tree import GraphTables

from .view import OwnershipView

Transfer = tuple[tuple[int, ...], int, int]  # (piece: vertex first, giver, taker)


class Option:
    """A piece robot r could hand to robot s, with its estimated effects:
    vertex ``v`` and what hangs from it (``order[lo:hi]`` ranges of r's
    depth-first order), made into a tuple only when a chain uses it.

    ``gain`` (what s's cost grows by) and ``saving`` (what r's drops by) are
    given in cells and kept in each robot's time (issue 16): times ``pace``,
    (s's pace, r's pace); ``cells`` keeps the two in cells."""

    __slots__ = ("v", "parts", "order", "size", "gain", "saving", "cells", "_piece")

    def __init__(self, v, parts, order, size, gain, saving, piece=None, pace=(1, 1)):
        self.v, self.parts, self.order = v, parts, order
        self.size, self.gain, self.saving = size, gain * pace[0], saving * pace[1]
        self.cells = (gain, saving)
        self._piece = piece

    @property
    def piece(self) -> tuple[int, ...]:
        if self._piece is None:
            order = self.order
            self._piece = (self.v, *(x for lo, hi in self.parts for x in order[lo:hi]))
        return self._piece


class SearchCache:
    """What the chain search keeps from one search to the next, kept exact by
    the view (``OwnershipView.watchers``): the pieces each robot could hand
    over (until an award touches it or its neighbours), what is known of each
    boundary vertex (until it or its ring changes hands), and the searches
    that found nothing (until a robot they went through changes)."""

    def __init__(self, view: OwnershipView, watch: bool = True):
        self.ring = view.t.ring
        self.reset()
        if watch:   # (a cache for one call needs no watching)
            view.watchers.append(self)

    def reset(self) -> None:
        self.boundary: dict[int, dict] = {}      # robot -> options(), by ``full``
        self.vx: dict[int, tuple] = {}           # vertex -> (facing, alone)
        self.no_chain: dict[tuple, dict[int, int]] = {}  # sources -> versions seen

    def sharing(self, misses: dict) -> "SearchCache":
        """A cache for searches with some robots left out (``find_chains``'
        ``alive``): the pieces and vertices are this one's, kept exact with
        it; it reads what found nothing from this one, and keeps what it
        finds nothing for in ``misses``.  Both are guesses here (with fewer
        robots the bulk move may pick another neighbour; a miss held for the
        robots left out then): fit for asking ahead, whose guesses change no
        plan, not for the phase's own searches.  The view does not watch it."""
        other = SearchCache.__new__(SearchCache)
        other.ring = self.ring
        other.boundary, other.vx = self.boundary, self.vx
        other.no_chain = ChainMap(misses, self.no_chain)
        return other

    def moved(self, v: int, touched) -> None:
        # what options() knows of a vertex depends on who owns it and the
        # ring round it (a symmetric relation): forget it for v and its ring
        vx = self.vx
        if vx:
            vx.pop(v, None)
            for w in self.ring[v]:
                if w >= 0:
                    vx.pop(w, None)
        for r in touched:
            self.boundary.pop(r, None)  # which of its vertices touch whom changed


def options(view: OwnershipView, r: int, max_piece: int = 64, full: bool = True,
            cache: SearchCache | None = None) -> dict[int, list[Option]]:
    """For each robot s next to r (in order), the pieces (of at most
    ``max_piece`` vertices) r could hand to s, smallest first (cached until an award
    touches r or its neighbours).  Sizes and leaf-cost sums come from prefix
    sums over r's depth-first order, so no piece is built to be sorted.

    ``full=False`` gives only the vertices that pass the ring test (single
    vertices r can surely give up): they need no search of r's set."""
    cache = cache or SearchCache(view, watch=False)
    hit = cache.boundary.get(r)
    if hit is None:
        hit = cache.boundary[r] = {}
    got = hit.get(full)
    if got is not None:
        return got
    t, owner, nbr, ring = view.t, view.owner, view.t.nbr, view.t.ring
    root = view.roots[r]
    leaf = t.leaf_min
    pace = view.pace
    cut = None  # r's cut vertices, found only if a vertex fails the quick ring test
    out: dict[int, list[Option]] = {}
    # r's vertices that face another robot: next to an assigned vertex of
    # r's neighbour set
    inner = {u for y in view.frontier[r] if owner[y] >= 0 for u in nbr[y]
             if u >= 0 and owner[u] == r}
    vx = cache.vx   # per vertex, kept until v or its ring changes hands
    for v in sorted(inner):
        if v == root:
            continue
        e = vx.get(v)
        if e is None:
            first = _facing(t, owner, v, r)
            alone = None
            if first and joined_round(owner, ring[v], r):  # not a cut vertex: it goes alone
                alone = [(s, Option(v, (), (), 1, c, leaf[v], pace=(pace[s], pace[r])))
                         for s, c in first.items()]
            e = vx[v] = (first, alone)
        first, alone = e
        if not first:
            continue
        if alone is not None:
            for s, o in alone:
                out.setdefault(s, []).append(o)
            continue
        if not full:
            continue
        if cut is None:
            cut = view.cut_info(r, with_prefix=True)
        cuts, order, prefix = cut
        parts = cuts.get(v, ())
        size = 1 + sum(hi - lo for lo, hi in parts)
        if size > max_piece:
            continue
        rest = sum(prefix[hi] - prefix[lo] for lo, hi in parts)
        saving = leaf[v] + rest
        for s, c in first.items():
            out.setdefault(s, []).append(Option(v, parts, order, size, c + rest, saving,
                                                pace=(pace[s], pace[r])))
    for opts in out.values():
        opts.sort(key=lambda o: (o.size, o.gain - o.saving, o.v))
    out = {s: out[s] for s in sorted(out)}   # robots in order: searches depend on it
    hit[full] = out
    return out


def _facing(t: GraphTables, owner: list[int], v: int, r: int) -> dict[int, int]:
    """Each robot other than r that v (r's) faces -> v's cheapest leaf cost
    hanging from that robot's side."""
    row, cv = t.nbr[v], t.cost[v]
    first: dict[int, int] = {}
    for d in range(4):
        u = row[d]
        if u >= 0:
            o = owner[u]
            if o >= 0 and o != r:
                c = cv[1 << d]
                if c < first.get(o, c + 1):
                    first[o] = c
    return first


def find_chains(view: OwnershipView, sources: int | list[int], alive: list[bool], *,
                max_chains: int = 1, max_piece: int = 64, width: int = 3,
                cache: SearchCache | None = None) -> list[list[Transfer]]:
    """Candidate chains from r0 (or from any of several robots at the top
    cost, searched at once), fewest vertices moved first, from the view.

    Each hand-over is a piece: a boundary vertex of the giver, with whatever
    of the giver's set hangs from it (nothing, unless it is a cut vertex, or
    unless the piece the giver gains joins the sides of that cut vertex).
    The search is A* over hand-overs (robot, giver), a hand-over costing the
    vertices it moves, so a robot can be passed through with whichever
    incoming piece lets it pass one on.  It only continues through a robot
    whose estimated cost, after gaining a piece and giving the next, stays
    below the top (or does not grow), and a chain ends at a robot that can
    take its piece and stay below.  The first search takes the smallest
    valid piece per neighbour; if it finds nothing, a second one tells
    hand-overs apart by the vertex handed over and tries ``width`` of them.
    """
    cost = view.cost
    sources = [sources] if isinstance(sources, int) else sorted(sources)
    r0 = sources[0]
    cache_key = tuple(sources)
    # A search that found nothing finds nothing again until a robot it went
    # through changes.
    cache = cache or SearchCache(view, watch=False)
    miss = cache.no_chain.get(cache_key)
    if miss is not None and all(view.version[r] == v for r, v in miss.items()):
        return []
    top = cost[r0]
    # First a bulk move, when r0 is far above a neighbour: a layer of r0's
    # area along the border with its lightest neighbour, about half the
    # difference (one step of diffusion), moves a lot at once.
    bulk_chain = []
    low = min((s for s in view.borders[r0] if alive[s]), key=lambda s: (cost[s], s), default=None)
    if low is not None and (top - cost[low]) * 4 > top:
        # (in cells: r0 loses them at its pace, low gains them at its own)
        piece = peel(view, r0, low, (top - cost[low]) // (view.pace[r0] + view.pace[low]),
                     max_piece)
        if len(piece) > 1:
            bulk_chain = [[(piece, r0, low)]]
    # A*: a hand-over moves one vertex at least, so the robot hops to the
    # nearest robot light enough to end a chain bound what is still to move.
    hops = _hops_to_light(view, top, alive)
    # One piece per neighbour first; only if that finds nothing, a few
    # (which vertex a robot gains decides what it can pass on).
    for w in (1, width):
        found, came, done = _search(view, sources, alive, top, hops, max_chains, max_piece, w,
                                    cache)
        if found or w >= width:
            break
    if not found and not bulk_chain:
        seen = {x[0] for x in done} | {x[0] for x in came}
        cache.no_chain[cache_key] = {r: view.version[r] for r in seen}
    chains = bulk_chain
    for state in found:
        chain = []
        x = state
        while came[x][0] is not None:
            prev, o, _ = came[x]
            chain.append((o.piece, x[1], x[0]))
            x = prev
        chains.append(chain[::-1])
    return chains


def _search(view: OwnershipView, sources: list[int], alive: list[bool], top: int,
            hops: dict[int, int], max_chains: int, max_piece: int, width: int,
            cache: SearchCache):
    """find_chains' A* over hand-overs, taking up to ``width`` of the
    smallest valid single vertices from each robot towards each neighbour."""
    t, owner, cost = view.t, view.owner, view.cost
    # state (robot, giver, first vertex gained) -> (previous state, option,
    # vertices moved).  The vertex is part of the state: which one r gains
    # decides what r can pass on (anchors, ring tests with it counted).
    came: dict[tuple[int, int, int], tuple[tuple | None, Option | None, int]] = {
        (r, -1, -1): (None, None, 0) for r in sources}
    done: set[tuple[int, int, int]] = set()
    heap = [(hops[r], 0, r, -1, -1) for r in sources if r in hops]
    heapq.heapify(heap)
    found: list[tuple[int, int, int]] = []
    while heap and len(found) < max_chains:
        _, neg, r, via, vin = heapq.heappop(heap)
        moved = -neg
        state = (r, via, vin)
        if state in done:
            continue
        done.add(state)
        prev, opt_in, _ = came[state]
        if opt_in is not None:
            if cost[r] + opt_in.gain < top:
                found.append(state)  # an end: r takes the piece and stays below the top
                continue
            g_in, p_in = opt_in.gain, opt_in.piece
        else:
            g_in, p_in = 0, ()
        on_path = set()
        x = state
        while x is not None:
            on_path.add(x[0])
            x = came[x][0]
        # where the gained piece holds on to r's set: what r gives next must
        # leave it one of these
        anchors = {u for x in p_in for u in t.nbr[x] if u >= 0 and owner[u] == r}
        # The smallest valid pieces from r towards each neighbour s: first
        # among the vertices r surely can give up alone (a few of them), then
        # the vertices the gained piece frees, then among all.
        base = cost[r] + g_in

        def valid(opts: list[Option], want: int) -> list[Option]:
            got = []
            for o in opts:
                if o.size > max_piece:
                    break
                if p_in and _blocked(o, anchors):
                    continue
                after = base - o.saving
                if opt_in is None or after < top or after <= cost[r]:
                    got.append(o)
                    if len(got) == want:
                        break
            return got

        quick, every = options(view, r, max_piece, full=False, cache=cache), None
        for s in sorted(view.borders[r]):
            if s in on_path or not alive[s] or (width == 1 and (s, r, -1) in done):
                continue
            h = hops.get(s)
            if h is None:
                continue   # no robot light enough beyond s
            picks = valid(quick.get(s, ()), width)
            if not picks:
                if every is None:
                    every = options(view, r, max_piece, cache=cache)
                opts = every.get(s, ())
                pick = _with_gain(view, r, s, opts, p_in, anchors, base, top) if p_in else None
                if pick is None:
                    picks = valid(opts, 1)
                    if not picks and p_in:
                        pick = _carry(quick.get(s, ()), opt_in, anchors, max_piece,
                                      (view.pace[s], view.pace[r]))
                if pick is not None:
                    picks = [pick]
            for pick in picks:
                key = (s, r, pick.v if width > 1 else -1)  # width 1: one state per hand-over
                if key in done:
                    continue
                g = moved + pick.size
                old = came.get(key)
                if old is None or g < old[2]:
                    came[key] = (state, pick, g)
                    # among equal estimates the deeper state first: far fewer states
                    heapq.heappush(heap, (g + h, -g, *key))
    return found, came, done


def _hops_to_light(view: OwnershipView, top: int, alive: list[bool]) -> dict[int, int]:
    """Robot -> fewest robot-to-robot steps (along shared borders) to a live
    robot that could take one more vertex and stay below ``top``."""
    cost, borders, pace = view.cost, view.borders, view.pace
    least = view.t.min_leaf
    hops = {r: 0 for r in range(len(cost)) if alive[r] and cost[r] + least * pace[r] < top}
    queue = deque(hops)
    while queue:
        r = queue.popleft()
        d = hops[r] + 1
        for s in borders[r]:
            if s not in hops and alive[s]:
                hops[s] = d
                queue.append(s)
    return hops


def _with_gain(view: OwnershipView, r: int, s: int, opts: list[Option], p_in: tuple[int, ...],
               anchors: set[int], base: int, top: int) -> Option | None:
    """A vertex that is a cut vertex of r's set now may not be once r holds
    the piece it gains: the piece (connected) joins whatever it touches, so
    v goes alone when the piece touches every part hanging from v and the
    rest of r's set as well."""
    if len(anchors) < 2:
        return None   # it must touch a hanging part and the rest
    leaf, cost, pace = view.t.leaf_min, view.cost[r], view.pace
    pos = None
    for o in opts:
        if o.size == 1 or len(o.parts) >= len(anchors):
            continue
        after = base - leaf[o.v] * pace[r]
        if after >= top and after > cost:
            continue
        if pos is None:
            pos = view.discovery(r)
        idx = [pos[u] for u in anchors if u != o.v]
        if all(any(lo <= i < hi for i in idx) for lo, hi in o.parts) and any(
                not any(lo <= i < hi for lo, hi in o.parts) for i in idx):
            return Option(o.v, (), (), 1, _facing(view.t, view.owner, o.v, r)[s], leaf[o.v],
                          pace=(pace[s], pace[r]))
    return None


def _carry(opts: list[Option], opt_in: Option, anchors: set[int], max_piece: int,
           pace: tuple[int, int] = (1, 1)) -> Option | None:
    """When every single vertex r could pass on holds the piece it gains,
    r can pass that piece on with it: r ends one vertex lighter, and the
    next robot takes both (they touch: the piece hangs from the vertex).
    ``pace``: the next robot's and r's."""
    p_in = opt_in.piece
    g_in, s_in = opt_in.cells
    for o in opts:
        if o.size + len(p_in) > max_piece:
            break
        if _blocked(o, anchors):
            g, sv = o.cells
            return Option(o.v, (), (), o.size + len(p_in), g + s_in, sv + g_in,
                          piece=(*o.piece, *p_in), pace=pace)
    return None


def _blocked(o: Option, anchors: set[int]) -> bool:
    """Would giving ``o`` cut off the piece held at ``anchors``?"""
    return len(anchors) <= o.size and (anchors <= set(o.piece) if o.size > 1 else o.v in anchors)


def peel(view: OwnershipView, r: int, s: int, budget: int, max_piece: int) -> tuple[int, ...]:
    """A piece of r's area for its neighbour s: r's vertices in breadth-first
    layers from the border with s, while their leaf costs stay within
    ``budget``.  Each one taken must pass the ring test with those before it
    counted as s's, so r stays connected (and s too: each touches s's side)."""
    t, owner = view.t, view.owner
    nbr, ring, leaf = t.nbr, t.ring, t.leaf_min
    root = view.roots[r]
    seeds = sorted(y for y in view.frontier[s] if owner[y] == r)
    queue, queued = deque(seeds), set(seeds)
    taken: list[int] = []
    spent = 0
    try:
        while queue and len(taken) < max_piece:
            x = queue.popleft()
            if x == root or spent + leaf[x] > budget or not joined_round(owner, ring[x], r):
                continue
            owner[x] = s  # for the next ring tests only: put back below
            taken.append(x)
            spent += leaf[x]
            for u in nbr[x]:
                if u >= 0 and owner[u] == r and u not in queued:
                    queued.add(u)
                    queue.append(u)
    finally:
        for x in taken:
            owner[x] = r
    return tuple(taken)


def roles(chain: list[Transfer]) -> dict[int, tuple[tuple[int, ...], tuple[int, ...]]]:
    """robot -> (piece it gains, piece it gives); () for none."""
    out: dict[int, tuple[tuple[int, ...], tuple[int, ...]]] = {}
    for piece, giver, taker in chain:
        g0, _ = out.get(giver, ((), ()))
        out[giver] = (g0, piece)
        _, l0 = out.get(taker, ((), ()))
        out[taker] = (piece, l0)
    return out


def plain_quote(view: OwnershipView, r: int, gains: tuple[int, ...], gives: tuple[int, ...]
                ) -> tuple[bool, int, int] | None:
    """Robot r's quote (ok, cost after gaining, cost after giving too) from
    the view alone, when that is exact: r's area and the piece it gains are
    plain vertices (their cost does not depend on their edges), so every
    tree on them costs the sum of its vertices' costs, and whether r can take
    and give the pieces is a question of connectivity, which the view
    answers.  None when only r's tree can tell."""
    t = view.t
    plain, cost, pace = t.plain, t.cost, view.pace[r]
    area = view.members[r]
    if not all(plain[v] for v in area) or not all(plain[v] for v in gains):
        return None
    bad = (False, -1, -1)
    if gains:
        if any(v in area for v in gains) or gains[0] not in view.frontier[r]:
            return bad
        area = area | set(gains)
        if not _connected(t, area, view.roots[r]):
            return bad
    gained = view.cost[r] + pace * sum(cost[v][0] for v in gains)
    if not gives:
        return True, gained, gained
    if view.roots[r] in gives or any(v not in area for v in gives):
        return bad
    if not _connected(t, area.difference(gives), view.roots[r]):
        return bad
    return True, gained, gained - pace * sum(cost[v][0] for v in gives)


def _connected(t: GraphTables, area: set[int], root: int) -> bool:
    """Is ``area`` connected in G_s (the start in it)?"""
    seen = {root}
    stack = [root]
    nbr = t.nbr
    while stack:
        for u in nbr[stack.pop()]:
            if u in area and u not in seen:
                seen.add(u)
                stack.append(u)
    return len(seen) == len(area)


def find_moves(view: OwnershipView, alive: list[bool], *, max_moves: int = 8,
               max_piece: int = 64, cache: SearchCache | None = None) -> list[list[Transfer]]:
    """Pairwise moves, when no chain helps the most loaded robot: a robot
    hands a piece to a lighter neighbour that stays below the giver's cost.
    Each such move lowers the sum of squared costs without raising the max,
    so loads diffuse towards the light robots (Cybenko's diffusion), and
    the areas round the most loaded robot change shape until a chain opens.
    Best estimated gain first."""
    cost = view.cost
    cands = []
    cache = cache or SearchCache(view, watch=False)
    for r in range(len(cost)):
        if not alive[r]:
            continue
        for s, opts in options(view, r, cache=cache).items():
            if not alive[s] or cost[s] >= cost[r]:
                continue
            best = None
            for o in opts:
                if o.size > max_piece:
                    break
                if cost[s] + o.gain >= cost[r]:
                    continue
                benefit = (cost[r] ** 2 + cost[s] ** 2
                           - (cost[r] - o.saving) ** 2 - (cost[s] + o.gain) ** 2)
                if benefit <= 0:
                    continue
                key = (-benefit, o.size, o.v)
                if best is None or key < best[0]:
                    best = (key, o.piece)
            if best is not None:
                cands.append((best[0], r, s, best[1]))
    cands.sort()
    return [[(piece, r, s)] for _, r, s, piece in cands[:max_moves]]


class Geodesic:
    """Distances from one vertex along G_s with diagonal steps (length sqrt 2
    for a diagonal, 1 for a side), found lazily by Dijkstra's algorithm:
    round in open space, bent round obstacles.  The regrowth grows each
    robot's area in order of this distance from its start."""

    DIAG = 2 ** 0.5

    def __init__(self, t: GraphTables, source: int):
        self.nbr = t.nbr
        self.dist: dict[int, float] = {}
        self.best = {source: 0.0}
        self.heap = [(0.0, source)]

    def _steps(self, v: int):
        nbr = self.nbr
        row = nbr[v]
        for d in range(4):
            u = row[d]
            if u < 0:
                continue
            yield u, 1.0
            w = nbr[u][(d + 1) % 4]           # diagonal via the side d first
            if w < 0:
                u2 = row[(d + 1) % 4]         # or via the other side
                w = nbr[u2][d] if u2 >= 0 else -1
            if w >= 0:
                yield w, self.DIAG
        # the diagonal reached only through the other side first
        for d in range(4):
            u = row[(d + 1) % 4]
            if u >= 0 and row[d] < 0:
                w = nbr[u][d]
                if w >= 0:
                    yield w, self.DIAG

    def __call__(self, y: int) -> float:
        dist = self.dist
        got = dist.get(y)
        if got is not None:
            return got
        heap, best = self.heap, self.best
        while heap:
            d, v = heapq.heappop(heap)
            if v in dist:
                continue
            dist[v] = d
            for u, w in self._steps(v):
                nd = d + w
                if u not in dist and nd < best.get(u, float("inf")):
                    best[u] = nd
                    heapq.heappush(heap, (nd, u))
            if v == y:
                return d
        dist[y] = float("inf")
        return dist[y]
