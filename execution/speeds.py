"""Mixed fleets: time on a timed path, and the bounds measured in time.

The project counts a path's length in cells, its start included (the
plan's makespan, ``stc.metrics``), and its lower bound as free cells per
robot.  With speeds (cells/s) the same units become seconds: each cell
costs ``1/speed``.  ``path_time`` is that measure (what bids and the
makespan compare); ``arrival_time`` is when the robot enters its last cell
on the mission clock (the start at t=0, one step per ``1/speed``), which is
what the timeline shows.
"""
from __future__ import annotations

from typing import Sequence


def check_speed(v: float) -> float:
    if not v > 0:
        raise ValueError(f"speed must be positive, not {v!r}")
    return float(v)


def path_time(path: Sequence, speed: float) -> float:
    """The path's length in cells over the speed: the makespan's unit, in s."""
    return len(path) / check_speed(speed)


def arrival_time(path: Sequence, speed: float) -> float:
    """Mission time at which the robot enters the path's last cell."""
    return max(0, len(path) - 1) / check_speed(speed)


def makespan_time(paths: Sequence[Sequence], speeds: Sequence[float]) -> float:
    """The fleet's makespan in s: its slowest robot's ``path_time``."""
    if len(paths) != len(speeds):
        raise ValueError(f"{len(paths)} paths but {len(speeds)} speeds")
    return max((path_time(p, v) for p, v in zip(paths, speeds)), default=0.0)


def speed_weighted_lower_bound(free_cells: int, speeds: Sequence[float]) -> float:
    """No fleet covers ``free_cells`` faster than all its speeds together:
    free cells / total speed (s).  With unit speeds, the paper's LB."""
    if not speeds:
        raise ValueError("no robots")
    return free_cells / sum(check_speed(v) for v in speeds)


def fair_shares(free_cells: int, speeds: Sequence[float]) -> list[float]:
    """Cells each robot covers when all finish together: in proportion to speed."""
    total = sum(check_speed(v) for v in speeds)
    return [free_cells * v / total for v in speeds]


def ideal_completion(t_fail: float, cells_left: int, survivor_speeds: Sequence[float]) -> float:
    """The issue's ideal after a failure at ``t_fail``: the remaining cells
    shared by the survivors at their total speed, with no travel."""
    return t_fail + speed_weighted_lower_bound(cells_left, survivor_speeds)


def parse_speeds(text: str, robots: int) -> list[float]:
    """``--speeds v0,v1,...``: one positive speed per robot, or one for all.
    Raises ValueError with a one-line reason."""
    try:
        vals = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"bad --speeds {text!r}: comma-separated numbers (cells/s)") from None
    if len(vals) == 1:
        vals = vals * robots
    if len(vals) != robots:
        raise ValueError(f"--speeds gives {len(vals)} speeds for {robots} robots")
    for v in vals:
        if not (v > 0 and v != float("inf")):
            raise ValueError(f"bad speed {v!r} in --speeds: positive and finite (cells/s)")
    return vals
