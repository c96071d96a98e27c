"""A run's output directory: plan.json, plan.png, rosbag2/ and, when asked or
when the map has a metric frame, paths.csv, nav_paths/ and plan.gif."""
from __future__ import annotations

import json
import os
from pathlib import Path

from stc.errors import InputError


def check_out_dir(out: Path, option: str = "--out") -> None:
    """Refuse an output directory that cannot be one (a file, or under a file
    or an unwritable directory), so that it fails at once, not after a
    planning run that may take minutes."""
    out = Path(out)
    if out.exists():
        if not out.is_dir():
            raise InputError(f"{option}: {out} is a file, not a directory")
        if not os.access(out, os.W_OK | os.X_OK):
            raise InputError(f"{option}: {out}: directory not writable")
        return
    for parent in out.parents:  # the nearest existing ancestor decides
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{option}: cannot create {out}: {parent} is a file")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise InputError(f"{option}: cannot create {out}: {parent} is not writable")
            return


def write_plan(plan: dict, out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "plan.json"
    tmp = path.with_suffix(".json.tmp")
    # Written whole then renamed, so a reader never sees half a plan.
    tmp.write_text(json.dumps(plan, separators=(",", ":")) + "\n")
    tmp.replace(path)
    return path


def write_outputs(plan: dict, out: Path, *, animate: bool) -> list[Path]:
    """plan.json, plan.png; paths in metres when the map has a metric frame
    (paths.csv and one nav_msgs/Path JSON per robot); plan.gif on request.
    Returns what was written."""
    from .plot import render_plan

    written = [write_plan(plan, out)]
    render_plan(plan, out / "plan.png")
    written.append(out / "plan.png")
    from ros2.bag import write_rosbag   # /map and every /robot_<i>/plan, for ros2 bag and Foxglove

    written.append(write_rosbag(plan, out))
    if plan["map"]["resolution_m"] is not None and plan["map"]["origin_m"] is not None:
        from .waypoints import write_nav_paths, write_paths_csv

        written.append(write_paths_csv(plan, out / "paths.csv"))
        navs = write_nav_paths(plan, out / "nav_paths")
        if navs:
            written.append(out / "nav_paths")
    if animate:
        from .animate import write_gif

        write_gif(plan, out / "plan.gif")
        written.append(out / "plan.gif")
    return written
