"""Paths in metres for robot drivers: a CSV and nav_msgs/Path-shaped JSON.

Cell [r, c] maps to its centre in the map frame (x right, y up; the origin is
the grid's lower-left corner, row 0 the top row), as GridMap.cell_to_metres.
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

NO_FRAME = "plan has no metric frame: use a ROS map or --cell-size with --origin"


def _frame(plan: dict) -> tuple[float, float, float, int]:
    m = plan["map"]
    res, origin = m.get("resolution_m"), m.get("origin_m")
    if res is None or origin is None:
        raise ValueError(NO_FRAME)
    return float(res), float(origin[0]), float(origin[1]), int(m["rows"])


def waypoints(plan: dict) -> dict[int, list[tuple[float, float]]]:
    """Robot id -> (x, y) centres of its path cells, for alive robots with a path."""
    res, ox, oy, rows = _frame(plan)
    out: dict[int, list[tuple[float, float]]] = {}
    for rob in plan.get("robots") or []:
        path = rob.get("path") or []
        if path and rob.get("alive", True):
            out[int(rob["id"])] = [(ox + (c + 0.5) * res, oy + (rows - 1 - r + 0.5) * res)
                                   for r, c in path]
    return out


def write_paths_csv(plan: dict, path: str | Path) -> Path:
    """CSV `robot,seq,x,y`, one row per path cell, metres with 4 decimals."""
    wps = waypoints(plan)
    path = Path(path)
    with path.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["robot", "seq", "x", "y"])
        for rid, pts in wps.items():
            for seq, (x, y) in enumerate(pts):
                w.writerow([rid, seq, f"{x:.4f}", f"{y:.4f}"])
    return path


def _yaws(pts: list[tuple[float, float]]) -> list[float]:
    """Heading towards the next waypoint; the last keeps the previous one."""
    yaws = [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in zip(pts, pts[1:])]
    return yaws + [yaws[-1] if yaws else 0.0]


def nav_path(pts: list[tuple[float, float]], frame_id: str = "map") -> dict:
    """A nav_msgs/Path as a plain dict (stamps zero: the plan is timeless)."""
    header = {"frame_id": frame_id, "stamp": {"sec": 0, "nanosec": 0}}
    poses = [{"header": dict(header),
              "pose": {"position": {"x": x, "y": y, "z": 0.0},
                       "orientation": {"x": 0.0, "y": 0.0,
                                       "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}}}
             for (x, y), yaw in zip(pts, _yaws(pts))]
    return {"header": header, "poses": poses}


def write_nav_paths(plan: dict, out_dir: str | Path, frame_id: str = "map") -> list[Path]:
    """One `robot_<id>_path.json` per robot with a path; returns the files."""
    wps = waypoints(plan)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for rid, pts in wps.items():
        f = out_dir / f"robot_{rid}_path.json"
        f.write_text(json.dumps(nav_path(pts, frame_id)))
        files.append(f)
    return files
