"""The STC graph G_s (paper section 2.2, Fig. 2).

The grid is cut into mega cells of 2x2 unit cells; cells outside the grid
count as blocked, so odd sizes are legal.  Each mega cell gives one vertex,
except a mega cell whose two free cells sit on a diagonal (Fig. 2d), which
gives two.  Two vertices in neighbouring mega cells are joined by an edge when
a free cell of one touches a free cell of the other across the shared border.
That single rule yields Fig. 2's connection rules: a double-obstacle vertex
has no edge towards its obstacle side, a triple-obstacle vertex only has edges
on the two sides its free cell touches.  It also makes the graph exactly as
connected as the free unit cells, so every free cell 4-connected to a start is
reachable in G_s.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Directions, clockwise from north.
N, E, S, W = 0, 1, 2, 3
OPP = (S, W, N, E)
DIR_DR = (-1, 0, 1, 0)
DIR_DC = (0, 1, 0, -1)

# Corners of a mega cell, clockwise from top-left (the STC ring order).
TL, TR, BR, BL = 0, 1, 2, 3
CORNER_DR = (0, 0, 1, 1)
CORNER_DC = (0, 1, 1, 0)
CORNERS_ON_SIDE = {N: (TL, TR), E: (TR, BR), S: (BR, BL), W: (BL, TL)}
# Cell pairs (mine, theirs) that touch across my side d.
CROSSINGS = {
    N: ((TL, BL), (TR, BR)),
    E: ((TR, TL), (BR, BL)),
    S: ((BL, TL), (BR, TR)),
    W: ((TL, TR), (BL, BR)),
}

# Vertex kinds (Fig. 2 and Fig. 3).
FREE, SINGLE, DOUBLE, TRIPLE = 0, 1, 2, 3
KIND_NAMES = ("free", "single", "double", "triple")


def _bits(mask: int) -> list[int]:
    return [i for i in range(4) if mask >> i & 1]


@dataclass(frozen=True, eq=False)
class StcGraph:
    """G_s with vertices numbered 0..V-1 in row-major mega-cell order.

    Per vertex: ``mega[v] = (R, C)``, ``half[v]`` (-1, or 0/1 for the top/bottom
    free cell of a diagonal mega cell), ``kind[v]``, ``side[v]`` (the obstacle
    side of a double-obstacle vertex, else -1), ``cells[v]`` (bitmask of its
    free corners), ``nbr[v, d]`` (the neighbour in direction d or -1) and
    ``pos[v]`` (centroid of its free cells, in unit cells, for Eq. 2).
    """

    rows: int
    cols: int
    mega_rows: int
    mega_cols: int
    mega: np.ndarray      # (V, 2) int
    half: np.ndarray      # (V,) int8
    kind: np.ndarray      # (V,) int8
    side: np.ndarray      # (V,) int8
    cells: np.ndarray     # (V,) int8 corner mask
    nbr: np.ndarray       # (V, 4) int32
    pos: np.ndarray       # (V, 2) float64
    vertex_of_cell: np.ndarray  # (rows, cols) int32, -1 where blocked

    @property
    def size(self) -> int:
        return int(self.kind.shape[0])

    # -- naming, as in plan.json: [R, C] or [R, C, half] ---------------------
    def name(self, v: int) -> list[int]:
        R, C = (int(x) for x in self.mega[v])
        h = int(self.half[v])
        return [R, C] if h < 0 else [R, C, h]

    def vertex_by_name(self, name) -> int:
        R, C = int(name[0]), int(name[1])
        h = int(name[2]) if len(name) > 2 else -1
        for v in self._vertices_in_mega(R, C):
            if int(self.half[v]) == h:
                return v
        raise KeyError(f"no STC vertex {list(name)}")

    def _vertices_in_mega(self, R: int, C: int) -> list[int]:
        out = []
        for dr in (0, 1):
            for dc in (0, 1):
                r, c = 2 * R + dr, 2 * C + dc
                if r < self.rows and c < self.cols:
                    v = int(self.vertex_of_cell[r, c])
                    if v >= 0 and v not in out:
                        out.append(v)
        return out

    def unit_cells(self, v: int) -> list[tuple[int, int]]:
        """Free unit cells of vertex v, in ring order."""
        R, C = (int(x) for x in self.mega[v])
        m = int(self.cells[v])
        return [(2 * R + CORNER_DR[k], 2 * C + CORNER_DC[k]) for k in range(4) if m >> k & 1]

    def neighbours(self, v: int) -> list[int]:
        return [int(u) for u in self.nbr[v] if u >= 0]

    def direction(self, v: int, u: int) -> int:
        """The direction d with nbr[v, d] == u."""
        row = self.nbr[v]
        for d in range(4):
            if row[d] == u:
                return d
        raise ValueError(f"{self.name(v)} and {self.name(u)} are not adjacent")

    def is_changed_cost(self, v: int) -> bool:
        """Double- and triple-obstacle vertices: v_{s,c} of section 3."""
        return int(self.kind[v]) >= DOUBLE


def build_graph(free: np.ndarray) -> StcGraph:
    """Build G_s from a boolean free-cell grid (True = free)."""
    rows, cols = free.shape
    MR, MC = (rows + 1) // 2, (cols + 1) // 2
    padded = np.zeros((2 * MR, 2 * MC), dtype=bool)
    padded[:rows, :cols] = free
    # Corner masks of every mega cell, vectorised.
    q = padded.reshape(MR, 2, MC, 2)
    cmask = (q[:, 0, :, 0].astype(np.int8) << TL | q[:, 0, :, 1].astype(np.int8) << TR
             | q[:, 1, :, 1].astype(np.int8) << BR | q[:, 1, :, 0].astype(np.int8) << BL)

    mega, half, kind, side, cells = [], [], [], [], []
    for R in range(MR):
        for C in range(MC):
            m = int(cmask[R, C])
            if m == 0:
                continue
            n = bin(m).count("1")
            if n == 2 and m in (1 << TL | 1 << BR, 1 << TR | 1 << BL):
                # Fig. 2d: two triple-obstacle vertices; half 0 holds the top-row cell.
                top = 1 << TL if m & (1 << TL) else 1 << TR
                for h, part in ((0, top), (1, m ^ top)):
                    mega.append((R, C)); half.append(h); kind.append(TRIPLE)
                    side.append(-1); cells.append(part)
                continue
            mega.append((R, C)); half.append(-1); cells.append(m)
            if n == 4:
                kind.append(FREE); side.append(-1)
            elif n == 3:
                kind.append(SINGLE); side.append(-1)
            elif n == 1:
                kind.append(TRIPLE); side.append(-1)
            else:
                kind.append(DOUBLE)
                # The obstacle side is the side with no free corner.
                side.append(next(d for d in range(4)
                                 if not any(m >> k & 1 for k in CORNERS_ON_SIDE[d])))

    V = len(mega)
    mega_a = np.array(mega, dtype=np.int32).reshape(V, 2)
    cells_a = np.array(cells, dtype=np.int8)
    vcell = np.full((2 * MR, 2 * MC), -1, dtype=np.int32)
    pos = np.zeros((V, 2))
    for v in range(V):
        R, C = mega[v]
        ks = _bits(cells[v])
        for k in ks:
            vcell[2 * R + CORNER_DR[k], 2 * C + CORNER_DC[k]] = v
        pos[v, 0] = 2 * R + sum(CORNER_DR[k] for k in ks) / len(ks)
        pos[v, 1] = 2 * C + sum(CORNER_DC[k] for k in ks) / len(ks)

    nbr = np.full((V, 4), -1, dtype=np.int32)
    for v in range(V):
        R, C = mega[v]
        m = cells[v]
        for d in (E, S):  # each edge found once, from its west/north end
            R2, C2 = R + DIR_DR[d], C + DIR_DC[d]
            if R2 >= MR or C2 >= MC:
                continue
            for mine, theirs in CROSSINGS[d]:
                if not m >> mine & 1:
                    continue
                u = vcell[2 * R2 + CORNER_DR[theirs], 2 * C2 + CORNER_DC[theirs]]
                if u >= 0:
                    nbr[v, d] = u
                    nbr[u, OPP[d]] = v
                    break

    return StcGraph(rows=rows, cols=cols, mega_rows=MR, mega_cols=MC, mega=mega_a,
                    half=np.array(half, dtype=np.int8), kind=np.array(kind, dtype=np.int8),
                    side=np.array(side, dtype=np.int8), cells=cells_a, nbr=nbr, pos=pos,
                    vertex_of_cell=vcell[:rows, :cols].copy())
