"""A dead robot's work handed over in pieces (issue 16), and the takeover
baseline.

A robot's remaining path is already a good walk over the cells it still had
to cover: its STC tour goes round each mega cell in passes, so what is left
at any moment is a strip of half mega cells, which a new spanning tree over
them would walk with many repeats.  So the work left is handed over as
*pieces of that walk*: consecutive stretches, each walked by one survivor
after its own remaining path (from where that path ends, over the shortest
way).  Every survivor's load is its remaining path, plus the walk to a
piece, plus the piece; the pieces and who takes each are chosen so the
latest finish is earliest (a bisection on that finish, each stretch to the
survivor that can start it soonest and as long as it fits).  A taker walks
its stretch whichever way ends sooner: in at its first cell, or at its last
(a survivor whose path ends beside the far end of the walk starts there).
``takeover``
gives the whole walk to the one survivor that can start it soonest
(Hazon and Kaminka's robust MSTC: the next robot takes the dead one's
remaining path), the baseline the bench compares with.

Cells a dead robot stopped in, or may have driven into unheard before it
stopped (``blocked``), are obstacles for good: no piece and no walk goes
through them.  Steps are one cell each (every robot at the same speed), or,
for a mixed fleet, ticks (``pace``: each robot holds a cell for its pace).

Who prices the stretches: in a mission, the survivors (``auction``: a
sealed-bid re-auction, each bids its travel costs to the work, searched
from its own path in its own process: agents.handover_bids); else, or for
one that does not bid, this module from its own searches.  Either way the
prices are stc.detours's.
"""
from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from stc.detours import TABLE_ENTRIES, TABLE_MAX, UNREACHED, Offer, Taker, table_distances, walkable
from stc.entries import CellGraph, bfs_from, bfs_many
from stc.timing import Reservations, moves

Cell = tuple[int, int]
RELAYS = 12   # at most this many relays per hand-over (_relay)
SET_TAKERS = 8   # assign_sets: subsets of this many nearest survivors (2^8 of them)
# the other ways to share the walks out (hand_over's ``variants``), after the
# greedy from their starts: (from their ends, by subsets of takers)
SHARES = ((True, False), (False, True), (True, True))
SHIFT = True   # and each share with its last finisher's boundaries shifted (shift_boundaries)


@dataclass
class Handover:
    """Who walks which stretch of the work left."""
    pieces: dict[int, list[list[Cell]]]   # survivor -> the stretches it takes, in order
    starts: dict[int, int]                # survivor -> the step its extra work starts from
    obstacles: dict[Cell, int]            # dead robots' cells -> from step
    finish: int                           # the latest finish planned (steps)
    # relays of a survivor's own work: survivor -> the last step of its own
    # path it keeps (the rest, its tail, is a piece another survivor takes)
    cut: dict[int, int] = field(default_factory=dict)
    relayed: list[list[Cell]] = field(default_factory=list)   # those tails


def dead_obstacles(paths: dict[int, list[Cell]], dead: dict[int, int],
                   blocked: dict[Cell, int] | None = None) -> dict[Cell, int]:
    """Each dead robot's cell (where it stopped on its path), and the cells
    it may stand in past it (``blocked``) -> the step they are obstacles from."""
    obstacles = {paths[r][min(s, len(paths[r]) - 1)]: s for r, s in dead.items()}
    for x, s in (blocked or {}).items():
        obstacles.setdefault(x, s)
    return obstacles


def orphaned_walks(paths: dict[int, list[Cell]], now: int, dead: dict[int, int],
                   covered: set[Cell], obstacles: dict[Cell, int],
                   relayed: list[list[Cell]] = ()) -> list[list[Cell]]:
    """The dead robots' remaining walks, from their first cell nobody has
    covered to their last, split where they would step on an obstacle; and
    the tails survivors handed on before (``relayed``), where nobody is to
    cover them any more (their taker died, or refused them).  A cell is
    needed from one walk only: a piece a dead robot was given is also on the
    path of the one it came from (review: walked twice)."""
    later: set[Cell] = set()
    for r, p in paths.items():
        if r not in dead:
            later.update(p[now:])
    out = []
    claimed: set[Cell] = set()
    for rest in [paths[r][dead[r] + 1:] for r in sorted(dead)] + [list(w) for w in relayed]:
        need = [i for i, x in enumerate(rest) if x not in covered and x not in later
                and x not in obstacles and x not in claimed]
        if not need:
            continue
        claimed.update(rest[i] for i in need)
        walk = rest[need[0]:need[-1] + 1]
        piece: list[Cell] = []
        for x in walk:
            if x in obstacles:
                if piece:
                    out.append(piece)
                piece = []
            else:
                piece.append(x)
        if piece:
            out.append(piece)
    return [w for w in out if any(x not in covered and x not in later for x in w)]


