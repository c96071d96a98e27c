"""The paper's figures of merit (section 4), computed from paths alone."""
from __future__ import annotations

from collections import deque

import numpy as np

Cell = tuple[int, int]


def reachable_cells(free: np.ndarray, starts: list[Cell]) -> np.ndarray:
    """Free cells 4-connected to any of ``starts`` (the paper's G_f)."""
    rows, cols = free.shape
    seen = np.zeros_like(free, dtype=bool)
    q = deque()
    for s in starts:
        if free[s] and not seen[s]:
            seen[s] = True
            q.append(s)
    while q:
        r, c = q.popleft()
        for y in ((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1)):
            if 0 <= y[0] < rows and 0 <= y[1] < cols and free[y] and not seen[y]:
                seen[y] = True
                q.append(y)
    return seen


def free_pockets(free: np.ndarray, reachable: np.ndarray) -> list[int]:
    """Sizes of the free areas no robot can reach, largest first."""
    left = free & ~reachable
    sizes = []
    while left.any():
        r, c = (int(x) for x in np.argwhere(left)[0])
        comp = reachable_cells(left, [(r, c)])
        sizes.append(int(comp.sum()))
        left &= ~comp
    return sorted(sizes, reverse=True)


def compute_metrics(paths: list[list[Cell]], estimated: list[float], reachable_count: int,
                    alive_robots: int) -> dict[str, float]:
    """makespan, LB, C_r (Eq. 16), R_c (Eq. 17) and Br (Eq. 15)."""
    lengths = [len(p) for p in paths]
    makespan = max(lengths, default=0)
    covered = len({tuple(x) for p in paths for x in p})
    total = sum(lengths)
    est = max(estimated, default=0)
    return {
        "makespan": makespan,
        "lower_bound": reachable_count / alive_robots if alive_robots else 0.0,
        "coverage_rate": covered / reachable_count if reachable_count else 1.0,
        "repeated_coverage": (total - covered) / total if total else 0.0,
        "bias_ratio": (est - makespan) / makespan if makespan else 0.0,
    }
