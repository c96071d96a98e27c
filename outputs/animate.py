"""An animated GIF of the robots covering the map, step by step.

Each frame repaints one small RGB array (the cells covered so far, in each
robot's colour), moves one scatter of dots and changes the caption; nothing
is re-created.  Written through matplotlib's PillowWriter: no ffmpeg needed.

Two shortcuts keep a 256x256 / 100-robot / 200-frame GIF to a few seconds:
the map is upscaled with numpy and blitted 1:1 (matplotlib's image resampling
costs ~30 ms a frame), and frames are mapped onto one fixed palette of the
plan's colours instead of Pillow's adaptive quantization (~30 ms a frame).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.animation import PillowWriter
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from outputs.plot import BLOCKED_RGB, DEAD_RGB, FREE_RGB, free_mask, map_rgb, robot_colours

DPI = 100
MAX_SIDE = 600  # px, longest side of the GIF
BAND = 28       # px, caption strip above the map


def _layout(rows: int, cols: int) -> tuple[int, int, int, int]:
    """(gif width, gif height, map width, map height) in pixels."""
    s = min(MAX_SIDE / cols, (MAX_SIDE - BAND) / rows)
    iw, ih = max(1, round(cols * s)), max(1, round(rows * s))
    # Minimums keep the caption legible on very thin maps.
    return max(iw, 160), max(ih, 40) + BAND, iw, ih


def gif_size(rows: int, cols: int) -> tuple[int, int]:
    """(width, height) in pixels of the GIF for a rows x cols map."""
    return _layout(rows, cols)[:2]


def frame_times(makespan: int, max_frames: int) -> list[int]:
    """Time step shown by each frame: every ceil(makespan/max_frames) steps,
    always ending on the makespan (the last frame shows everything)."""
    if makespan <= 0:
        return [0]
    step = math.ceil(makespan / max(1, max_frames))
    return [min((k + 1) * step, makespan) for k in range(math.ceil(makespan / step))]


class _Blit(Artist):
    """Draws a uint8 RGBA array 1:1 at a fixed pixel position (no resampling)."""

    def __init__(self, x0: int, y0: int):
        super().__init__()
        self.x0, self.y0, self.rgba = x0, y0, None

    def draw(self, renderer):
        gc = renderer.new_gc()
        renderer.draw_image(gc, self.x0, self.y0, self.rgba)
        gc.restore()


class _PaletteWriter(PillowWriter):
    """PillowWriter that maps each frame onto a fixed palette."""

    def __init__(self, palette: Image.Image, **kw):
        super().__init__(**kw)
        self._palette = palette

    def grab_frame(self, **savefig_kwargs):
        self.fig.canvas.draw()
        rgb = np.asarray(self.fig.canvas.buffer_rgba())[..., :3]
        self._frames.append(Image.fromarray(rgb).quantize(
            palette=self._palette, dither=Image.Dither.NONE))


def _palette_image(colours: np.ndarray) -> Image.Image:
    """Map + robot colours + tints + a grey ramp (text, dot edges) <= 256."""
    greys = np.linspace(0, 1, 24)[:, None].repeat(3, 1)
    tints = 0.4 * np.asarray(FREE_RGB) + 0.6 * colours
    cols = np.vstack([[FREE_RGB, BLOCKED_RGB, DEAD_RGB], colours, tints, greys])
    u8 = np.unique(np.round(cols * 255).astype(np.uint8), axis=0)[:256]
    pal = Image.new("P", (1, 1))
    pal.putpalette(u8.flatten().tolist() + [0] * (768 - 3 * len(u8)))
    return pal


def write_gif(plan: dict, out_gif: str | Path, *, max_frames: int = 200, fps: int = 10) -> int:
    """Write the coverage animation; returns the number of frames written."""
    free = free_mask(plan)
    rows, cols = free.shape
    robots = plan.get("robots") or []
    colours = robot_colours(len(robots))
    paths = [np.asarray(r.get("path") or [], dtype=int).reshape(-1, 2) for r in robots]
    makespan = max((len(p) for p in paths), default=0)
    times = frame_times(makespan, max_frames)

    W, H, iw, ih = _layout(rows, cols)
    x0, y0 = (W - iw) // 2, (H - BAND - ih) // 2  # map box, from the bottom-left
    # +1e-3: Agg and PillowWriter truncate inches*dpi to whole pixels.
    fig = Figure(figsize=((W + 1e-3) / DPI, (H + 1e-3) / DPI), dpi=DPI)
    FigureCanvasAgg(fig)
    fig.patch.set_facecolor("white")
    blit = _Blit(x0, y0)
    blit.set_zorder(-1)  # under the axes holding the dots
    fig.add_artist(blit)
    ax = fig.add_axes((x0 / W, y0 / H, iw / W, ih / H))
    ax.set_axis_off()
    ax.patch.set_visible(False)
    ax.set_xlim(-0.5, cols - 0.5)
    ax.set_ylim(rows - 0.5, -0.5)

    img = (map_rgb(free) * 255).round().astype(np.uint8)
    # Covered cells: the robot colour softened, so the full-colour dots stand out.
    tint = (255 * (0.4 * np.asarray(FREE_RGB) + 0.6 * colours)).round().astype(np.uint8)
    # Nearest cell of each output pixel; rows reversed because the renderer
    # fills the image from the bottom up.
    up_r = (np.arange(ih) * rows // ih)[::-1]
    up_c = np.arange(iw) * cols // iw

    cell_px = min(iw / cols, ih / rows)
    dot = float(np.clip(0.9 * cell_px, 3.0, 10.0)) * 72 / DPI  # diameter in points
    moving = [i for i, p in enumerate(paths) if len(p)]
    dots = ax.scatter(np.zeros(len(moving)), np.zeros(len(moving)), s=dot ** 2,
                      c=colours[moving] if moving else None, edgecolors="black",
                      linewidths=0.4, zorder=3)
    dead = [r["start"] for r in robots if not r.get("alive", True)]
    if dead:
        d = np.asarray(dead, dtype=float)
        ax.scatter(d[:, 1], d[:, 0], s=(1.3 * dot) ** 2, c=[DEAD_RGB], marker="x",
                   linewidths=1.0, zorder=4)
    name = plan["map"].get("name", "map")
    # parse_math off: the map name is the user's text ('$' would start mathtext)
    caption = fig.text(0.5, 1 - 6 / H, "", ha="center", va="top", fontsize=10,
                       parse_math=False)

    writer = _PaletteWriter(_palette_image(colours), fps=fps)
    rgba = np.full((ih, iw, 4), 255, np.uint8)
    prev = 0
    with writer.saving(fig, str(out_gif), dpi=DPI):
        for t in times:
            # Paint only the cells entered since the previous frame.
            for i in moving:
                seg = paths[i][prev:t]
                if len(seg):
                    img[seg[:, 0], seg[:, 1]] = tint[i]
            rgba[..., :3] = img[up_r[:, None], up_c[None, :]]
            blit.rgba = rgba
            if moving:
                dots.set_offsets([paths[i][min(t, len(paths[i])) - 1][::-1] for i in moving])
            # The caption changes every frame, which also stops Pillow from
            # merging identical frames (the frame count stays as returned).
            caption.set_text(f"{name}   t = {t} / {makespan}")
            writer.grab_frame()
            prev = t
    return len(times)
