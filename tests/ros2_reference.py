"""What the ROS 2 tests check against, taken from outside this project.

- JAZZY_RIHS01: the RIHS01 type hashes ROS 2 Jazzy publishes for the three
  types (rosidl_generator_type_description's output, the same values that
  appear in rmw_zenoh keys and tokens on a Jazzy graph).  They are reference
  data, not this code's output.
- The ROS map is read here from its YAML and PGM with PyYAML and Pillow, by
  map_server's trinary rule, not through stc/maps.
- The reader is mcap + mcap-ros2-support (its own CDR decoder, generated from
  the ros2msg schema text), independent of rosbags, which writes.
"""
from __future__ import annotations

import math
import os
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml
from PIL import Image

BENCHMARKS = Path(os.environ.get("ASTC_BENCHMARKS")
                  or Path(__file__).resolve().parent.parent.parent / "shared" / "benchmarks")
INDOOR = BENCHMARKS / "indoor_real.yaml"
CELL_M = 0.5

JAZZY_RIHS01 = {
    "nav_msgs/msg/Path":
        "RIHS01_1957a5bb3cee5da65c4e52e52b65a93df227efce4c20f8458b36e73066ca334b",
    "nav_msgs/msg/OccupancyGrid":
        "RIHS01_8d348150c12913a31ee0ec170fbf25089e4745d17035792a1ba94d6f0bc0cfc7",
    "geometry_msgs/msg/PoseStamped":
        "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8",
}
DDS_NAMES = {
    "nav_msgs/msg/Path": "nav_msgs::msg::dds_::Path_",
    "nav_msgs/msg/OccupancyGrid": "nav_msgs::msg::dds_::OccupancyGrid_",
    "geometry_msgs/msg/PoseStamped": "geometry_msgs::msg::dds_::PoseStamped_",
}


@lru_cache(maxsize=1)
def indoor_pixels() -> tuple[np.ndarray, float, tuple[float, float]]:
    """(free pixel mask with row 0 at the top, metres per pixel, origin (x, y))."""
    meta = yaml.safe_load(INDOOR.read_text())
    grey = np.asarray(Image.open(INDOOR.parent / meta["image"]).convert("L"), dtype=np.float64)
    p = grey / 255.0 if meta.get("negate", 0) else (255.0 - grey) / 255.0
    free = (p < meta["free_thresh"]) & ~(p > meta["occupied_thresh"])
    return free, float(meta["resolution"]), (float(meta["origin"][0]), float(meta["origin"][1]))


def footprint_free(x: float, y: float, half: float) -> bool:
    """Every pixel whose centre lies in the square of half-side ``half`` around (x, y) is free."""
    free, res, (ox, oy) = indoor_pixels()
    h, w = free.shape
    # pixel (row_from_bottom j, col i) has its centre at (ox + (i+0.5) res, oy + (j+0.5) res)
    i0 = math.ceil((x - half - ox) / res - 0.5 - 1e-9)
    i1 = math.floor((x + half - ox) / res - 0.5 + 1e-9)
    j0 = math.ceil((y - half - oy) / res - 0.5 - 1e-9)
    j1 = math.floor((y + half - oy) / res - 0.5 + 1e-9)
    if i0 < 0 or j0 < 0 or i1 >= w or j1 >= h or i1 < i0 or j1 < j0:
        return False
    rows = slice(h - 1 - j1, h - j0)  # bottom-up rows -> image rows
    return bool(free[rows, i0:i1 + 1].all())


def pixel_free(x: float, y: float) -> bool:
    """The pixel under (x, y) is free (on a pixel border: the pixels on both sides)."""
    free, res, (ox, oy) = indoor_pixels()
    h, w = free.shape
    cols = {math.floor((x - ox) / res + e) for e in (-1e-9, 1e-9)}
    ups = {math.floor((y - oy) / res + e) for e in (-1e-9, 1e-9)}
    return all(0 <= i < w and 0 <= j < h and free[h - 1 - j, i] for i in cols for j in ups)


def yaw_of(q) -> float:
    """Heading of a quaternion that turns about z only (and check that it does)."""
    assert abs(q.x) < 1e-12 and abs(q.y) < 1e-12
    assert math.isclose(q.z * q.z + q.w * q.w, 1.0, rel_tol=1e-12)
    return math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z)


def same_angle(a: float, b: float) -> bool:
    return abs(math.remainder(a - b, 2 * math.pi)) < 1e-9
