"""A plan's ROS 2 messages: /map, /robot_<i>/plan and /robot_<i>/pose.

The types are ROS 2 Jazzy's own (rosbags' Jazzy typestore, which holds the
Jazzy .msg definitions and reproduces their RIHS01 type hashes), and the
messages are that typestore's classes, so that its CDR serializer writes
them; nothing here lays out bytes by hand.

Geometry comes from outputs/waypoints.py: waypoints() puts a path cell at
its centre in the map frame (the points of paths.csv), and each pose heads
to the next waypoint as in nav_paths/*.json, so the bag, the live topics and
the JSON files agree.

A plan without a metric frame (a text or MovingAI map with no --cell-size)
gets DEFAULT_RESOLUTION_M per cell and its lower-left corner at (0, 0): the
messages stay well-formed and a viewer shows the grid at a plausible scale.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from outputs.waypoints import waypoints

PATH = "nav_msgs/msg/Path"
GRID = "nav_msgs/msg/OccupancyGrid"
POSE = "geometry_msgs/msg/PoseStamped"

FRAME = "map"
MAP_TOPIC = "/map"
DEFAULT_RESOLUTION_M = 1.0

FREE, OCCUPIED = 0, 100  # OccupancyGrid's cell values (-1, unknown, is not used)


def plan_topic(robot: int) -> str:
    return f"/robot_{int(robot)}/plan"


def pose_topic(robot: int) -> str:
    return f"/robot_{int(robot)}/pose"


@lru_cache(maxsize=1)
def typestore():
    """rosbags' ROS 2 Jazzy typestore (built once: it takes ~0.2 s)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def serialize(msg, typename: str) -> bytes:
    """CDR with its 4-byte encapsulation header, as rmw and rosbag2 carry it."""
    return bytes(typestore().serialize_cdr(msg, typename))


def with_frame(plan: dict) -> dict:
    """The plan itself when it has a metric frame, else a shallow copy with the default one."""
    m = plan["map"]
    if m.get("resolution_m") is not None and m.get("origin_m") is not None:
        return plan
    res = m.get("resolution_m") if m.get("resolution_m") is not None else DEFAULT_RESOLUTION_M
    origin = m.get("origin_m") if m.get("origin_m") is not None else [0.0, 0.0]
    return {**plan, "map": {**m, "resolution_m": res, "origin_m": list(origin)}}


class _Build:
    """The typestore's message classes, and the few objects every message shares."""

    def __init__(self, frame_id: str = FRAME):
        t = typestore().types
        self.Time = t["builtin_interfaces/msg/Time"]
        self.Header = t["std_msgs/msg/Header"]
        self.Point = t["geometry_msgs/msg/Point"]
        self.Quaternion = t["geometry_msgs/msg/Quaternion"]
        self.Pose = t["geometry_msgs/msg/Pose"]
        self.PoseStamped = t["geometry_msgs/msg/PoseStamped"]
        self.Path = t[PATH]
        self.MapMetaData = t["nav_msgs/msg/MapMetaData"]
        self.OccupancyGrid = t[GRID]
        self.frame_id = frame_id
        self.zero_header = self.header(0)
        self._quats: dict[float, object] = {}

    def header(self, stamp_ns: int):
        sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
        return self.Header(stamp=self.Time(sec=sec, nanosec=nsec), frame_id=self.frame_id)

    def quaternion(self, yaw: float):
        # A coverage path turns by right angles, so a handful of headings
        # serve every pose; sharing them halves the objects built.
        q = self._quats.get(yaw)
        if q is None:
            q = self._quats[yaw] = self.Quaternion(x=0.0, y=0.0, z=math.sin(yaw / 2),
                                                   w=math.cos(yaw / 2))
        return q

    def pose(self, x: float, y: float, yaw: float, header):
        return self.PoseStamped(header=header, pose=self.Pose(
            position=self.Point(x=x, y=y, z=0.0), orientation=self.quaternion(yaw)))


