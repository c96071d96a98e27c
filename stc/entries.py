"""Entry vertices: where each robot enters the area it covers (issue 15).

In the paper's model every robot's area holds its start (constraint 8).  A
fleet that starts docked (every robot in one room) then covers the map badly:
behind a narrow door only the robots that start there can work.  Here a robot
may first *travel*, through free cells other robots own, to an *entry
vertex*, the root of its spanning tree, and cover its tree from there; its
path is the travel plus the tour, and what it pays is both.

``choose_entries`` decides, from the map and the starts alone (a pure,
deterministic function, so every agent computes the same), where each robot
enters and how far it walks to get there:

1. *Distances.*  Walking distances over free cells from the starts
   (breadth-first search, vectorised over the cell grid), and from them each
   STC vertex's distance D(v) to the nearest start.
2. *Parts.*  A shortest-path forest of G_s from the start vertices (each
   vertex hangs from its neighbour nearest a start) is cut into connected
   parts bottom-up, the way Kundu and Misra (1977) partition a weighted tree
   into the fewest connected parts of bounded weight: a vertex keeps its
   children's remainders while its weight stays within its *capacity*
   T - D(v), else it cuts off the heaviest children, each one a part entered
   at its top.  The capacity shrinks with the distance from the starts, so
   far parts are small and near ones large: each part costs about T to reach
   and cover.  What is left round the starts is grouped into parts of at most
   T, adjacent ones merged greedily (smallest unions first).  The smallest T
   (bisection) with at most n parts is the estimated makespan with travel.
3. *Who goes where.*  Robot i entering part j pays its walk to the part's
   nearest cell plus the part's weight; robots go to parts by a bottleneck
   assignment (the smallest possible largest payment; the threshold by
   bisection, each test a bipartite matching, Kuhn 1955), and among those by
   the least total walk (the Hungarian method, Kuhn 1955 / Munkres 1957).
4. *Entries.*  Each robot enters its part at the part's cell nearest its
   start; its travel is a shortest walk there (the lead-in of
   ``stc.roots.Root``).  A robot whose part holds its own start enters at
   its start and walks nothing.

The parts only place the entries: the auction and the improvement phase then
grow the areas from them, pricing each robot's tree as its tour cost plus
its travel (``Entries.travel``).  With the way home (``home=True``,
``--return``) every walk is paid twice: steps 2 and 3 price a part at twice
its walk, and so does the offset.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .cost import cost_table
from .errors import InputError
from .graph import StcGraph
from .roots import Root

Cell = tuple[int, int]
BIG = 1 << 40


@dataclass(frozen=True)
class Entries:
    roots: tuple[Root, ...]   # per robot: root vertex, its first cell, a walk to it
    travel: tuple[int, ...]   # per robot: the walk to its part (the cost offset; twice with home)
    estimate: int             # the makespan the parts promise (travel + tour cost, Fig. 3;
    #                           with paces, in ticks: stc.speeds)
    parts: int                # how many parts the map was cut into
    weight: int = 0           # the parts' total weight (Fig. 3 costs)
    part: tuple[int, ...] = ()      # per robot: its part (-1: none, a left-over robot)
    label: tuple[int, ...] = ()     # per vertex: its part (-1: unreachable)
    home: bool = False        # priced with the way home (walks counted twice)
    one_way: int = 0          # the estimate with each walk counted once (= estimate without home)

    def balanced(self, scale: float = 1.0, speeds=None) -> float:
        """The makespan of a perfect balance of the parts' weights (times
        ``scale``: real tours per Fig. 3 cost) and the walks; with
        ``speeds`` (issue 16), its time in seconds: shared by speed."""
        cells = int(scale * self.weight + sum(self.travel))
        if speeds and len(set(speeds)) > 1:
            return cells / sum(speeds)
        # (one speed for all: the makespan in whole steps, over that speed)
        steps = -(-cells // len(self.travel))
        return steps / speeds[0] if speeds else steps

    @property
    def travels(self) -> bool:
        """Does any robot walk to its area?"""
        return any(self.travel)


# -- distances over free cells ---------------------------------------------------

class CellGraph:
    """The free cells as a graph: cell index <-> (r, c), 4 neighbours each."""

    def __init__(self, free: np.ndarray):
        rows, cols = free.shape
        self.shape = (rows, cols)
        self.index = np.full((rows, cols), -1, dtype=np.int64)
        rc = np.argwhere(free)
        self.cells = rc
        self.index[rc[:, 0], rc[:, 1]] = np.arange(len(rc))
        pad = np.full((rows + 2, cols + 2), -1, dtype=np.int64)
        pad[1:-1, 1:-1] = self.index
        r, c = rc[:, 0] + 1, rc[:, 1] + 1
        # N, E, S, W (the order of every search in this package)
        self.nbr = np.stack([pad[r - 1, c], pad[r, c + 1], pad[r + 1, c], pad[r, c - 1]], axis=1)

    def __len__(self) -> int:
        return len(self.cells)

    def of(self, cell: Cell) -> int:
        return int(self.index[cell])

    def bfs(self, sources) -> np.ndarray:
        """Steps from the nearest source to every cell (-1: unreachable)."""
        return _bfs(self.nbr, np.asarray(sources, dtype=np.int64))

    def walk_back(self, dist: np.ndarray, to: int) -> list[Cell]:
        """A shortest walk from the sources of ``dist`` to cell ``to``, as
        cells (first the source, last ``to``): each step back goes to the
        first neighbour (N, E, S, W) one step nearer."""
        out = [to]
        x = to
        nbr = self.nbr
        while dist[x] > 0:
            for y in nbr[x]:
                if y >= 0 and dist[y] == dist[x] - 1:
                    x = int(y)
                    break
            out.append(x)
        cells = self.cells
        return [(int(cells[k, 0]), int(cells[k, 1])) for k in reversed(out)]


def _bfs(nbr: np.ndarray, sources: np.ndarray) -> np.ndarray:
    dist = np.full(len(nbr), -1, dtype=np.int64)
    slot = np.empty(len(nbr), dtype=np.int64)   # dedupes a level without sorting
    frontier = np.unique(sources)
    dist[frontier] = 0
    d = 0
    while frontier.size:
        d += 1
        nb = nbr[frontier].ravel()
        nb = nb[nb >= 0]
        nb = nb[dist[nb] < 0]
        if not nb.size:
            break
        at = np.arange(len(nb))
        slot[nb] = at
        frontier = nb[slot[nb] == at]
        dist[frontier] = d
    return dist


def bfs_from(nbr: np.ndarray, sources: list[int], offsets: list[int]) -> np.ndarray:
    """Multi-source breadth-first distances where source k starts at
    ``offsets[k]``: min over k of (offsets[k] + steps from sources[k])."""
    src = np.asarray(sources, dtype=np.int64)
    off = np.asarray(offsets, dtype=np.int64)
    order = np.argsort(off, kind="stable")
    src, off = src[order], off[order]
    dist = np.full(len(nbr), -1, dtype=np.int64)
    stamp = np.full(len(nbr), -1, dtype=np.int64)

    def once(cells: np.ndarray) -> np.ndarray:
        # each cell once (a cell two frontier cells reach is found twice):
        # one of its places wins the stamp; no sort (np.unique was half the time)
        pos = np.arange(len(cells), dtype=np.int64)
        stamp[cells] = pos
        return cells[stamp[cells] == pos]

    d = int(off[0]) if len(off) else 0
    k = 0
    frontier = np.empty(0, dtype=np.int64)
    while True:
        hi = int(np.searchsorted(off, d, side="right"))
        if hi > k:
            new = src[k:hi]
            new = new[dist[new] < 0]
            dist[new] = d
            frontier = once(np.concatenate([frontier, new]))
            k = hi
        if not frontier.size and k >= len(src):
            break
        nb = nbr[frontier].ravel() if frontier.size else frontier
        nb = nb[nb >= 0]
        nb = nb[dist[nb] < 0]
        d += 1
        frontier = once(nb)
        dist[frontier] = d
    return dist


def bfs_many(index: np.ndarray, sources: list[int], targets: np.ndarray | None = None,
             depth: int | None = None) -> np.ndarray:
    """Breadth-first distances from each source alone, all at once: row k
    is ``bfs_from(cg.nbr, [sources[k]], [0])`` (at ``targets`` only, when
    given: its columns are those cells), up to ``depth`` steps (-1 beyond).
    ``index`` is a CellGraph's (row, col) -> cell index (-1: blocked).  64
    sources share one word of every cell's frontier (bit k of word k // 64),
    and a level is four shifts of the grid's words: a few array operations
    for them all, not one search each (a hand-over's bidder wants the
    distances from every cell of the work: on 100x100, 122 searches 76
    steps deep in 14 ms, where one search alone takes about 2 to 5).  It
    stops once every target's distance from every source is found."""
    rows, cols = index.shape
    V = int((index >= 0).sum())
    S = len(sources)
    if targets is None:
        tcols, inv = np.arange(V), None
    else:   # (each cell once: a cell asked for twice gets its distances twice)
        tcols, inv = np.unique(np.asarray(targets, dtype=np.int64), return_inverse=True)
    out = np.full((S, len(tcols)), -1, dtype=np.int64)
    if S and V and len(tcols):
        _search_many(index, rows, cols, V, S, np.asarray(sources, dtype=np.int64), tcols,
                     depth, out)
    return out if inv is None else out[:, inv.reshape(-1)]


