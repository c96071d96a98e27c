"""A picture of a plan, like the paper's Figs. 5-6: regions + spanning trees
on the left, trajectories on the right.

Only the plan dict is read (see the plan-format spec), so this works on any
plan.json.  Figure + FigureCanvasAgg are used directly: no pyplot global state,
safe to call from threads and headless machines.
"""
from __future__ import annotations

import colorsys
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

FREE_RGB = (1.0, 1.0, 1.0)
BLOCKED_RGB = (0.22, 0.22, 0.25)
DEAD_RGB = (0.5, 0.5, 0.5)
DPI = 100

# Qualitative maps in order of preference: tab10 first so that the first
# robots get strongly different hues (tab20 pairs near-identical hues).
_PALETTES = ("tab10", "tab20", "tab20b", "tab20c", "Set1", "Dark2", "Paired",
             "Set2", "Accent", "Set3")


def _build_palette() -> np.ndarray:
    out: list[tuple[float, float, float]] = []
    for name in _PALETTES:
        for rgba in colormaps[name].colors:
            rgb = tuple(float(x) for x in rgba[:3])
            _, light, sat = colorsys.rgb_to_hls(*rgb)
            # Greys are reserved for obstacles / dead robots; very pale
            # colours vanish on the white free space.
            if sat < 0.2 or light > 0.8:
                continue
            if any(max(abs(a - b) for a, b in zip(rgb, o)) < 0.06 for o in out):
                continue
            out.append(rgb)
    return np.array(out)


PALETTE = _build_palette()


def robot_colours(n: int) -> np.ndarray:
    """(n, 3) RGB floats in [0, 1]; cycles the palette beyond its length."""
    return PALETTE[np.arange(n) % len(PALETTE)]


def free_mask(plan: dict) -> np.ndarray:
    """Bool (rows, cols) array, True for a free cell."""
    grid = plan["map"]["grid"]
    return np.array([[ch == "." for ch in row] for row in grid], dtype=bool).reshape(
        int(plan["map"]["rows"]), int(plan["map"]["cols"]))


def vertex_cells(free: np.ndarray, v) -> list[tuple[int, int]]:
    """The free unit cells of an STC vertex [R, C] or [R, C, h]."""
    R, C = int(v[0]), int(v[1])
    rows = (2 * R + int(v[2]),) if len(v) > 2 else (2 * R, 2 * R + 1)
    rr, cc = free.shape
    return [(r, c) for r in rows for c in (2 * C, 2 * C + 1)
            if 0 <= r < rr and 0 <= c < cc and free[r, c]]


def vertex_centre(free: np.ndarray, v) -> tuple[float, float] | None:
    """(x, y) = (col, row) mean of the vertex's free cell centres."""
    cells = vertex_cells(free, v)
    if not cells:
        return None
    return (sum(c for _, c in cells) / len(cells), sum(r for r, _ in cells) / len(cells))


def robot_region(free: np.ndarray, robot: dict) -> list[tuple[int, int]]:
    """Cells of the robot's tree vertices; its path cells if the tree is empty."""
    tree = robot.get("tree") or []
    if not tree:
        return [(int(r), int(c)) for r, c in robot.get("path") or []]
    cells: set[tuple[int, int]] = set()
    for u, v in tree:
        cells.update(vertex_cells(free, u))
        cells.update(vertex_cells(free, v))
    return sorted(cells)


def map_rgb(free: np.ndarray) -> np.ndarray:
    """(rows, cols, 3) float image: free white, blocked dark."""
    img = np.empty(free.shape + (3,))
    img[free] = FREE_RGB
    img[~free] = BLOCKED_RGB
    return img


def plan_title(plan: dict) -> str:
    robots = plan.get("robots") or []
    alive = sum(1 for r in robots if r.get("alive", True))
    parts = [str(plan["map"].get("name", "map")),
             f"{len(robots)} robots" + (f" ({alive} alive)" if alive != len(robots) else "")]
    m = plan.get("metrics") or {}
    if m.get("makespan") is not None:
        parts.append(f"makespan {m['makespan']}")
    if m.get("lower_bound") is not None:
        parts.append(f"LB {float(m['lower_bound']):.1f}")
    return " | ".join(parts)


def _panel_size(rows: int, cols: int) -> tuple[int, int]:
    """Pixel size of one panel: ~12 px per cell, longest side 400..900 px."""
    side = int(np.clip(12 * max(rows, cols), 400, 900))
    scale = side / max(rows, cols)
    return max(int(round(cols * scale)), 40), max(int(round(rows * scale)), 40)