def occupancy_grid(plan: dict, stamp_ns: int = 0):
    """The planning grid: one cell per plan cell, free 0 and blocked 100.

    OccupancyGrid's data is row-major from the origin (the lower-left
    corner), so the plan's rows (row 0 at the top) go in bottom-up.
    """
    plan = with_frame(plan)
    m = plan["map"]
    b = _Build()
    rows, cols = int(m["rows"]), int(m["cols"])
    chars = np.frombuffer("".join(m["grid"]).encode("ascii"), dtype=np.uint8)
    cells = np.where(chars.reshape(rows, cols) == ord("."), FREE, OCCUPIED).astype(np.int8)
    ox, oy = (float(v) for v in m["origin_m"])
    info = b.MapMetaData(map_load_time=b.Time(sec=0, nanosec=0), resolution=float(m["resolution_m"]),
                         width=cols, height=rows,
                         origin=b.Pose(position=b.Point(x=ox, y=oy, z=0.0),
                                       orientation=b.quaternion(0.0)))
    return b.OccupancyGrid(header=b.header(stamp_ns), info=info, data=cells[::-1].ravel().copy())


def plan_paths(plan: dict) -> dict[int, object]:
    """Robot id -> nav_msgs/Path of its waypoints (alive robots with a path).

    Each pose heads to the next waypoint and the last keeps the heading
    before it, as in nav_paths/*.json (outputs/waypoints.nav_path; a
    path's consecutive cells differ, so _headings gives the same yaws).
    Stamps are zero, as there: the plan is timeless, and a zero stamp makes
    a tf lookup on the path take the latest transform.
    """
    b = _Build()
    h = b.zero_header
    out = {}
    for rid, pts in waypoints(with_frame(plan)).items():
        out[rid] = b.Path(header=h, poses=[b.pose(x, y, yaw, h)
                                           for (x, y), yaw in zip(pts, _headings(pts))])
    return out


def _headings(pts: list[tuple[float, float]]) -> list[float]:
    """Yaw towards the next point that differs (a robot waiting keeps its heading)."""
    yaws = [0.0] * len(pts)
    nxt = None
    for i in range(len(pts) - 1, -1, -1):
        if i + 1 < len(pts) and pts[i + 1] != pts[i]:
            nxt = pts[i + 1]
        yaws[i] = math.atan2(nxt[1] - pts[i][1], nxt[0] - pts[i][0]) if nxt is not None else math.nan
    # The last moves (no next point) keep the heading they arrived with.
    last = 0.0
    for i, y in enumerate(yaws):
        if math.isnan(y):
            yaws[i] = last
        else:
            last = y
    return yaws


def check_timeline(plan: dict, timeline) -> list[tuple[float, int, int, int]]:
    """The timeline as (t_seconds, robot, row, col) tuples, checked; sorted by time."""
    rows, cols = int(plan["map"]["rows"]), int(plan["map"]["cols"])
    out = []
    for i, item in enumerate(timeline):
        try:
            t, rid, r, c = item
            t, rid, r, c = float(t), int(rid), int(r), int(c)
        except (TypeError, ValueError):
            raise ValueError(f"timeline[{i}]: expected (t_seconds, robot, row, col), "
                             f"got {item!r}") from None
        if not math.isfinite(t) or t < 0:
            raise ValueError(f"timeline[{i}]: time {t!r} is not a finite number of seconds >= 0")
        if rid < 0:
            raise ValueError(f"timeline[{i}]: robot {rid} is negative")
        if not (0 <= r < rows and 0 <= c < cols):
            raise ValueError(f"timeline[{i}]: cell [{r}, {c}] is off the {rows}x{cols} grid")
        out.append((t, rid, r, c))
    out.sort(key=lambda e: e[0])  # stable: equal times keep their order
    return out


def timeline_poses(plan: dict, timeline) -> list[tuple[int, int, object]]:
    """(stamp_ns, robot, geometry_msgs/PoseStamped) per timeline entry, in time order.

    A pose sits at its cell's centre (the same convention as the paths),
    stamped with its mission time, heading to the robot's next cell.
    """
    items = check_timeline(plan, timeline)
    by_robot: dict[int, list[int]] = {}
    for k, (_, rid, _, _) in enumerate(items):
        by_robot.setdefault(rid, []).append(k)
    # waypoints() of a plan whose "paths" are the timeline's cells: the
    # cell-centre convention is reused, not re-derived.
    framed = with_frame(plan)
    probe = {"map": framed["map"],
             "robots": [{"id": rid, "path": [list(items[k][2:]) for k in ks]}
                        for rid, ks in by_robot.items()]}
    pts = waypoints(probe)
    b = _Build()
    out: list[tuple[int, int, object] | None] = [None] * len(items)
    for rid, ks in by_robot.items():
        for k, (x, y), yaw in zip(ks, pts[rid], _headings(pts[rid])):
            stamp = round(items[k][0] * 1e9)
            out[k] = (stamp, rid, b.pose(x, y, yaw, b.header(stamp)))
    return out  # type: ignore[return-value]