def _search_many(index, rows, cols, V, S, sources, tcols, depth, out) -> None:
    rc = np.argwhere(index >= 0)
    rc = rc[np.argsort(index[rc[:, 0], rc[:, 1]])]   # cell index -> (row, col)
    W = (S + 63) // 64
    ones = np.uint64(0xFFFFFFFFFFFFFFFF)
    free = np.where(index >= 0, ones, np.uint64(0))[:, :, None]
    seen = np.zeros((rows, cols, W), dtype=np.uint64)
    k = np.arange(S)
    src = rc[sources]
    np.bitwise_or.at(seen, (src[:, 0], src[:, 1], k // 64),
                     np.left_shift(np.uint64(1), (k % 64).astype(np.uint64)))
    front = seen.copy()
    tr, tc = rc[tcols, 0], rc[tcols, 1]
    pos = np.full(V, -1, dtype=np.int64)
    pos[tcols] = np.arange(len(tcols))
    at = pos[sources]
    out[k[at >= 0], at[at >= 0]] = 0
    left = S * len(tcols) - int((at >= 0).sum())   # (distances still to find)
    d = 0
    nxt = np.empty_like(front)
    while left and (depth is None or d < depth):
        d += 1
        nxt[:] = 0
        nxt[1:] |= front[:-1]
        nxt[:-1] |= front[1:]
        nxt[:, 1:] |= front[:, :-1]
        nxt[:, :-1] |= front[:, 1:]
        nxt &= free
        nxt &= ~seen
        if not nxt.any():
            break
        seen |= nxt
        front, nxt = nxt, front
        th = front[tr, tc]
        hit = np.flatnonzero(th.any(axis=1))
        if hit.size:
            bits = np.unpackbits(th[hit].view(np.uint8), axis=1, bitorder="little")[:, :S]
            ri, si = np.nonzero(bits)
            out[si, hit[ri]] = d
            left -= len(ri)


def walking_bound(free: np.ndarray, starts: list[Cell]) -> int:
    """E of issue 15: the longest, over the free cells the robots can reach,
    of the walk from the nearest start.  Some robot must walk to that cell,
    so no plan's makespan is below E."""
    cg = CellGraph(free)
    d = cg.bfs([cg.of(s) for s in starts])
    return int(d.max()) if len(d) else 0


# -- parts --------------------------------------------------------------------------

def vertex_weights(g: StcGraph) -> np.ndarray:
    """What a vertex adds to a tour, as Fig. 3 costs it with an edge to
    every neighbour it has: a vertex of a corridor is a branch, not a leaf
    (a double-obstacle vertex along a 1-cell aisle costs 4 for its 2 cells:
    the tour goes out and back)."""
    table = cost_table(g)
    mask = np.zeros(g.size, dtype=np.int64)
    for d in range(4):
        mask |= (g.nbr[:, d] >= 0).astype(np.int64) << d
    return table[np.arange(g.size), mask].astype(np.int64)


@dataclass
class _Parts:
    label: np.ndarray       # part of each vertex (-1: unreachable)
    weight: list[int]       # weight (Fig. 3 leaf costs) of each part
    count: int


class _Forest:
    """The shortest-path forest of G_s from the start vertices."""

    def __init__(self, g: StcGraph, dvert: np.ndarray, weight: np.ndarray, ways: int = 1):
        V = g.size
        self.g = g
        self.d = dvert
        self.ways = ways          # 2 with the way home: a part's walk is paid twice
        self.w = weight
        nbr = g.nbr
        dn = np.where(nbr >= 0, dvert[np.maximum(nbr, 0)], BIG)
        dn = np.where(dn < 0, BIG, dn)
        key = dn * (V + 1) + np.where(nbr >= 0, nbr, V)
        best = np.argmin(key, axis=1)
        parent = nbr[np.arange(V), best]
        reach = dvert >= 0
        parent = np.where(reach & (dvert > 0), parent, -1)
        self.parent = parent.tolist()
        self.reach = reach
        ids = np.nonzero(reach)[0]
        # children before parents: far first, then by id
        self.order = ids[np.lexsort((ids, -dvert[ids]))].tolist()
        self.kids: list[list[int]] = [[] for _ in range(V)]
        for v in self.order[::-1]:
            p = self.parent[v]
            if p >= 0:
                self.kids[p].append(v)
        self.roots = [v for v in self.order if self.parent[v] < 0]
        self.dl = dvert.tolist()
        self.wl = weight.tolist()
        # edges between reachable vertices, for merging the parts round the starts
        a = np.repeat(np.arange(V), 2)
        b = nbr[:, 1:3].ravel()             # E and S: each edge once
        keep = (b >= 0) & reach[a] & reach[np.maximum(b, 0)]
        self.edges = (a[keep], b[keep])

    def cut(self, T: int) -> _Parts | None:
        """Cut the forest into parts of capacity T - D(top); None if some
        vertex alone is too far for T."""
        d, w, kids, ways = self.dl, self.wl, self.kids, self.ways
        res = [0] * len(d)
        tops: list[int] = []
        for v in self.order:
            cap = T - ways * d[v]
            wv = w[v]
            if wv > cap:
                return None
            ks = kids[v]
            tot = wv + sum(res[c] for c in ks)
            if tot > cap:
                for c in sorted(ks, key=lambda c: (-res[c], c)):
                    tops.append(c)
                    tot -= res[c]
                    if tot <= cap:
                        break
            res[v] = tot
        top_set = set(tops)
        label = np.full(len(d), -1, dtype=np.int64)
        lab = [-1] * len(d)
        ids: dict[int, int] = {}
        for v in reversed(self.order):        # parents before children
            p = self.parent[v]
            if p < 0 or v in top_set:
                ids[v] = len(ids)
                lab[v] = ids[v]
            else:
                lab[v] = lab[p]
        label[:] = lab
        weight = [0] * len(ids)
        for v, t in ids.items():
            weight[t] = res[v]
        # Round the starts: merge adjacent remainders, smallest unions first.
        root_parts = {ids[r] for r in self.roots}
        a, b = self.edges
        la, lb = label[a], label[b]
        m = (la != lb) & np.isin(la, list(root_parts)) & np.isin(lb, list(root_parts))
        pairs = sorted({(int(min(x, y)), int(max(x, y))) for x, y in zip(la[m], lb[m])})
        up = list(range(len(ids)))

        def find(x: int) -> int:
            while up[x] != x:
                up[x] = up[up[x]]
                x = up[x]
            return x

        merged = 0
        pairs.sort(key=lambda p: (weight[p[0]] + weight[p[1]], p))
        for x, y in pairs:
            rx, ry = find(x), find(y)
            if rx != ry and weight[rx] + weight[ry] <= T:
                lo, hi = min(rx, ry), max(rx, ry)
                up[hi] = lo
                weight[lo] += weight[hi]
                merged += 1
        if merged:
            canon = np.array([find(x) for x in range(len(ids))], dtype=np.int64)
            keep = sorted(set(canon.tolist()))
            renum = {x: i for i, x in enumerate(keep)}
            remap = np.array([renum[int(c)] for c in canon], dtype=np.int64)
            label = np.where(label >= 0, remap[np.maximum(label, 0)], -1)
            weight = [weight[x] for x in keep]
        return _Parts(label, weight, len(weight))


def _partition(forest: _Forest, n: int) -> tuple[int, _Parts]:
    """The smallest T (bisection) whose parts number at most n."""
    reach = forest.reach
    total = int(forest.w[reach].sum())
    far = int((forest.ways * forest.d + forest.w)[reach].max())
    lo = max(far, -(-total // n))
    hi = lo
    got = forest.cut(hi)
    while got is None or got.count > n:
        lo = hi + 1
        hi = 2 * hi
        got = forest.cut(hi)
    best = (hi, got)
    while lo < hi:
        mid = (lo + hi) // 2
        p = forest.cut(mid)
        if p is not None and p.count <= n:
            best = (mid, p)
            hi = mid
        else:
            lo = mid + 1
    return best


# -- assignment -------------------------------------------------------------------

def _matching(ok: np.ndarray) -> list[int] | None:
    """A matching of every column (part) to a row (robot) along ``ok``
    (Kuhn's augmenting paths), as part -> robot, or None."""
    n_rows, n_cols = ok.shape
    adj = [np.nonzero(ok[:, j])[0].tolist() for j in range(n_cols)]
    robot_of = [-1] * n_cols
    part_of = [-1] * n_rows
    for j in sorted(range(n_cols), key=lambda j: (len(adj[j]), j)):
        # iterative DFS for an augmenting path from part j
        seen = set()
        stack = [(j, iter(adj[j]))]
        path: list[tuple[int, int]] = []
        found = False
        while stack and not found:
            col, it = stack[-1]
            for r in it:
                if r in seen:
                    continue
                seen.add(r)
                if part_of[r] < 0:
                    path.append((col, r))
                    found = True
                    break
                path.append((col, r))
                stack.append((part_of[r], iter(adj[part_of[r]])))
                break
            else:
                stack.pop()
                if path:
                    path.pop()
        if not found:
            return None
        for col, r in path:
            robot_of[col] = r
            part_of[r] = col
    return robot_of


def _hungarian(cost: np.ndarray) -> list[int]:
    """Minimum-cost assignment of every row to a distinct column (rows <=
    columns), as row -> column: the shortest augmenting path form of the
    Hungarian method with potentials, vectorised over the columns."""
    n, m = cost.shape
    INF = float("inf")
    u = np.zeros(n + 1)
    v = np.zeros(m + 1)
    p = np.zeros(m + 1, dtype=np.int64)      # column -> row (1-based), 0: free
    way = np.zeros(m + 1, dtype=np.int64)
    c = np.zeros((n + 1, m + 1))
    c[1:, 1:] = cost
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(m + 1, INF)
        used = np.zeros(m + 1, dtype=bool)
        while True:
            used[j0] = True
            i0 = p[j0]
            cur = c[i0, 1:] - u[i0] - v[1:]
            free = ~used[1:]
            better = free & (cur < minv[1:])
            minv[1:][better] = cur[better]
            way[1:][better] = j0
            cand = np.where(free, minv[1:], INF)
            j1 = int(np.argmin(cand)) + 1
            delta = cand[j1 - 1]
            u[p[used]] += delta
            v[used] -= delta
            minv[1:][free] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while True:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
            if j0 == 0:
                break
    out = [-1] * n
    for j in range(1, m + 1):
        if p[j]:
            out[p[j] - 1] = j - 1
    return out


def assign(pay: np.ndarray, walk: np.ndarray) -> list[int]:
    """Robots (rows) to parts (columns), rows >= columns: every part gets a
    robot, the largest payment ``pay`` as small as it can be (bottleneck
    assignment), and among those the least total ``walk``.  Returns robot ->
    part (-1: none)."""
    n, P = pay.shape
    vals = np.unique(pay)
    lo, hi = 0, len(vals) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if _matching(pay <= vals[mid]) is not None:
            hi = mid
        else:
            lo = mid + 1
    theta = vals[lo]
    # least total walk under the bottleneck; extra robots take dummy columns
    cost = np.where(pay <= theta, walk, BIG).astype(float)
    if n > P:
        cost = np.hstack([cost, np.zeros((n, n - P))])
    cols = _hungarian(cost)
    return [c if c < P else -1 for c in cols]


# -- entries ------------------------------------------------------------------------

def _centres(g: StcGraph, label: np.ndarray, dvert: np.ndarray, P: int) -> list[int]:
    """Each part's centre: the middle of a longest shortest path inside it
    (two sweeps of breadth-first search from its vertex nearest a start).
    No edge joins two parts in the searched graph, so each sweep is one
    search from every part at once."""
    nbr = g.nbr
    inside = (nbr >= 0) & (label[np.maximum(nbr, 0)] == label[:, None])
    sub = np.where(inside, nbr, -1)
    d1 = _bfs(sub, _tops(label, dvert, P))
    far = _tops(label, -d1, P)                    # the farthest vertex of each part
    d2 = _bfs(sub, far)
    ends = _tops(label, -d2, P)                   # the farthest from that one
    out = []
    for b in ends.tolist():
        x, half = b, int(d2[b]) // 2
        while d2[x] > d2[b] - half:
            x = next(int(y) for y in sub[x] if y >= 0 and d2[y] == d2[x] - 1)
        out.append(x)
    return out


def choose_entries(g: StcGraph, free: np.ndarray, starts: list[Cell],
                   root_at: str = "centre", pace=None, home: bool = False) -> Entries:
    """Every robot's entry vertex and travel (see the module's docstring).

    ``pace`` (issue 16, ``stc.speeds``): each robot's ticks per cell.  The
    parts do not depend on it; robots go to parts by their payments in time
    (walk + part weight, times the robot's pace), so a fast robot can take a
    bigger or a farther part.  The estimate is then in ticks.

    ``home`` (``--return``): every robot walks back to its start after its
    tour, so a part's walk is paid twice: in the parts' capacities, in the
    assignment's payments and in the offsets."""
    returns = bool(home)
    ways = 2 if returns else 1
    n = len(starts)
    if n == 0:
        raise InputError("no robots")
    if n > g.size:
        raise InputError(f"{n} robots but the map has only {g.size} free STC vertices")
    cg = CellGraph(free)
    src = [cg.of(s) for s in starts]
    if min(src) < 0:
        i = src.index(min(src))
        raise InputError(f"robot {i} at [{starts[i][0]}, {starts[i][1]}] is on an obstacle")
    vcell = g.vertex_of_cell[cg.cells[:, 0], cg.cells[:, 1]].astype(np.int64)
    near = cg.bfs(src)
    dvert = np.full(g.size, BIG, dtype=np.int64)
    ok = near >= 0
    np.minimum.at(dvert, vcell[ok], near[ok])
    dvert[dvert == BIG] = -1
    forest = _Forest(g, dvert, vertex_weights(g), ways)
    _, parts = _partition(forest, n)

    # each robot's walk to each part's nearest cell: the exact walk from
    # the nearest start, plus two cells per extra mega-cell step for robots
    # that start farther away (one search over G_s for all robots at once)
    P = parts.count
    weight = np.asarray(parts.weight, dtype=np.int64)
    vstart = np.array([int(vcell[k]) for k in src], dtype=np.int64)
    steps = reach_levels(g.nbr, vstart, parts.label, P)
    nearest = np.full(P, BIG, dtype=np.int64)
    lab = parts.label
    np.minimum.at(nearest, lab[forest.reach], forest.d[forest.reach])
    walk = nearest[None, :] + 2 * (steps - steps.min(axis=0)[None, :])
    walk[steps >= BIG] = BIG
    home = lab[vstart]                      # a robot in its own part walks nothing
    walk[np.arange(n), home] = np.where(home >= 0, 0, walk[np.arange(n), home])
    pay = ways * walk + weight[None, :]
    paced = pace is not None and any(p != 1 for p in pace)
    if paced:
        pay = np.where(walk >= BIG, BIG, pay * np.asarray(pace, dtype=np.int64)[:, None])
    part_of = assign(pay, walk)

    roots: list[Root | None] = [None] * n
    offset = [0] * n
    taken: set[int] = set()
    centre = (_centres(g, lab, forest.d, P) if root_at == "centre" else
              [int(v) for v in _tops(lab, forest.d, P)])
    for i in range(n):
        j = part_of[i]
        if j < 0:
            continue
        offset[i] = ways * int(walk[i, j])
        # the root anchors the tree in the middle of its part; the robot
        # enters wherever is nearest (stc.timing), which the offset prices
        v = int(vstart[i]) if home[i] == j and root_at != "centre" else centre[j]
        roots[i] = Root(v, g.unit_cells(v)[0], ())
        taken.add(v)
    # robots left over (fewer parts than robots): the vertex nearest their
    # start that is nobody's root
    for i in range(n):
        if roots[i] is not None:
            continue
        d = _bfs(g.nbr, vstart[i:i + 1])
        cand = np.nonzero((d >= 0) & ~np.isin(np.arange(g.size), list(taken)))[0]
        v = int(cand[np.lexsort((cand, d[cand]))[0]])
        roots[i] = Root(v, g.unit_cells(v)[0], ())
        offset[i] = ways * 2 * int(d[v])
        taken.add(v)
    got = [i for i in range(n) if part_of[i] >= 0]
    est = int(max(pay[i, part_of[i]] for i in got))
    one_way = int(max((walk[i, part_of[i]] + weight[part_of[i]]) * (pace[i] if paced else 1)
                      for i in got))
    return Entries(tuple(roots), tuple(offset), est, P, int(weight.sum()),
                   tuple(int(j) for j in part_of),
                   tuple(lab.tolist()), returns, one_way)


def _tops(label: np.ndarray, d: np.ndarray, P: int) -> np.ndarray:
    """Each part's vertex nearest a start (lowest id among equals)."""
    ids = np.nonzero(label >= 0)[0]
    order = ids[np.lexsort((ids, d[ids], label[ids]))]
    first = np.searchsorted(label[order], np.arange(P))
    return order[first]


def reach_levels(nbr: np.ndarray, sources: np.ndarray, label: np.ndarray, P: int) -> np.ndarray:
    """(robots, parts): the fewest G_s steps from each source vertex to
    each part (BIG: never).  One breadth-first search for all sources at
    once, each a bit of a machine word per vertex (bit-parallel)."""
    n, V = len(sources), len(nbr)
    W = (n + 63) // 64
    reached = np.zeros((V + 1, W), dtype=np.uint64)      # row V: "no neighbour"
    for i, v in enumerate(sources.tolist()):
        reached[v, i // 64] |= np.uint64(1 << (i % 64))
    nb = np.where(nbr >= 0, nbr, V)
    ids = np.nonzero(label >= 0)[0]
    vorder = ids[np.argsort(label[ids], kind="stable")]
    vbounds = np.searchsorted(label[vorder], np.arange(P))
    out = np.full((n, P), BIG, dtype=np.int64)
    seen = np.zeros((P, W), dtype=np.uint64)

    def record(new: np.ndarray, level: int) -> None:
        got = np.bitwise_or.reduceat(new[vorder], vbounds, axis=0)
        fresh = got & ~seen
        seen[:] |= got
        bits = np.unpackbits(fresh.view(np.uint8), axis=1, bitorder="little")[:, :n]
        pj, ri = np.nonzero(bits)
        out[ri, pj] = level

    record(reached[:V], 0)
    level = 0
    while True:
        cur = reached[:V]
        new = (reached[nb[:, 0]] | reached[nb[:, 1]] | reached[nb[:, 2]] | reached[nb[:, 3]]) & ~cur
        if not new.any():
            break
        level += 1
        reached[:V] |= new
        record(new, level)
    return out


__all__ = ["CellGraph", "Entries", "assign", "choose_entries", "reach_levels", "walking_bound"]