MARGIN, TOP = 20, 60  # px: around/between panels; title band


def figure_size(rows: int, cols: int) -> tuple[int, int]:
    """(width, height) in pixels of the PNG render_plan writes."""
    pw, ph = _panel_size(rows, cols)
    return 2 * pw + 3 * MARGIN, ph + MARGIN + TOP


def render_plan(plan: dict, out_png: str | Path, *, title: str | None = None) -> None:
    """Write a two-panel PNG: regions + trees (left), paths (right)."""
    free = free_mask(plan)
    rows, cols = free.shape
    robots = plan.get("robots") or []
    colours = robot_colours(len(robots))

    pw, ph = _panel_size(rows, cols)
    W, H = figure_size(rows, cols)
    # +1e-3: Agg truncates width*dpi, so nudge to land on exact pixel counts.
    fig = Figure(figsize=((W + 1e-3) / DPI, (H + 1e-3) / DPI), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.patch.set_facecolor("white")

    cell_pt = pw / cols * 72 / DPI  # one cell in points: sizes follow the map scale
    lw = float(np.clip(0.3 * cell_pt, 0.3, 2.5))
    marker = float(np.clip(0.9 * cell_pt, 3.0, 9.0))
    # On big maps lines are ~1 px: antialiasing them mostly bloats the PNG
    # (thousands of blended colours), so it is switched off there.
    smooth = pw / cols >= 6

    y0 = MARGIN / H
    axes = [fig.add_axes((x / W, y0, pw / W, ph / H))
            for x in (MARGIN, 2 * MARGIN + pw)]
    extent = (-0.5, cols - 0.5, rows - 0.5, -0.5)

    # Left: shaded regions, then trees.
    base = map_rgb(free)
    regions = base.copy()
    for colour, rob in zip(colours, robots):
        cells = robot_region(free, rob)
        if cells:
            rr, cc = np.array(cells).T
            keep = free[rr, cc]  # never paint over an obstacle
            rr, cc = rr[keep], cc[keep]
            regions[rr, cc] = 0.65 * np.asarray(FREE_RGB) + 0.35 * colour
    axes[0].imshow(regions, origin="upper", extent=extent, interpolation="nearest")
    tree_segs, tree_cols = [], []
    for colour, rob in zip(colours, robots):
        for u, v in rob.get("tree") or []:
            a, b = vertex_centre(free, u), vertex_centre(free, v)
            if a is not None and b is not None:
                tree_segs.append((a, b))
                tree_cols.append(colour)
    if tree_segs:
        axes[0].add_collection(LineCollection(tree_segs, colors=tree_cols, linewidths=lw,
                                              capstyle="round", antialiaseds=smooth))

    # Right: one polyline per robot (one collection: fast for ~50k cells).
    axes[1].imshow(base, origin="upper", extent=extent, interpolation="nearest")
    paths, path_cols = [], []
    for colour, rob in zip(colours, robots):
        p = np.asarray(rob.get("path") or [], dtype=float).reshape(-1, 2)
        if len(p) > 1:
            paths.append(p[:, ::-1])  # [r, c] -> (x=c, y=r)
            path_cols.append(colour)
    if paths:
        axes[1].add_collection(LineCollection(paths, colors=path_cols, linewidths=lw,
                                              joinstyle="round", capstyle="round",
                                              antialiaseds=smooth))

    # Starts on both panels; dead robots as grey crosses.
    starts = np.asarray([r["start"] for r in robots], dtype=float).reshape(-1, 2)
    live = np.array([r.get("alive", True) for r in robots], dtype=bool)
    for ax in axes:
        if live.any():
            ax.scatter(starts[live, 1], starts[live, 0], s=marker ** 2, c=colours[live],
                       marker="o", edgecolors="black", linewidths=0.6, zorder=3)
        if (~live).any():
            ax.scatter(starts[~live, 1], starts[~live, 0], s=(1.3 * marker) ** 2,
                       c=[DEAD_RGB], marker="x", linewidths=max(lw, 1.0), zorder=4)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0].set_title("regions and spanning trees", fontsize=9)
    axes[1].set_title("paths", fontsize=9)
    # parse_math off: a map name is the user's text, and '$' would start mathtext
    fig.text(0.5, 1 - 12 / H, title if title is not None else plan_title(plan),
             ha="center", va="top", fontsize=11, parse_math=False)
    fig.savefig(str(out_png), dpi=DPI, format="png")
