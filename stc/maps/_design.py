"""Draws the built-in maps into data/*.txt (run: python -m stc.maps._design).

Kept so the maps can be re-derived and changed on purpose; the committed
.txt files are what the planner reads.  Obstacles sit at odd offsets and have
odd sizes, so many 2x2 mega cells are only partly blocked: that is the case
A-STC is about.  The tests check sizes, free counts and connectivity.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


class Canvas:
    """A blocked-cell drawing board; True = blocked."""

    def __init__(self, rows: int, cols: int):
        self.b = np.zeros((rows, cols), dtype=bool)

    def rect(self, r, c, h, w, value=True):
        self.b[r:r + h, c:c + w] = value

    def cells(self, pts):
        for r, c in pts:
            self.b[r, c] = True

    def stamp(self, r, c, art):
        for i, row in enumerate(art):
            for j, ch in enumerate(row):
                if ch == "#":
                    self.b[r + i, c + j] = True

    def text(self) -> str:
        return "".join("".join("#" if x else "." for x in row) + "\n" for row in self.b)


def living_room() -> Canvas:
    cv = Canvas(20, 20)
    cv.rect(0, 3, 1, 9)      # bookshelf on the top wall
    cv.rect(3, 4, 3, 5)      # dining table ...
    cv.cells([(2, 5), (2, 7), (6, 5), (6, 7)])  # ... and its chairs
    cv.rect(3, 15, 2, 2)     # armchair
    cv.rect(7, 19, 7, 1)     # TV cabinet on the right wall
    cv.rect(9, 7, 3, 5)      # coffee table
    cv.rect(15, 1, 2, 7)     # sofa seat ...
    cv.rect(11, 1, 4, 1)     # ... and its arm
    cv.rect(13, 13, 2, 2)    # side table
    cv.rect(19, 11, 1, 7)    # kitchen counter
    cv.rect(1, 0, 8, 1)      # cabinet on the left wall
    cv.cells([(17, 17), (1, 17)])                        # plants
    cv.cells([(6, 12), (7, 13), (16, 10), (17, 11)])     # lamps, speakers (diagonal pairs)
    return cv


def bar_maze() -> Canvas:
    # Bars on odd rows, alternately fixed to the left and right walls, each
    # with a hook at its free end; the gaps are where the path turns.
    cv = Canvas(30, 30)
    left = iter([22, 20, 22, 20])
    for i, row in enumerate(range(3, 28, 4)):
        if i % 2 == 0:
            n = next(left)
            cv.rect(row, 0, 1, n)
            cv.cells([(row - 1, n - 1)])
        else:
            cv.rect(row, 9, 1, 21)
            cv.cells([(row - 1, 9)])
    cv.cells([(16, 14), (17, 15)])  # a post and its shadow, diagonal in one mega cell
    return cv


def circular_maze() -> Canvas:
    # Three rings round the centre, each with openings, plus radial walls
    # that turn the bands between rings into C-shaped paths.
    cv = Canvas(30, 30)
    rings = [(4.0, [90]), (8.5, [270, 20]), (13.0, [180, 0])]  # radius, opening angles
    thick, half_gap = 1.5, 1.6                                 # cells
    for r in range(30):
        for c in range(30):
            dx, dy = c - 14.5, 14.5 - r
            d, ang = math.hypot(dx, dy), math.degrees(math.atan2(dy, dx)) % 360
            for rad, opens in rings:
                near = abs(d - rad) < thick / 2
                gap = any(abs((ang - a + 180) % 360 - 180) * math.pi / 180 * rad < half_gap
                          for a in opens)
                if near and not gap:
                    cv.b[r, c] = True
    cv.cells([(7, 22), (6, 23), (18, 11), (19, 10), (18, 19), (19, 20)])  # radial walls
    cv.cells([(14, 14), (14, 15), (15, 14)])                              # centre post
    return cv


TREE = [".#.", "###", ".#."]
SAPLING = ["#"]
BUSH = ["#.", ".#"]            # two shrubs, diagonal
ROCK = ["##.", "###", ".##"]
BOULDER = [".##", "###", "##."]
LOG = ["####"]
POND = ["..####..", ".######.", "########", ".######.", "..###..."]
LAKE = ["...#####...", ".#########.", "###########", "###########",
        ".#########.", "..#######..", "....###...."]
THICKET = [".##.", "####", "###.", ".#.."]
RIDGE = ["##......", ".###....", "...###..", ".....###"]


def outdoor() -> Canvas:
    cv = Canvas(30, 30)
    for art, r, c in [
        (POND, 3, 17), (TREE, 1, 3), (TREE, 5, 9), (ROCK, 9, 1), (SAPLING, 2, 13),
        (BUSH, 10, 14), (BOULDER, 11, 23), (TREE, 13, 7), (LOG, 15, 15), (TREE, 17, 25),
        (ROCK, 19, 3), (TREE, 21, 13), (BUSH, 20, 18), (POND, 23, 5), (BOULDER, 25, 19),
        (TREE, 25, 25), (SAPLING, 27, 1), (SAPLING, 17, 11), (TREE, 7, 27), (BUSH, 0, 24),
        (BOULDER, 15, 1), (TREE, 9, 18), (ROCK, 27, 10), (TREE, 13, 27), (LOG, 28, 20),
        (SAPLING, 19, 9), (SAPLING, 23, 27), (BUSH, 5, 1),
    ]:
        cv.stamp(r, c, art)
    return cv


def outdoor_40() -> Canvas:
    cv = Canvas(40, 40)
    for art, r, c in [
        (LAKE, 5, 21), (POND, 27, 3), (THICKET, 1, 3), (TREE, 3, 11), (ROCK, 9, 5),
        (BOULDER, 13, 13), (TREE, 11, 33), (BUSH, 0, 16), (SAPLING, 7, 17), (TREE, 17, 1),
        (LOG, 15, 21), (THICKET, 19, 27), (ROCK, 21, 9), (TREE, 23, 17), (BUSH, 24, 22),
        (BOULDER, 29, 29), (TREE, 31, 13), (ROCK, 35, 21), (SAPLING, 33, 37), (TREE, 35, 33),
        (BUSH, 36, 8), (LOG, 38, 1), (TREE, 1, 35), (SAPLING, 13, 1), (ROCK, 25, 35),
        (BOULDER, 17, 37), (TREE, 29, 23), (BUSH, 10, 28), (THICKET, 33, 15),
        (POND, 33, 25), (RIDGE, 1, 22), (RIDGE, 14, 4), (TREE, 5, 6), (TREE, 8, 13),
        (TREE, 27, 15), (TREE, 26, 27), (TREE, 14, 30), (TREE, 21, 34), (BOULDER, 3, 31),
        (ROCK, 30, 37), (LOG, 26, 10), (BOULDER, 11, 17),
    ]:
        cv.stamp(r, c, art)
    cv.cells([(33, 15)])  # the thicket would otherwise enclose a one-cell pocket
    return cv


def office() -> Canvas:
    # A corridor (rows 16-22) between 1-cell walls on rows 15 and 23; rooms
    # above and below split by 1-cell walls on odd columns; 3-wide doors.
    cv = Canvas(40, 40)
    cv.rect(15, 0, 1, 40)
    cv.rect(23, 0, 1, 40)
    for c in (9, 19, 29):
        cv.rect(0, c, 15, 1)
    for c in (13, 27):
        cv.rect(24, c, 16, 1)
    for c in (3, 13, 23, 33):
        cv.rect(15, c, 1, 3, value=False)   # doors of the upper rooms
    for c in (5, 19, 33):
        cv.rect(23, c, 1, 3, value=False)   # doors of the lower rooms
    for c0 in (0, 10, 20, 30):              # upper rooms: cabinet, two desk rows, chairs
        cv.rect(0, c0 + 1, 1, 5)
        cv.rect(5, c0 + 1, 1, 5)
        cv.rect(9, c0 + 3, 1, 5)
        cv.cells([(6, c0 + 2), (6, c0 + 4), (10, c0 + 4), (10, c0 + 6)])
    for c0 in (0, 14, 28):                  # lower rooms: meeting table, chairs, cabinet
        cv.rect(29, c0 + 3, 3, 7)
        cv.cells([(r, c0 + c) for r in (28, 32) for c in (4, 6, 8)])
        cv.rect(39, c0 + 1, 1, 7)
    cv.cells([(17, 1), (21, 38), (19, 19), (19, 20)])  # plants, water cooler
    cv.rect(17, 30, 1, 7)                               # a bench in the corridor
    cv.cells([(24, 0), (25, 1), (24, 36), (25, 37)])    # plants in room corners
    return cv


DESIGNS = {
    "free": lambda: Canvas(20, 20),
    "free-40": lambda: Canvas(40, 40),
    "outdoor": outdoor,
    "outdoor-40": outdoor_40,
    "bar-maze": bar_maze,
    "office": office,
    "living-room": living_room,
    "circular-maze": circular_maze,
}


def main() -> None:
    out = Path(__file__).with_name("data")
    out.mkdir(exist_ok=True)
    for name, make in DESIGNS.items():
        cv = make()
        (out / f"{name}.txt").write_text(cv.text())
        print(f"{name}: {cv.b.shape[0]}x{cv.b.shape[1]}, {int((~cv.b).sum())} free")


if __name__ == "__main__":
    main()
