"""The grid map: which unit cells are free, plus an optional metric frame."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True, eq=False)
class GridMap:
    """A grid of unit cells of the robot's coverage size D.

    ``free[r, c]`` is True for a free cell; row 0 is the top row, as in the
    map's text.  ``resolution_m`` is the side of one cell in metres and
    ``origin_m`` the (x, y) in metres of the grid's lower-left corner (the
    outer corner of cell ``[rows-1, 0]``), when the map has a metric frame.
    """

    name: str
    free: np.ndarray
    resolution_m: float | None = None
    origin_m: tuple[float, float] | None = None
    default_robots: int | None = None
    default_starts: tuple[tuple[int, int], ...] | None = None
    source: str | None = field(default=None)

    @property
    def rows(self) -> int:
        return int(self.free.shape[0])

    @property
    def cols(self) -> int:
        return int(self.free.shape[1])

    def grid_strings(self) -> list[str]:
        """One string per row: '.' free, '#' blocked (the plan format)."""
        return ["".join("." if f else "#" for f in row) for row in self.free]

    def cell_to_metres(self, r: int, c: int) -> tuple[float, float]:
        """Centre of cell [r, c] in the map frame (x right, y up)."""
        if self.resolution_m is None or self.origin_m is None:
            raise ValueError("map has no metric frame")
        res = self.resolution_m
        ox, oy = self.origin_m
        return (ox + (c + 0.5) * res, oy + (self.rows - 1 - r + 0.5) * res)
