"""The rosbag2 folder of a run: DIR/rosbag2/ with MCAP storage and metadata.yaml.

rosbags writes it (its rosbag2 Writer, version 9 metadata as Jazzy's
rosbag2 writes, MCAP storage with the ros2msg schemas of the Jazzy types),
so `ros2 bag info`, `ros2 bag play` and Foxglove open it as they open a
recorded bag.

Topics: /map (OccupancyGrid) and /robot_<i>/plan (Path), one message each at
bag time 0, offered as reliable + transient local (what map_server offers
for /map), so that `ros2 bag play` republishes them latched; with a timeline,
/robot_<i>/pose (PoseStamped) at each pose's mission time.  Bag time is
mission time: the run's start is t = 0.
"""
from __future__ import annotations

import shutil
from collections.abc import Iterable
from pathlib import Path

from .messages import (
    GRID,
    MAP_TOPIC,
    PATH,
    POSE,
    occupancy_grid,
    plan_paths,
    plan_topic,
    pose_topic,
    serialize,
    timeline_poses,
    typestore,
)

BAG_DIR = "rosbag2"
METADATA_VERSION = 9  # the version ROS 2 Jazzy's rosbag2 writes


def _qos(*, transient_local: bool, depth: int):
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    # Deadline, lifespan and lease "infinite", as rosbag2 records them.
    inf = QosTime(sec=9223372036, nsec=854775807)
    return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=QosReliability.RELIABLE,
               durability=QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               deadline=inf, lifespan=inf, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=inf, avoid_ros_namespace_conventions=False)


def _make_room(bag: Path) -> None:
    """Remove a bag an earlier run left at this path; refuse anything else."""
    if not bag.exists():
        return
    if bag.is_dir() and all(p.is_file() and (p.name == "metadata.yaml" or p.suffix == ".mcap")
                            for p in bag.iterdir()):
        shutil.rmtree(bag)
        return
    raise FileExistsError(f"{bag}: exists and is not a rosbag2 folder this writer made")


def write_rosbag(plan: dict, out_dir: str | Path,
                 timeline: Iterable[tuple[float, int, int, int]] | None = None) -> Path:
    """Write OUT_DIR/rosbag2/ for the plan (format astc-plan/1); returns the folder.

    ``timeline``: optional (t_seconds, robot, row, col) entries, one pose
    each on /robot_<robot>/pose stamped t (mission time).  A plan without a
    metric frame is drawn at 1 m per cell (ros2/messages.py).
    """
    poses = timeline_poses(plan, timeline) if timeline is not None else []
    from rosbags.rosbag2 import StoragePlugin, Writer

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    bag = out_dir / BAG_DIR
    _make_room(bag)
    ts = typestore()
    latched = _qos(transient_local=True, depth=1)
    with Writer(bag, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP) as w:
        conn = w.add_connection(MAP_TOPIC, GRID, typestore=ts, offered_qos_profiles=[latched])
        w.write(conn, 0, serialize(occupancy_grid(plan), GRID))
        for rid, path in sorted(plan_paths(plan).items()):
            conn = w.add_connection(plan_topic(rid), PATH, typestore=ts,
                                    offered_qos_profiles=[latched])
            w.write(conn, 0, serialize(path, PATH))
        if poses:
            live = _qos(transient_local=False, depth=10)
            conns = {rid: w.add_connection(pose_topic(rid), POSE, typestore=ts,
                                           offered_qos_profiles=[live])
                     for rid in sorted({rid for _, rid, _ in poses})}
            for stamp, rid, msg in poses:
                w.write(conns[rid], stamp, serialize(msg, POSE))
    return bag
