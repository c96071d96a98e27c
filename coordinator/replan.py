"""Re-planning while the robots cover (issue 16): the work a dead robot left,
as a planning problem for the survivors, and their spliced, timed paths.

When robot d dies at step s_d (mission time), its cells nobody has entered
yet are left (U).  Each survivor can take a share after its own remaining
path (it is free from the step its path ends, its *splice* step), walking
there through any free cell.  So U becomes a problem of the travel model
(issue 15) on the grid of U's cells: the survivors that take part get a root
in it and an offset, the step they are free plus their walk to the root, and
the agents auction U's vertices and improve the split as they plan any plan
(coordinator.swarm sends them the problem; in one process, the in-memory
runtime plans it).  Which survivors take part is a water-filling: by the
step they could start work on a piece of U, each joins while it could start
before the others, sharing the piece's cells, would finish.

A survivor whose remaining path enters a dead robot's cell after its death
(the dead robot is an obstacle there for good) hands in its own remaining
cells too: its path is cut a few steps ahead (``margin``) and it takes part
from there.

``splice`` then times every new tail against every other robot's timed path
(the prefixes that stay, the dead parked where they stopped), as the travel
model's paths are timed (stc.timing: prioritized planning with waits), and
returns each participant's new path from its splice step on.  Steps are
mission steps of one cell each (every robot at the same speed).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stc.entries import CellGraph, bfs_from
from stc.graph import StcGraph, build_graph
from stc.roots import Root
from stc.timing import Reservations, _plan_one, cut_lengths

from .handover import dead_obstacles, walkable

Cell = tuple[int, int]


@dataclass
class Problem:
    """The survivors' planning problem for the cells left."""
    cells: set[Cell]                     # U: the cells nobody has covered, to cover now
    grid: np.ndarray                     # U as a free grid (the map's shape)
    graph: StcGraph                      # its STC graph
    roots: list[Root]                    # per robot (vertex -1: not taking part)
    offsets: list[int]                   # per robot: the step it is free + its walk to its root
    splice: dict[int, int]               # participant -> the step its new path starts at
    prefix: dict[int, list[Cell]] = field(default_factory=dict)  # its path up to that step
    obstacles: dict[Cell, int] = field(default_factory=dict)     # dead robots' cells -> from step

    @property
    def participants(self) -> list[int]:
        return [r for r, root in enumerate(self.roots) if root.vertex >= 0]


NO_ROOT = Root(-1, (-1, -1), ())