def stranded_walks(cg: CellGraph, survivors: dict[int, list[Cell]], now: int,
                   since: dict[int, int], covered: set[Cell], claimed: set[Cell] | None = None,
                   pace: dict[int, int] | None = None) -> list[list[Cell]]:
    """The stretches of survivors' remaining paths that they can no longer
    reach on ``cg`` (the map less the dead robots' cells) and no survivor
    that can reach them has on its own path: each a run of its path on the
    far side, from its first cell nobody has covered to its last.  A
    survivor keeps its path up to step ``since[r]`` (the margin, or past a
    dead robot it bumps into): it goes its own way from there.  ``pace``:
    the paths are tick paths (the stretches without their waits).
    ``claimed``: cells already handed over (the stretches' are added to it)."""
    claimed = set() if claimed is None else claimed
    comp = np.full(len(cg), -1, dtype=np.int64)   # connected part of cg, by survivor

    def part(x: Cell) -> int:
        v = cg.of(x)
        if v < 0:
            return -1
        if comp[v] < 0:
            comp[bfs_from(cg.nbr, [v], [0]) >= 0] = v
        return int(comp[v])

    own = {r: part(p[_clear_from(p, since[r], cg)]) for r, p in survivors.items()}
    kept = {x for r, p in survivors.items() for x in p[now + 1:since[r] + 1]}
    kept.update(x for r, p in survivors.items() for x in p[since[r] + 1:]
                if part(x) == own[r] >= 0)
    out = []
    for r, p in survivors.items():
        if own[r] < 0:
            continue   # (it stands where a dead robot may: it takes nothing)
        run: list[Cell] = []
        for x in p[since[r] + 1:] + [None]:
            if x is not None and part(x) != own[r] and cg.of(x) >= 0:
                run.append(x)
                continue
            need = [i for i, y in enumerate(run) if y not in covered and y not in kept
                    and y not in claimed]
            if need:
                claimed.update(run[i] for i in need)
                w = run[need[0]:need[-1] + 1]
                out.append(_cells(w) if pace else w)
            run = []
    return out


@dataclass
class Tender:
    """A re-auction's call (``hand_over``'s ``auction``): the work's cells,
    the cells no one may walk through, how far a bid's travel costs reach,
    and each bidder's path from the first step it may leave it at (lo) to
    one past the last (hi + 1)."""
    cells: list[Cell]
    obstacles: dict[Cell, int]
    horizon: int
    takers: dict[int, tuple[list[Cell], int, int]]   # r -> (path[lo:hi + 2], lo, hi)
    number: int = 0   # the auction's (the auctioneer numbers each call)


# a re-auction's round: the call -> each bidder that answered -> its travel
# costs (stc.detours.travel_table: from each of the call's cells to each
# cell of its path, then to each of the cells)
Auction = Callable[[Tender], "dict[int, np.ndarray]"]
# a bid's travel costs reach 1.5 times the farthest bidder's approach to
# the work plus the work's extent (the rows and columns it spans), and this
# far more: on the office's and 100x100/60's failures the same hand-overs
# as with no horizon (with 1 times, 2 of the office's 9 end later)
HORIZON_SLACK = 0
BATCH_CELLS = 1 << 22   # at most this many distances searched at once (bfs_many)


