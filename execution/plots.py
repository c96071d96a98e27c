"""Pictures of a mission, from its timeline and failures alone.

``plot_coverage``: covered % against mission time (one line), a vertical
marker and a label at each failure, optionally the ideal line (every robot
covering a new cell per step until its failure).  matplotlib's Figure with
the Agg canvas: no pyplot state.

``write_mission_gif``: the map, each covered cell shaded in the colour of
the robot that entered it first, the robots as dots, a lost robot as a grey
cross where it stopped.  Frames are painted with numpy and Pillow (no
matplotlib per frame) on one fixed palette, at most ``max_frames`` of them
over the mission, the map upscaled to at most ``MAX_SIDE`` px: a few
hundred KiB for a big map.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image, ImageDraw

from outputs.plot import BLOCKED_RGB, DEAD_RGB, FREE_RGB, robot_colours
from stc.metrics import reachable_cells

from .mission import curve_of
from .timeline import Entry, Failure

DPI = 100
MAX_SIDE = 600   # px, the GIF's longest side
BAND = 22        # px, the GIF's caption strip


def _plain(s: str) -> str:
    """A user string as matplotlib text: no mathtext ($...$)."""
    return s.replace("$", r"\$")


def coverage_curve(entries: Sequence[Entry], free: np.ndarray,
                   starts: Sequence[tuple[int, int]]) -> list[tuple[float, float]]:
    """(t, covered fraction of the cells reachable from ``starts``) at each
    newly covered cell, in time order."""
    free = np.asarray(free, dtype=bool)
    reach = reachable_cells(free, [tuple(s) for s in starts])
    first: dict[tuple[int, int], float] = {}
    for e in entries:
        c = (e.row, e.col)
        if 0 <= e.row < free.shape[0] and 0 <= e.col < free.shape[1] and reach[c]:
            first[c] = min(e.t, first.get(c, math.inf))
    return curve_of(sorted(first.values()), int(reach.sum()))


def ideal_curve(reachable: int, speeds: dict[int, float], failures: Sequence[Failure],
                horizon: float, starts: int | None = None) -> list[tuple[float, float]]:
    """Every live robot covering a new cell per 1/speed, from its start, until
    it fails: the best any plan can do (piecewise linear, capped at 100 %)."""
    died = {f.robot: f.t for f in failures}
    n0 = len(speeds) if starts is None else starts
    knots = sorted({0.0, horizon, *(t for t in died.values() if t < horizon)})
    out, cells = [], float(n0)
    for a, b in zip(knots, knots[1:]):
        out.append((a, min(1.0, cells / max(1, reachable))))
        rate = sum(v for r, v in speeds.items() if died.get(r, math.inf) > a)
        if rate > 0 and cells < reachable:
            t_full = a + (reachable - cells) / rate
            if t_full < b:
                out.append((t_full, 1.0))
        cells += rate * (b - a)
    out.append((horizon, min(1.0, cells / max(1, reachable))))
    return out


def plot_coverage(curve: Sequence[tuple[float, float]], failures: Sequence[Failure],
                  out_png: str | Path, *, ideal: Sequence[tuple[float, float]] | None = None,
                  title: str = "") -> Path:
    """Write the coverage-over-time PNG; returns its path."""
    fig = Figure(figsize=(8, 4.5), dpi=DPI)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    ts = [0.0] + [t for t, _ in curve]
    ys = [0.0] + [100 * f for _, f in curve]
    end = max([ts[-1]] + [f.t for f in failures] + ([ideal[-1][0]] if ideal else []))
    ts.append(end)
    ys.append(ys[-1])
    ax.step(ts, ys, where="post", color="tab:blue", linewidth=1.5, label="covered")
    if ideal:
        ax.plot([t for t, _ in ideal], [100 * f for _, f in ideal], color="grey",
                linestyle="--", linewidth=1.0, label="ideal")
    for k, f in enumerate(sorted(failures)):
        ax.axvline(f.t, color="tab:red", linewidth=0.8, linestyle=":")
        # Labels stagger down the plot so that close failures stay legible.
        ax.text(f.t, 98 - 7 * (k % 6), _plain(f" robot {f.robot} {f.kind}"), color="tab:red",
                fontsize=8, va="top", ha="left")
    ax.set_xlim(0, max(end, 1e-9))
    ax.set_ylim(0, 101)
    ax.set_xlabel("mission time (s)")
    ax.set_ylabel("covered (% of reachable free cells)")
    if title:
        ax.set_title(_plain(title), fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    out_png = Path(out_png)
    fig.savefig(str(out_png), dpi=DPI, format="png")
    return out_png


def frame_times(events: Sequence[float], max_frames: int) -> list[float]:
    """The mission times the frames show: every time something happens when
    that is at most ``max_frames`` times, else evenly spaced to the last."""
    ts = sorted(set(events))
    if len(ts) <= max(1, max_frames):
        return ts or [0.0]
    n = max(1, max_frames)
    return [ts[-1] * (k + 1) / n for k in range(n)]


def _decimals(times: Sequence[float]) -> int:
    """Decimals that tell consecutive frame times apart (each frame's caption
    differs, so Pillow merges no frames and the count stays as returned)."""
    gap = min((b - a for a, b in zip(times, times[1:])), default=1.0)
    return max(1, min(6, math.ceil(-math.log10(gap)) + 1)) if gap > 0 else 6


def _u8(rgb) -> np.ndarray:
    return np.round(np.asarray(rgb, dtype=float) * 255).astype(np.uint8)


def write_mission_gif(entries: Sequence[Entry], free: np.ndarray, robots: int,
                      failures: Sequence[Failure], out_gif: str | Path, *, name: str = "",
                      max_frames: int = 200, fps: int = 10) -> int:
    """Write the mission GIF; returns the number of frames written."""
    free = np.asarray(free, dtype=bool)
    rows, cols = free.shape
    s = max(1, min(MAX_SIDE // max(cols, 1), (MAX_SIDE - BAND) // max(rows, 1)))
    W, H = max(cols * s, 200), rows * s + BAND
    colours = robot_colours(robots)
    tint = _u8(0.45 * np.asarray(FREE_RGB) + 0.55 * colours)
    dot = _u8(colours)
    grey = _u8(DEAD_RGB)
    palette = np.vstack([_u8([FREE_RGB, BLOCKED_RGB, DEAD_RGB, (0, 0, 0)]), tint, dot])
    pal = Image.new("P", (1, 1))
    uniq = np.unique(palette, axis=0)[:256]
    pal.putpalette(uniq.flatten().tolist() + [0] * (768 - 3 * len(uniq)))

    es = sorted(entries)
    times = frame_times([e.t for e in es] + [f.t for f in failures], max_frames)
    dec = _decimals(times)
    died = {}
    for f in failures:
        died[f.robot] = min(f.t, died.get(f.robot, f.t))
    cells = np.where(free[..., None], _u8(FREE_RGB), _u8(BLOCKED_RGB)).astype(np.uint8)
    painted = np.zeros(free.shape, dtype=bool)
    pos: dict[int, tuple[int, int]] = {}
    x0 = (W - cols * s) // 2
    frames: list[Image.Image] = []
    k = 0
    r_dot = max(1.5, 0.45 * s)
    for t in times:
        while k < len(es) and es[k].t <= t:
            e = es[k]
            k += 1
            if not (0 <= e.row < rows and 0 <= e.col < cols) or not 0 <= e.robot < robots:
                continue
            pos[e.robot] = (e.row, e.col)
            if free[e.row, e.col] and not painted[e.row, e.col]:
                painted[e.row, e.col] = True
                cells[e.row, e.col] = tint[e.robot]
        img = Image.new("RGB", (W, H), (255, 255, 255))
        img.paste(Image.fromarray(np.repeat(np.repeat(cells, s, 0), s, 1)), (x0, BAND))
        d = ImageDraw.Draw(img)
        for r, (row, col) in sorted(pos.items()):
            cx, cy = x0 + (col + 0.5) * s, BAND + (row + 0.5) * s
            if died.get(r, math.inf) <= t:
                q = r_dot * 1.2
                w = max(1, s // 4)
                d.line((cx - q, cy - q, cx + q, cy + q), fill=tuple(grey), width=w)
                d.line((cx - q, cy + q, cx + q, cy - q), fill=tuple(grey), width=w)
            else:
                d.ellipse((cx - r_dot, cy - r_dot, cx + r_dot, cy + r_dot),
                          fill=tuple(int(v) for v in dot[r]), outline=(0, 0, 0))
        alive = sum(1 for r in range(robots) if died.get(r, math.inf) > t)
        pct = 100 * painted.sum() / max(1, int(free.sum()))
        d.text((4, 4), f"{name}  t = {t:.{dec}f} s  covered {pct:.0f} %  alive {alive}/{robots}",
               fill=(0, 0, 0))
        frames.append(img.quantize(palette=pal, dither=Image.Dither.NONE))
    out_gif = Path(out_gif)
    frames[0].save(str(out_gif), save_all=True, append_images=frames[1:],
                   duration=max(20, round(1000 / fps)), loop=0)
    return len(frames)