def problem(free: np.ndarray, paths: dict[int, list[Cell]], now: int, dead: dict[int, int],
            covered: set[Cell], *, margin: int = 2, share: float = 0.08,
            least: int = 3, blocked: dict[Cell, int] | None = None) -> Problem | None:
    """The problem the deaths leave at step ``now``, or None when nothing is
    left to cover.  ``paths``: every robot's timed path (alive or not);
    ``dead``: robot -> the step it stopped at (its cell from then on is an
    obstacle); ``covered``: every cell entered so far.

    The work left is shared by the survivors nearest to it, with their own
    remaining work: so many that each takes on at most about ``share`` of
    the longest remaining path (and at least ``least``), and every survivor
    whose path would meet a dead robot.  Their paths are cut ``margin``
    steps ahead; the rest keep theirs.  (With them all it is a full
    re-planning from where the robots are.)"""
    obstacles = dead_obstacles(paths, dead, blocked)
    alive = sorted(r for r in paths if r not in dead)
    if not alive:
        return None
    walk = walkable(free, obstacles)
    cg = CellGraph(walk)
    orphaned: set[Cell] = set()        # the dead robots' cells nobody has covered
    for r in dead:
        orphaned.update(x for x in paths[r][dead[r]:] if x not in covered)
    orphaned -= set(obstacles)
    cut_at = {r: min(now + margin, len(paths[r]) - 1) for r in alive}
    meets = {r for r in alive
             if any(x in obstacles and t >= obstacles[x]
                    for t, x in enumerate(paths[r][cut_at[r]:], cut_at[r]))}
    rest = {r: [x for x in paths[r][cut_at[r] + 1:] if x not in covered] for r in alive}
    # the nearest survivors, by their walk from where they will be to the cells left
    if orphaned:
        src = sorted(orphaned)
        d = bfs_from(cg.nbr, [cg.of(x) for x in src], [0] * len(src))
        dist = {r: int(d[cg.of(paths[r][cut_at[r]])]) for r in alive}
        reach = [r for r in alive if dist[r] >= 0]
        longest = max((len(rest[r]) for r in alive), default=0) + len(orphaned) // max(1, len(alive))
        k = max(least, -(-len(orphaned) // max(1, int(share * longest))))
        near = set(sorted(reach, key=lambda r: (dist[r], r))[:k])
    else:
        near = set()
    parts = sorted(near | meets)
    if not parts:
        return None
    later: set[Cell] = set()    # what the others will still cover
    for r in alive:
        if r not in near and r not in meets:
            later.update(paths[r][now:])
    left = set(orphaned)
    for r in parts:
        left.update(rest[r])
    left -= later
    left -= set(obstacles)
    if not left:
        return None
    left |= _bridges(walk, left)
    # whole mega cells: a tour round a mega cell that is partly covered
    # already repeats cells (and its Fig. 3 cost says less than it walks),
    # where covering the rest of it again costs only those cells
    rows, cols = free.shape
    for (r, c) in list(left):
        R, C = r - r % 2, c - c % 2
        for y in ((R, C), (R, C + 1), (R + 1, C), (R + 1, C + 1)):
            if y[0] < rows and y[1] < cols and walk[y] and y not in later:
                left.add(y)
    grid = np.zeros_like(free)
    for x in left:
        grid[x] = True
    g = build_graph(grid)
    roots = [NO_ROOT] * len(paths)
    offsets = [0] * len(paths)
    splice = {r: cut_at[r] for r in parts}
    taken: set[int] = set()
    chosen = []
    comps = _components(g)
    # each participant roots where it will be: at the vertex nearest to it,
    # every piece of U getting one at least (the nearest robot to it)
    order = sorted(parts, key=lambda r: (len(rest[r]), r))
    for comp in sorted(comps, key=lambda c: (-len(c), min(c))):
        here = [r for r in order if r not in chosen]
        if not here:
            break
        best = min(here, key=lambda r: (_walk_to(g, comp, paths[r][cut_at[r]], cg), r))
        _root(g, comp, best, paths[best][cut_at[best]], cg, taken, roots, offsets, splice)
        chosen.append(best)
    for r in order:
        if r in chosen:
            continue
        cell = paths[r][cut_at[r]]
        comp = min(comps, key=lambda c: (_walk_to(g, c, cell, cg), min(c)))
        if _root(g, comp, r, cell, cg, taken, roots, offsets, splice):
            chosen.append(r)
    parts = [r for r in parts if roots[r].vertex >= 0]
    if not parts:
        return None
    prefix = {r: list(paths[r][:splice[r] + 1]) for r in parts}
    return Problem(left, grid, g, roots, offsets, {r: splice[r] for r in parts}, prefix,
                   obstacles)


def _walk_to(g: StcGraph, comp: set[int], cell: Cell, cg: CellGraph) -> int:
    d = bfs_from(cg.nbr, [cg.of(cell)], [0])
    ds = [int(d[cg.of(x)]) for v in comp for x in g.unit_cells(v) if d[cg.of(x)] >= 0]
    return min(ds) if ds else 1 << 30


def _root(g, comp, r, cell, cg, taken, roots, offsets, splice) -> bool:
    v = _nearest_vertex(g, comp, cell, cg, taken)
    if v is None:
        return False
    taken.add(v)
    entry = _entry_cell(g, v, cell)
    walk_len = int(bfs_from(cg.nbr, [cg.of(entry)], [0])[cg.of(cell)])
    roots[r] = Root(v, entry, ())
    offsets[r] = splice[r] + walk_len
    return True


def _bridges(walk: np.ndarray, left: set[Cell]) -> set[Cell]:
    """Cells (covered already, or others') that join the pieces of ``left``
    into one, by shortest walks: the cells left are holes round what was
    covered, and one tree per piece would scatter the survivors over tiny
    trees.  Covering a bridge again costs what walking over it costs anyway."""
    rows, cols = walk.shape
    pieces = _cell_pieces(left)
    if len(pieces) <= 1:
        return set()
    main = set(max(pieces, key=lambda p: (len(p), min(p))))
    rest = [p for p in pieces if not p <= main]
    where = {x: i for i, p in enumerate(rest) for x in p}
    added: set[Cell] = set()
    while rest:
        # breadth-first from the joined part to the nearest other piece
        parent: dict[Cell, Cell | None] = {x: None for x in sorted(main)}
        frontier = sorted(main)
        hit = None
        while frontier and hit is None:
            nxt = []
            for x in frontier:
                r, c = x
                for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
                    if not (0 <= y[0] < rows and 0 <= y[1] < cols) or not walk[y] or y in parent:
                        continue
                    parent[y] = x
                    if y in where:
                        hit = y
                        break
                    nxt.append(y)
                if hit is not None:
                    break
            frontier = nxt
        if hit is None:
            break   # (the rest is walled off by the dead: left for another robot)
        x = parent[hit]
        while x is not None and x not in main:
            added.add(x)
            main.add(x)
            x = parent[x]
        piece = rest.pop(where[hit])
        main |= piece
        where = {x: i for i, p in enumerate(rest) for x in p}
    return added


def _cell_pieces(cells: set[Cell]) -> list[set[Cell]]:
    seen: set[Cell] = set()
    out = []
    for s in sorted(cells):
        if s in seen:
            continue
        comp, stack = {s}, [s]
        while stack:
            r, c = stack.pop()
            for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
                if y in cells and y not in comp:
                    comp.add(y)
                    stack.append(y)
        seen |= comp
        out.append(comp)
    return out


def _components(g: StcGraph) -> list[set[int]]:
    seen: set[int] = set()
    out = []
    for s in range(g.size):
        if s in seen:
            continue
        comp, stack = {s}, [s]
        while stack:
            for u in g.nbr[stack.pop()]:
                u = int(u)
                if u >= 0 and u not in comp:
                    comp.add(u)
                    stack.append(u)
        seen |= comp
        out.append(comp)
    return out


def _nearest_vertex(g: StcGraph, comp: set[int], cell: Cell, cg: CellGraph,
                    taken: set[int]) -> int | None:
    d = bfs_from(cg.nbr, [cg.of(cell)], [0])
    best = None
    for v in sorted(comp):
        if v in taken:
            continue
        dv = min((int(d[cg.of(x)]) for x in g.unit_cells(v) if d[cg.of(x)] >= 0), default=None)
        if dv is not None and (best is None or dv < best[0]):
            best = (dv, v)
    return None if best is None else best[1]


def _entry_cell(g: StcGraph, v: int, cell: Cell) -> Cell:
    """The cell of v nearest (Manhattan) to ``cell``: the tour's first."""
    return min(g.unit_cells(v), key=lambda x: (abs(x[0] - cell[0]) + abs(x[1] - cell[1]), x))


def splice(pb: Problem, free: np.ndarray, paths: dict[int, list[Cell]],
           tours: dict[int, list[Cell]], dead: dict[int, int]) -> dict[int, list[Cell]]:
    """Every participant's whole new timed path (its prefix, then its walk
    and its share of U's tour, with waits), none meeting another robot's
    timed path, a dead robot, or each other.  ``tours``: each participant's
    closed tour of its share (from its report)."""
    walk = walkable(free, pb.obstacles)
    cg = CellGraph(walk)
    res = Reservations()
    parts = [r for r in pb.participants if tours.get(r)]
    for r, p in paths.items():
        if r in dead:
            res.add(r, p[:dead[r] + 1])      # parked where it stopped, for good
        elif r in pb.prefix:
            res.add(r, pb.prefix[r], park=parts.count(r) == 0)
        else:
            res.add(r, p)
    out: dict[int, list[Cell]] = {}
    # the participant that starts latest first (it has the least slack)
    for r in sorted(parts, key=lambda r: (-pb.splice[r], r)):
        tour = tours[r]
        cuts = cut_lengths(tour)
        least: dict[int, int] = {}
        for x, c in zip(tour, cuts):
            k = cg.of(x)
            least[k] = min(c, least.get(k, c))
        h = bfs_from(cg.nbr, list(least), list(least.values()))
        h = np.where(h >= 0, h, 1 << 30)
        t0 = pb.splice[r]
        start = pb.prefix[r][-1]
        got = _plan_one(cg, res, start, tour, cuts, h, set(), 400_000,
                        4 * len(tour) + 64, t0=t0)
        if got is None:
            raise RuntimeError(f"robot {r} finds no way to its share of the work left")
        tail, _ = got
        whole = pb.prefix[r][:-1] + tail
        res.add(r, whole)
        out[r] = whole
    return out


def plan_in_memory(pb: Problem, *, auctioneer: str = "round-robin", improve: bool = True,
                   concurrent: bool = True) -> dict[int, list[Cell]]:
    """The participants' tours of their shares, planned by the agents in one
    process (the in-memory runtime), as the swarm plans any problem."""
    from .inprocess import make_agents, run_in_memory
    from .plan import default_max_iter

    agents = make_agents(pb.graph, pb.roots, auctioneer=auctioneer,
                         max_iter=default_max_iter(len(pb.cells)), improve=improve,
                         concurrent=concurrent, travel=tuple(pb.offsets))
    reports = run_in_memory(agents)
    return {r: [tuple(x) for x in rep.path] for r, rep in reports.items()}
