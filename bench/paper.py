"""The paper's figures (section 4): Table 2's environments and Table 3's
classes with the paper's A-STC columns, and how closely ours must agree."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .rows import Row


class BenchError(RuntimeError):
    """The bench's inputs disagree with the paper (e.g. a lower bound)."""


# -- the paper's figures ---------------------------------------------------------

# Table 2 (A-STC columns): environment, robots, space size, LB (s), makespan (s), Rc.
# The paper chooses the robot with the minimum estimated cost as auctioneer here.
PAPER_TABLE2 = (
    ("free", 2, "20x20", 2.000e2, 2.000e2, 0.0),
    ("free", 6, "40x40", 2.667e2, 2.680e2, 0.0),
    ("free", 8, "40x40", 2.000e2, 2.040e2, 0.0),
    ("outdoor", 4, "30x30", 1.845e2, 2.440e2, 2.683e-1),
    ("outdoor", 6, "40x40", 2.127e2, 2.980e2, 3.668e-1),
    ("outdoor", 8, "40x40", 1.595e2, 2.340e2, 4.013e-1),
    ("bar-maze", 3, "30x30", 2.480e2, 2.760e2, 9.812e-2),
    ("bar-maze", 6, "30x30", 1.240e2, 1.380e2, 7.527e-2),
    ("office", 4, "40x40", 3.178e2, 3.760e2, 1.660e-1),
    ("office", 6, "40x40", 2.118e2, 2.480e2, 1.660e-1),
    ("office", 8, "40x40", 1.589e2, 1.880e2, 1.715e-1),
    ("living-room", 2, "20x20", 1.515e2, 1.620e2, 6.271e-2),
    ("living-room", 4, "20x20", 7.575e1, 8.400e1, 7.591e-2),
    ("circular-maze", 2, "30x30", 3.290e2, 3.920e2, 1.626e-1),
    ("circular-maze", 8, "30x30", 8.225e1, 1.120e2, 1.748e-1),
)


# Our built-in map for each Table 2 environment and size.
BUILTIN_FOR = {("free", "20x20"): "free", ("free", "40x40"): "free-40",
               ("outdoor", "30x30"): "outdoor", ("outdoor", "40x40"): "outdoor-40",
               ("bar-maze", "30x30"): "bar-maze", ("office", "40x40"): "office",
               ("living-room", "20x20"): "living-room",
               ("circular-maze", "30x30"): "circular-maze"}


# Table 3 (A-STC columns): scale, robots, rows, cols, blocked cells, LB (s),
# makespan (s), running time (s).  Each robot is auctioneer in turn here.
PAPER_TABLE3 = (
    ("small", 2, 20, 20, 0, 2.000e2, 2.000e2, 4.000e-3),
    ("small", 7, 30, 30, 0, 1.285e2, 1.320e2, 1.800e-2),
    ("small", 5, 16, 16, 20, 4.720e1, 4.800e1, 1.000e-3),
    ("small", 7, 30, 40, 164, 1.480e2, 1.760e2, 4.200e-2),
    ("medium", 10, 64, 44, 0, 2.816e2, 2.840e2, 2.500e-1),
    ("medium", 15, 64, 64, 0, 2.730e2, 2.760e2, 1.100e-1),
    ("medium", 20, 64, 64, 0, 2.048e2, 2.080e2, 2.220e-1),
    ("medium", 10, 64, 48, 320, 2.752e2, 2.800e2, 8.200e-2),
    ("medium", 15, 64, 64, 640, 2.304e2, 2.440e2, 6.130e-1),
    ("medium", 20, 64, 64, 1272, 1.412e2, 1.640e2, 2.860e-1),
    ("large", 40, 80, 80, 0, 1.600e2, 2.040e2, 1.016e0),
    ("large", 60, 100, 100, 0, 1.667e2, 1.840e2, 1.737e0),
    ("large", 80, 100, 100, 0, 1.250e2, 1.440e2, 1.126e0),
    ("large", 40, 80, 80, 1204, 1.299e2, 1.520e2, 5.750e-1),
    ("large", 60, 100, 100, 1612, 1.398e2, 1.760e2, 3.956e0),
    ("large", 80, 100, 100, 1612, 1.049e2, 1.200e2, 7.130e-1),
)

QUICK_TABLE3 = (0, 2, 3, 4, 9, 14)



def digits4_unit(x: float) -> float:
    """One unit in the 4th significant digit of x (the paper prints 4 digits)."""
    if x == 0:
        return 1e-12
    return 10.0 ** (math.floor(math.log10(abs(x))) - 3)


def same_to_4_digits(ours: float, paper: float) -> bool:
    """The paper's 4-digit figure is ours rounded or truncated (900/7 = 128.57
    is printed 1.285e2)."""
    return abs(ours - paper) < digits4_unit(paper) * (1 + 1e-9)


def check_paper_lb(row: Row, lb: float) -> None:
    paper = row.paper.get("lower_bound")
    if paper is not None and not same_to_4_digits(lb, paper):
        raise BenchError(f"{row.id}: our lower bound {lb:.4f} is not the paper's {paper:.4g}")