def hand_over(free: np.ndarray, paths: dict[int, list[Cell]], now: int, dead: dict[int, int],
              covered: set[Cell], *, margin: int = 2, candidates: int = 24,
              whole: bool = False, blocked: dict[Cell, int] | None = None,
              relays: int = RELAYS, relayed: list[list[Cell]] = (),
              pace: dict[int, int] | None = None, reverse: bool = True,
              variants: bool = True, auction: Auction | None = None) -> Handover | None:
    """The pieces of the work left and who takes them, each walked as a
    detour from the step of its taker's path that makes the detour shortest;
    a survivor may take several, one after another.  ``whole``: the
    takeover baseline (the one survivor that can start soonest walks
    everything after its own path).  ``blocked``: more cells a dead robot
    may stand in (it drove on unheard), obstacles like its own -> from step.
    ``relays``: how many times the survivor that would finish last may hand
    the end of its work on (``_relay``); ``relayed``: tails handed on by
    earlier hand-overs (walked again where their taker did not).
    ``reverse``: a taker may walk its stretch backwards (False: each as the
    dead robot would have).  ``variants``: the walks are also shared out
    from their ends, and by subsets of the nearest takers, and the soonest
    kept (False: greedily, from their starts).

    ``pace``: a mixed fleet's ticks per cell, per robot (stc.speeds; none:
    1 each).  Then ``paths`` and every step here are in ticks, each path a
    *tick path* (its cells held ``pace`` ticks each, ``stc.speeds.tick_path``):
    a stretch of k cells costs its taker k times its pace, and it leaves its
    path only where it would move on.

    ``auction``: a sealed-bid re-auction among the SET_TAKERS survivors
    nearest to the work: each bids its travel costs to the work (its own
    search of the map from its path, up to a horizon: stc.detours), and
    every stretch it is offered below is priced from its bid, as this
    function would price it from its own searches.  A bidder that does not
    answer is priced here.  The relays of a survivor's own path after the
    shares are priced here."""
    obstacles = dead_obstacles(paths, dead, blocked)
    walks = orphaned_walks(paths, now, dead, covered, obstacles, relayed)
    paced = bool(pace) and max(pace.values()) > 1
    if paced:
        walks = [_cells(w) for w in walks]   # (a tick path holds each cell for ticks)
    q_of = (lambda r: pace.get(r, 1)) if paced else (lambda r: 1)
    alive = [r for r in paths if r not in dead]
    # A survivor whose path runs into a dead robot (planned when that one was
    # to move on) must leave it before: its new path starts at the latest
    # before the obstacle, even with no piece to take (a re-route).
    # One that reaches it within the margin cannot be told in time: it keeps
    # its path (it will bump into the dead robot; execution.check counts it).
    last_ok = {r: _last_clear(paths[r], now, obstacles) for r in alive}
    late = {r for r in alive if last_ok[r] < min(now + margin, len(paths[r]) - 1)}
    reroute = {r for r in alive if last_ok[r] < len(paths[r]) - 1} - late
    # ... but past that, it can be: if its path comes back into the dead's
    # cells later (it crosses where one may stand twice), re-route it there;
    # and it may take work from there (else a last survivor that is late
    # leaves all the dead's work undone: found by fuzzing 3 kills)
    passed: dict[int, int] = {}   # late survivor -> the step it is past the dead from
    for r in late:
        p = paths[r]
        k = min(now + margin, len(p) - 1)
        while k < len(p) - 1 and p[k] in obstacles:
            k += 1
        again = _last_clear(p, k, obstacles)
        if again < len(p) - 1:
            last_ok[r] = again
            reroute.add(r)
        if p[k] not in obstacles:
            last_ok[r] = again
            passed[r] = k
    alive = [r for r in alive if r not in late or r in passed]
    if not alive:
        return None
    end = {r: max(len(paths[r]) - 1, now) for r in alive}

    def reroutes_only() -> Handover | None:
        """No piece anyone can take: the re-routes alone (or nothing)."""
        if not reroute:
            return None
        return Handover({r: [] for r in reroute}, {r: last_ok[r] for r in reroute}, obstacles,
                        max(end.values()))

    cg = CellGraph(walkable(free, obstacles))
    # a survivor's own cells a dead robot cuts off from it (it stands in the
    # door between) are orphaned too, for one on their side to cover (found
    # by fuzzing: 81 cells left so, another survivor beside them)
    first = {r: max(min(now + margin, len(paths[r]) - 1), passed.get(r, 0)) for r in alive}
    claimed = {x for w in walks for x in w}
    walks += stranded_walks(cg, {r: paths[r] for r in alive}, now, first, covered, claimed,
                            pace=pace if paced else None)
    if not walks:
        return reroutes_only()
    # cells a dead robot cuts off (behind it in a door) nobody can cover:
    # the walks go on without them (from where each survivor can leave its
    # path: one past a dead robot it bumps into covers the far side)
    here = [paths[r][_clear_from(paths[r], first[r], cg)] for r in alive]
    here = [x for x in here if cg.of(x) >= 0]
    reach = bfs_from(cg.nbr, [cg.of(x) for x in here], [0] * len(here))
    walks = [w for w in _split(walks, lambda x: reach[cg.of(x)] >= 0) if w]
    if not walks:
        return reroutes_only()
    src = sorted({x for w in walks for x in w})
    d = bfs_from(cg.nbr, [cg.of(x) for x in src], [0] * len(src))

    indices: dict[int, np.ndarray] = {}

    def path_index(r: int) -> np.ndarray:
        """r's path as cell indices of cg (-1: a dead robot's cell)."""
        got = indices.get(r)
        if got is None:
            got = indices[r] = np.array([cg.of(x) for x in paths[r]], dtype=np.int64)
        return got

    def nearest(r: int, dist: np.ndarray) -> int:
        """The least of ``dist`` over r's path from where it may leave it."""
        ix = path_index(r)[first[r]:]
        ds = dist[ix[ix >= 0]]
        ds = ds[ds >= 0]
        return int(ds.min()) if len(ds) else UNREACHED

    near = sorted(alive, key=lambda r: (nearest(r, d) * q_of(r), r))
    # (a re-auction calls the nearest SET_TAKERS: on the office and
    # 100x100/60's failures the same plans as with 24)
    near = near[:max(1, SET_TAKERS if auction is not None and not whole else candidates)]
    bfs: dict[Cell, np.ndarray] = {}

    def dist_from(x: Cell) -> np.ndarray:
        got = bfs.get(x)
        if got is None:
            got = bfs[x] = bfs_from(cg.nbr, [cg.of(x)], [0])
        return got

    def back_to(r: int, at: int, b: Cell) -> int | None:
        """Steps from b back to r's path after step ``at``, less the step
        from p[at] to p[at + 1] it replaces (0 after its path's end)."""
        p = paths[r]
        if at + 1 >= len(p):
            return 0
        kb = int(dist_from(b)[cg.of(p[at + 1])])
        return (kb - 1) * q_of(r) if kb >= 0 else None

    def detour(r: int, a: Cell, b: Cell) -> tuple[int, int, int] | None:
        """(extra steps, the step after which r leaves its path, the part of
        the extra that is the way back) for a stretch a..b (each once: the
        bisections, the shares and the relays ask for the same ones)."""
        return taker(r).detour(a, b)

    # the re-auction: the nearest survivors bid their travel costs to the
    # work, which price their stretches from here on (``bid_dist``)
    bid_dist: dict[int, Callable[[Cell], np.ndarray]] = {}
    if auction is not None and not whole and near:
        cells = sorted({x for w in walks for x in w})
        spans = [max(x[k] for x in cells) - min(x[k] for x in cells) for k in (0, 1)]
        horizon = max(0, min(TABLE_MAX, (3 * (max(nearest(r, d) for r in near) + sum(spans)
                                              + 2)) // 2 + HORIZON_SLACK))
        tender = Tender(cells, obstacles, horizon,
                        {r: (paths[r][first[r]:last_ok[r] + 2], first[r], last_ok[r])
                         for r in near})
        # (a bid bigger than TABLE_ENTRIES is not called for: that work is
        # priced here, for everyone alike)
        fits = all(len(cells) * (len(p) + len(cells)) <= TABLE_ENTRIES
                   for p, _, _ in tender.takers.values())
        tables = auction(tender) if fits else {}
        answered = [r for r in near if r in tables and tables[r].shape ==
                    (len(cells), len(tender.takers[r][0]) + len(cells))]
        for r in answered:
            bid_dist[r] = table_distances(cg, cells, tender.takers[r][0], tables[r], dist_from)
        if answered and len(cells) * len(cg) <= BATCH_CELLS:
            # (the relays' distances from the work, searched here at once,
            # within the same horizon, not one search each)
            rows = bfs_many(cg.index, [cg.of(x) for x in cells], depth=horizon)
            bfs.update({x: rows[k] for k, x in enumerate(cells)})
        # (one that did not answer in time, or whose bid was not one, is
        # priced here, as without an auction: a slow survivor, on a loaded
        # machine, is not left out; a dead one not yet seen takes work, as
        # it would without, which goes on to another once it is seen)

    pricers: dict[int, Taker] = {}

    def taker(r: int) -> Taker:
        """r's prices (stc.detours), as it would bid them in a re-auction."""
        got = pricers.get(r)
        if got is None:
            lo, hi = first[r], last_ok[r]
            if whole:   # the takeover: from its path's end (or before a dead robot in it)
                got = Taker(cg, path_index(r)[hi:hi + 1], hi, hi, end[r], q_of(r), dist_from,
                            False)
            else:
                got = Taker(cg, path_index(r)[lo:hi + 2], lo, hi, end[r], q_of(r),
                            bid_dist.get(r, dist_from), reverse)
            pricers[r] = got
        return got

    def price(r: int, w: list[Cell], i: int, limit: int | None, u) -> Offer | None:
        """r's offer from w[i] under ``limit`` (None: no limit), after the
        stretches ``u`` it takes already (None: none)."""
        L = UNREACHED if limit is None else limit
        t = taker(r)
        return t.offer(w, i, L) if u is None else \
            t.offer_after(w, i, L, (u[0], u[1][-1][-1], u[2], u[3]))

    def assign(limit: int | None, walks: list[list[Cell]]):
        """Stretches of the walks to survivors, from the start of each walk:
        each the longest that keeps its taker's finish under ``limit`` (None:
        the one that finishes earliest).  A survivor may take several, each
        after the one before (then back to its path)."""
        used: dict[int, list] = {}     # r -> [at, pieces, finish, its way back]
        finish = max(end.values())
        for w in walks:
            i = 0
            while i < len(w):
                offers = {r: price(r, w, i, limit, used.get(r)) for r in near}
                best = None
                for r, o in offers.items():
                    if o is None:
                        continue
                    key = (-(o.j - i) if limit is not None else o.finish, o.finish, r)
                    if best is None or key < best[0]:
                        best = (key, r, o)
                if best is None:
                    return None
                _, r, o = best
                piece = w[i:o.j][::-1] if o.rev else w[i:o.j]
                if r in used:
                    used[r][1].append(piece)
                    used[r][2], used[r][3] = o.finish, o.back
                else:
                    used[r] = [o.at, [piece], o.finish, o.back]
                finish = max(finish, o.finish)
                i = o.j
        return {r: tuple(u) for r, u in used.items()}, finish

    def assign_sets(limit: int | None, walks: list[list[Cell]], takers: list[int]):
        """``assign`` by subsets: the furthest the walks can be covered, in
        order, by each subset of ``takers`` (one stretch each), each
        stretch the longest under ``limit`` for its taker."""
        if limit is None:
            return None
        flat = [(wi, k) for wi, w in enumerate(walks) for k in range(len(w))]
        n = len(flat)
        memo: dict = {}

        def stretch(i: int, r: int):
            key = (i, r)
            if key in memo:
                return memo[key]
            wi, k = flat[i]
            w = walks[wi]
            o = taker(r).offer(w, k, limit)
            got = None
            if o is not None:
                piece = w[k:o.j][::-1] if o.rev else w[k:o.j]
                got = (i + (o.j - k), (o.at, [piece], o.finish, o.back))
            memo[key] = got
            return got

        K = len(takers)
        best = {0: (0, {})}
        done = None
        for mask in range(1, 1 << K):
            top = None
            for t in range(K):
                if not mask >> t & 1:
                    continue
                prev = best.get(mask ^ (1 << t))
                if prev is None:
                    continue
                if prev[0] >= n:
                    if top is None or prev[0] > top[0] or len(prev[1]) < len(top[1]):
                        top = prev
                    continue
                got = stretch(prev[0], takers[t])
                if got is not None and (top is None or got[0] > top[0]):
                    top = (got[0], {**prev[1], takers[t]: got[1]})
            if top is not None:
                best[mask] = top
                if top[0] >= n:
                    fin = max([end[r] for r in end] + [u[2] for u in top[1].values()])
                    if done is None or fin < done[1]:
                        done = (top[1], fin)
        return done

    def bisection(walks: list[list[Cell]], sets: bool = False):
        """The assignment whose latest finish is least (a bisection on it)."""
        got = assign(None, walks)
        if got is None or whole:
            return got
        used, finish = got
        lo, hi = max(end[r] for r in near) if near else 0, finish
        lo = min(lo, hi)
        takers = near[:SET_TAKERS]
        while lo < hi:
            mid = (lo + hi) // 2
            got = assign_sets(mid, walks, takers) if sets else assign(mid, walks)
            if got is not None:
                # (a stretch's way back may end it past the limit: keep the
                # best plan seen, not the last)
                if got[1] <= finish:
                    used, finish = got
                hi = min(mid, got[1])
            else:
                lo = mid + 1
        return used, finish

    def stretch_cost(r: int, w: list[Cell], i: int, j: int):
        """(r's finish, the step it leaves its path after, its way back, the
        piece as walked) for stretch w[i:j] as its one piece, either way."""
        return taker(r).stretch_cost(w, i, j)

    def shift_boundaries(used: dict, finish: int, walks: list[list[Cell]]):
        """The stretch of the survivor that finishes last and the one beside
        it along the walk (each its taker's one piece) meet elsewhere, while
        that ends both sooner: the bisection's greedy sets each boundary from
        one side only (the office, a robot lost at 75 %: 2 steps sooner)."""
        used = dict(used)
        where: dict[Cell, tuple[int, int]] = {}
        for wi, w in enumerate(walks):
            for k, x in enumerate(w):
                where.setdefault(x, (wi, k))
        for _ in range(4 * len(used)):   # (each round ends the latest sooner, or stops)
            spans = []
            for r, (at, ps, fin, back) in used.items():
                if len(ps) != 1:
                    continue
                (wa, ka), (wb, kb) = where[ps[0][0]], where[ps[0][-1]]
                lo, hi = min(ka, kb), max(ka, kb) + 1
                # (a walk may pass a cell twice: the span must be the piece)
                if wa == wb and walks[wa][lo:hi] in (ps[0], ps[0][::-1]):
                    spans.append((wa, lo, hi, r))
            spans.sort()
            top = max(used, key=lambda r: (used[r][2], -r))
            if used[top][2] < finish:
                break   # (a survivor with no piece, or one of several, ends last)
            moved = None
            for (w1, i, j, ra), (w2, j2, k, rb) in zip(spans, spans[1:]):
                if w1 != w2 or j != j2 or top not in (ra, rb):
                    continue
                w = walks[w1]
                pair = max(used[ra][2], used[rb][2])
                for m in range(i + 1, k):
                    if m == j:
                        continue
                    ca, cb = stretch_cost(ra, w, i, m), stretch_cost(rb, w, m, k)
                    if ca is not None and cb is not None and max(ca[0], cb[0]) < pair:
                        pair, moved = max(ca[0], cb[0]), ((ra, ca), (rb, cb))
            if moved is None:
                break
            for r, (fin, at, back, piece) in moved:
                used[r] = (at, [piece], fin, back)
            finish = max([u[2] for u in used.values()] + list(end.values()))
        return used, finish

    def relayed_plan(used, finish, walks=None) -> Handover:
        """The plan after the relays; ``walks``: also with the boundaries
        shifted first, the sooner of the two (the relays are greedy too: from
        shifted boundaries they can end later)."""
        plan = relays_on(used, finish)
        if walks is not None and SHIFT:
            shifted = relays_on(*shift_boundaries(used, finish, walks))
            if shifted.finish < plan.finish:
                plan = shifted
        return plan

    def relays_on(used, finish) -> Handover:
        pieces = {r: list(ps) for r, (at, ps, _, _) in used.items()}
        starts = {r: at for r, (at, ps, _, _) in used.items()}
        backs = {r: back for r, (_, _, _, back) in used.items()}
        cut: dict[int, int] = {}
        tails: list[list[Cell]] = []
        if not whole and relays > 0:
            fin = {r: end[r] for r in alive}
            fin.update({r: f for r, (_, _, f, _) in used.items()})
            finish = _relay(paths, fin, pieces, starts, backs, cut, tails, first, end,
                            reroute | late, obstacles, cg, dist_from, detour, back_to, relays,
                            q_of if paced else None, nearest)
        for r in reroute - set(pieces):
            pieces[r], starts[r] = [], last_ok[r]
        return Handover(pieces, starts, obstacles, finish, cut, tails)

    got = bisection(walks)
    if got is None and bid_dist:
        # no share of the bids covers the work: a piece beyond every
        # bidder's horizon (fuzzed: the last survivor of 4, its way back
        # past it): priced here instead
        bid_dist.clear()
        pricers.clear()
        bfs.clear()   # (and the relays' searches within the horizon)
        got = bisection(walks)
    if got is None:   # (a piece no survivor can reach: the re-routes still go)
        return None if whole else reroutes_only()
    best = relayed_plan(*got, walks if not whole and variants else None)
    if not whole and variants:
        # the greedy shares the walks out from their starts; from their ends
        # it cuts them elsewhere, and by subsets of takers (``assign_sets``)
        # it finds shares the greedy misses: the soonest of the four is kept
        # (office and 100x100/60, failures at 25-75 %: up to 7 % sooner)
        back = [w[::-1] for w in walks[::-1]]
        for ends, sets in SHARES:
            if ends and not reverse:
                continue   # (each stretch walked as the dead robot would have)
            ws = back if ends else walks
            got = bisection(ws, sets)
            if got is not None:
                other = relayed_plan(*got, ws)
                if other.finish < best.finish:
                    best = other
    return best


def _relay(paths, fin, pieces, starts, backs, cut, tails, first, end, fixed, obstacles, cg,
           dist_from, detour, back_to, relays: int, q_of, nearest) -> int:
    """After the bisection: the survivor that would finish last hands the
    end of its work (L cells) to a survivor that takes nothing yet, as a
    detour of that one's path, when both then finish before the giver did:
    the end of its last piece when its path ends with its pieces, else the
    tail of its own path (it stops L steps sooner: ``cut``).  L is chosen so
    that the two finishes meet, the taker's detour estimated from its path's
    distance to the last cell given, then found exactly.  The bisection
    cannot share the work finer: each stretch goes to the survivor that
    starts it soonest, and nobody's own work moves.  Each survivor takes at
    most once; ``fixed`` (re-routed or late survivors) neither gives nor
    takes.  A survivor that already takes pieces may take the end too, as
    one more piece after its last (``backs``: each taker's way back from its
    last piece to its path).  ``q_of``: a mixed fleet's pace per robot (its
    paths are tick paths, ``hand_over``): what the giver saves is in its
    ticks, what the taker pays in its own.  Returns the latest finish."""
    for _ in range(relays):
        g = max(fin, key=lambda r: (fin[r], -r))
        if g in fixed:
            break
        qg = q_of(g) if q_of else 1
        if pieces.get(g) and starts[g] >= len(paths[g]) - 1:
            own = False   # its pieces end its path (its detour leaves after its end)
            w = pieces[g][-1]
            e, lo = len(w) - 1, 0
            saves = qg    # (ticks per cell of a piece it gives)
        else:
            own = True
            saves = 1     # (a tick per entry of its own timed path)
            w, e = paths[g], cut.get(g, end[g])
            lo = max(first[g], starts[g] + 1 if g in pieces else first[g])
            i = e
            while i > lo and w[i] not in obstacles:
                i -= 1
            lo = i   # (a tail holds no dead robot's cell)
        if e - lo < 2:
            break
        db = dist_from(w[e])

        def given(L: int) -> list[Cell]:
            """The last L entries of w, as the cells a taker walks."""
            got = list(w[e - L + 1:e + 1])
            return _cells(got) if q_of and own else got

        best = None
        for s in fin:
            if s == g or s in fixed:
                continue
            qs = q_of(s) if q_of else 1
            # what the taker pays per entry given: its pace per cell (an
            # entry of the giver's own tick path is 1/qg of a cell)
            per = qs / qg if own else qs
            if s in pieces:
                if pieces[s]:
                    got = _after_pieces(s, g, w, e, lo, fin, pieces, starts, backs, cg,
                                        dist_from, back_to, qs, saves, per, given)
                    if got is not None and (best is None or (got[0], s) < best[0]):
                        best = ((got[0], s), s, got[1], None, got[2], got[3])
                continue
            near = nearest(s, db)
            if near == UNREACHED:
                continue
            want = math.floor((fin[g] - fin[s] - 2 * near * qs) / (saves + per))
            if want < 2:
                continue
            L = min(want, e - lo)   # (the giver keeps one cell of a piece at least)
            piece = given(L)
            dt = detour(s, piece[0], piece[-1])
            if dt is None:
                continue
            new_s = fin[s] + dt[0] + len(piece) * qs
            m = max(fin[g] - L * saves, new_s)
            if m < fin[g] and (best is None or (m, s) < best[0]):
                best = ((m, s), s, L, dt, new_s, dt[2])
        if best is None:
            break
        _, s, L, dt, new_s, backs[s] = best
        piece = given(L)
        if dt is None:   # one more piece after the taker's last
            pieces[s].append(piece)
        else:
            pieces[s], starts[s] = [piece], dt[1]
        if own:
            tails.append(list(piece))
            cut[g] = e - L
            if g not in pieces:   # (it takes nothing: its path ends at its cut)
                pieces[g], starts[g] = [], e - L
        else:   # (a dead robot's cells: handed over again should s die)
            pieces[g][-1] = w[:e - L + 1]
        fin[g] -= L * saves
        fin[s] = new_s
    return max(fin.values())


def _after_pieces(s, g, w, e, lo, fin, pieces, starts, backs, cg, dist_from, back_to,
                  qs=1, saves=1, per=1, given=None):
    """Survivor s, which takes pieces, takes the end w[e - L + 1..e] of g's
    work too, walked after its last piece, then back to its path: (the two
    finishes' latest, L, s's new finish, its way back) for the best L, or
    None if no L lets both finish before g did.  The finish is exact for each L tried:
    the L that meets the two finishes by the distance to w[e], and a few
    round it (the distance to the stretch's first cell differs).  ``qs``,
    ``saves``, ``per``, ``given``: a mixed fleet's paces (``_relay``)."""
    d_last = dist_from(pieces[s][-1][-1])
    base = fin[s] - backs[s]
    k = int(d_last[cg.of(w[e])])
    back = back_to(s, starts[s], w[e])   # (from w[e], whatever L)
    if k < 0 or back is None:
        return None
    best = None
    want = math.floor((fin[g] - base - k * qs) / (saves + per))
    for L in sorted({want - 2, want, want + 2}):
        L = min(L, e - lo)
        if L < 2:
            continue
        piece = given(L) if given else w[e - L + 1:e + 1]
        k0 = int(d_last[cg.of(piece[0])])
        if k0 < 0:
            continue
        new_s = base + (k0 + len(piece)) * qs + back
        m = max(fin[g] - L * saves, new_s)
        if m < fin[g] and (best is None or m < best[0]):
            best = (m, L, new_s, back)
    return best



def _cells(walk: list[Cell]) -> list[Cell]:
    """The walk without its waits (a cell repeated at once)."""
    return [x for k, x in enumerate(walk) if k == 0 or walk[k - 1] != x]


def _split(walks: list[list[Cell]], keep) -> list[list[Cell]]:
    """The walks cut where ``keep`` says no (those cells dropped)."""
    out = []
    for w in walks:
        cur: list[Cell] = []
        for x in w:
            if keep(x):
                cur.append(x)
            elif cur:
                out.append(cur)
                cur = []
        if cur:
            out.append(cur)
    return out


def _clear_from(path: list[Cell], k: int, cg: CellGraph) -> int:
    """The first step from k on where the path is in a cell of cg (not
    where a dead robot may stand: one stepping back out of such a cell
    stands clear a step or two later); k if none."""
    for i in range(k, len(path)):
        if cg.of(path[i]) >= 0:
            return i
    return k


def _last_clear(path: list[Cell], now: int, obstacles: dict[Cell, int]) -> int:
    """The last step of ``path`` before it runs into a dead robot's cell
    (from ``now`` on; the whole path's last step if it never does), at
    least ``now`` (a robot already next to one can only stop there)."""
    for i in range(max(1, now + 1), len(path)):
        if path[i] in obstacles:
            return max(now, i - 1) if now < len(path) else len(path) - 1
    return len(path) - 1


class NoWay(RuntimeError):
    """A robot's new path cannot be timed (``robot``: which)."""

    def __init__(self, robot: int, msg: str):
        super().__init__(msg)
        self.robot = robot


REORDERS = 3   # timed_paths: a robot that finds no way is timed first, this many times


def timed_paths(ho: Handover, free: np.ndarray, paths: dict[int, list[Cell]],
                dead: dict[int, int], pace: dict[int, int] | None = None,
                skipped: list[Cell] | None = None) -> dict[int, list[Cell]]:
    """Each survivor that takes a piece: its whole new timed path (its path
    up to where it leaves it, the way to the piece, the piece, the way back
    and the rest of its path), clear of every other robot's timed path and
    of the dead.  ``pace``: tick paths of a mixed fleet (``hand_over``):
    each new cell is held the robot's pace at least.  The movers are timed
    in the order they leave their paths; one that finds no way is timed
    first and all again (a robot timed before it parked for good in the way
    into a dead end it had to enter: found by fuzzing), up to ``REORDERS``
    times, then NoWay.  ``skipped``: a cell a robot still finds no timed way
    to is left out and put there, not an error (the mission's last resort)."""
    cg = CellGraph(walkable(free, ho.obstacles))
    first = sorted(ho.pieces, key=lambda r: (ho.starts[r], r))
    order = list(first)
    for k in range(REORDERS + 1):
        try:
            return _timed_in_order(cg, ho, paths, dead, pace, order, None)
        except NoWay as e:
            if k == REORDERS or e.robot not in order or order[0] == e.robot:
                if skipped is None:
                    raise
                break
            order.remove(e.robot)
            order.insert(0, e.robot)
    # (the last resort: in the first order and the last, the fewer cells left)
    best = None
    for o in ([first, order] if order != first else [first]):
        left: list[Cell] = []
        try:
            got = _timed_in_order(cg, ho, paths, dead, pace, o, left)
        except NoWay:
            continue
        if best is None or len(left) < len(best[1]):
            best = (got, left)
    if best is None:
        raise NoWay(-1, "no order of the movers can be timed, even leaving cells")
    skipped += best[1]
    return best[0]


def _timed_in_order(cg: CellGraph, ho: Handover, paths: dict[int, list[Cell]],
                    dead: dict[int, int], pace: dict[int, int] | None, movers: list[int],
                    skipped: list[Cell] | None) -> dict[int, list[Cell]]:
    """``timed_paths`` with the movers timed in this order."""
    res = Reservations()
    for r, p in paths.items():
        if r in dead:
            res.add(r, p[:dead[r] + 1])
        elif r not in ho.pieces:
            res.add(r, p)
    kept = {r: _full_hold(paths[r][:ho.starts[r] + 1], (pace or {}).get(r, 1)) for r in movers}
    for r in movers:
        res.add(r, kept[r], park=False)
    out = {}
    for r in movers:
        p = paths[r]
        at = ho.starts[r]
        stop = ho.cut.get(r, len(p) - 1) + 1   # (a relay's giver keeps its path to its cut)
        q = (pace or {}).get(r, 1)
        path = kept[r]
        # (cells a dead robot cuts off from it: skipped at once, no search)
        v = cg.of(p[at])
        reach = bfs_from(cg.nbr, [v], [0]) if v >= 0 else None
        for piece in ho.pieces[r]:
            path += _walk_seq(cg, res, path[-1], len(path) - 1, piece, r, q, skipped, reach)
        if at + 1 < stop:
            path += _walk_seq(cg, res, path[-1], len(path) - 1, p[at + 1:stop], r, q,
                              skipped, reach)
        try:
            path += _park(res, path[-1], len(path) - 1, cg, q=q)
        except RuntimeError as e:
            raise NoWay(r, f"robot {r}: {e}") from None
        res.add(r, path)
        out[r] = path
    return out


def _full_hold(prefix: list[Cell], q: int) -> list[Cell]:
    """The path a robot of pace q keeps, its last cell held q ticks at
    least: it leaves a cell only once it has held it its pace (a path cut or
    re-routed in a cell's run of ticks had it leave a tick early, and the
    slow robot ran a tick late for the rest of its path, into a robot
    planned to follow it: found by fuzzing a fleet at 20, 40 and 80 cells/s)."""
    run = 0
    while run < len(prefix) and prefix[-1 - run] == prefix[-1]:
        run += 1
    return list(prefix) + [prefix[-1]] * max(0, q - run)


def _walk_seq(cg: CellGraph, res: Reservations, start: Cell, t0: int, seq: list[Cell],
              robot: int, q: int = 1, skipped: list[Cell] | None = None,
              reach: np.ndarray | None = None) -> list[Cell]:
    """The cells after ``start`` (held at step t0) that visit ``seq`` in
    order: each next cell in one step where it is clear, else by a timed
    search (waits, or a way round someone in the way).  ``q``: the robot's
    pace, the steps (ticks) it holds each cell it enters.  ``reach``: the
    map's distances from ``start`` (a cell it cannot reach is skipped)."""
    out: list[Cell] = []
    cur, t = start, t0
    for x in seq:
        if x == cur:
            continue
        if cg.of(x) < 0:
            continue   # a dead robot stands, or may stand, there now: nobody goes in
        if reach is not None and reach[cg.of(x)] < 0:
            continue   # cut off by a dead robot (in a door): not by this one
        if abs(x[0] - cur[0]) + abs(x[1] - cur[1]) == 1 and _clear(res, t, x, q) \
                and not res.swap(t + 1, cur, x):
            out += [x] * q
        elif x in res.parked and res.parked[x][0] <= t:
            continue   # a robot that has finished stays there: it covered it
        else:
            # (a cell a robot parks in later must be reached before it does)
            park = res.parked.get(x)
            way = _reach(cg, res, cur, t, x, deadline=park[0] if park else None, q=q)
            if way is None:
                if x in res.parked:
                    continue   # a robot that has finished stays there: it covered it
                if reach is None and bfs_from(cg.nbr, [cg.of(x)], [0])[cg.of(cur)] < 0:
                    continue   # cut off by a dead robot (in a door): nobody can cover it
                if skipped is not None:
                    skipped.append(x)
                    continue
                raise NoWay(robot, f"robot {robot} finds no way to {list(x)} from {list(cur)}")
            out += way[1:]
        cur, t = x, t0 + len(out)
    return out


def _clear(res: Reservations, t: int, y: Cell, q: int) -> bool:
    """Nobody holds y in the q steps after step t."""
    return not any(res.busy(t + k, y) for k in range(1, q + 1))


def _succ(cg: CellGraph, res: Reservations, x: Cell, t: int, q: int):
    """(cell, step) after (x, t): as ``stc.timing.moves`` with q = 1; a
    robot of pace q waits one step, or moves and holds its new cell q steps."""
    if q == 1:
        for y in moves(cg, res, x, t):
            yield y, t + 1
        return
    index = cg.index
    rows, cols = cg.shape
    r, c = x
    for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
        if 0 <= y[0] < rows and 0 <= y[1] < cols and index[y] >= 0 and \
                _clear(res, t, y, q) and not res.swap(t + 1, x, y):
            yield y, t + q
    if not res.busy(t + 1, x):
        yield x, t + 1


def _unwind(parent: dict, s) -> list[Cell]:
    """``stc.timing.unwind`` where a state may come several steps after
    its parent: the cell once per step."""
    states = []
    while s is not None:
        states.append(s)
        s = parent[s]
    states.reverse()
    out = [states[0][0]]
    for (_, t0), (y, t1) in zip(states, states[1:]):
        out += [y] * (t1 - t0)
    return out


def _park(res: Reservations, cell: Cell, t: int, cg: CellGraph | None = None,
          max_states: int = 200_000, q: int = 1) -> list[Cell]:
    """The steps after ``cell`` (held at step t) to a cell the robot may
    stay in for good (a robot that has finished stays where it is): waits
    where it is if nobody comes through later, else steps aside, by a
    search over (cell, step) for the nearest cell nobody enters after."""
    if res.can_park(cell, t):
        return []
    if cg is None:
        raise RuntimeError(f"no cell to park in from {list(cell)}")
    parent = {(cell, t): None}
    heap = [(0, t, cell)]
    while heap and len(parent) < max_states:
        _, u, x = heapq.heappop(heap)
        if res.can_park(x, u):
            return _unwind(parent, (x, u))[1:]
        for y, u2 in _succ(cg, res, x, u, q):
            s = (y, u2)
            if s in parent:
                continue
            parent[s] = (x, u)
            # fewest moves first, then the earliest (a wait is cheap: the
            # others' paths are fixed and only have to go by)
            heapq.heappush(heap, (u2 - t + (2 if y != x else 0), u2, y))
    raise RuntimeError(f"no cell to park in from {list(cell)} at step {t}")


def _reach(cg: CellGraph, res: Reservations, start: Cell, t0: int, goal: Cell,
           max_states: int = 400_000, deadline: int | None = None,
           q: int = 1) -> list[Cell] | None:
    """A* over (cell, step) from ``start`` at step t0 to ``goal``, with waits;
    before step ``deadline`` if one is given (the goal is taken for good
    then: without it, a search that cannot succeed ran to its last state,
    seconds each, and a hand-over with many such cells stalled a mission for
    minutes)."""
    h = bfs_from(cg.nbr, [cg.of(goal)], [0])
    if deadline is None:
        deadline = 1 << 62
    index = cg.index
    parent = {(start, t0): None}
    heap = [(t0 + int(h[index[start]]) * q, -t0, start)]
    while heap and len(parent) < max_states:
        f, negt, x = heapq.heappop(heap)
        t = -negt
        if x == goal:
            return _unwind(parent, (x, t))
        for y, t2 in _succ(cg, res, x, t, q):
            s = (y, t2)
            hy = int(h[index[y]])
            # (h is the distance on the map: no way from y arrives sooner)
            if hy < 0 or s in parent or t2 + hy * q >= deadline:
                continue
            parent[s] = (x, t)
            heapq.heappush(heap, (t2 + hy * q, -t2, y))
    return None
