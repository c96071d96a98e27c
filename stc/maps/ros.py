"""ROS map_server maps: a YAML file naming a PGM/PNG image.

Pixels are classified by the map_server 'trinary' rule, then (with a cell
size) grouped into cells of the robot's coverage size D.  A cell is free only
if all its pixels are free: unknown space is not safe to cover.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from stc.errors import InputError
from stc.grid import GridMap

_REQUIRED = ("image", "resolution", "origin", "occupied_thresh", "free_thresh")


def is_ros_yaml(text: str, path: str) -> bool:
    """A ROS map is a YAML mapping with an ``image:`` key."""
    if Path(path).suffix.lower() in (".yaml", ".yml"):
        return True
    return re.search(r"^\s*image\s*:", text, flags=re.MULTILINE) is not None


def _load_yaml(text: str, path: str) -> tuple[dict, dict]:
    """The YAML mapping, plus the line number of each top-level key."""
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
        data = yaml.safe_load(text)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else path
        raise InputError(f"{where}: invalid YAML: {e.problem or e.context}") from None
    except yaml.YAMLError as e:
        raise InputError(f"{path}: invalid YAML: {str(e).splitlines()[0]}") from None
    if not isinstance(data, dict) or "image" not in data:
        raise InputError(f"{path}: not a ROS map (expected a YAML mapping with an 'image' key)")
    lines = {k.value: k.start_mark.line + 1 for k, _ in node.value
             if isinstance(k, yaml.ScalarNode)}
    return data, lines


def _number(v) -> float | None:
    """v as a finite float, or None (YAML booleans are not numbers)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def _read_params(data: dict, lines: dict, path: str) -> dict:
    def bad(key, expected):
        raise InputError(f"{path}:{lines.get(key, '?')}: bad {key} {data[key]!r} ({expected})")

    for key in _REQUIRED:
        if key not in data:
            raise InputError(f"{path}: missing key '{key}'")
    p = {"image": data["image"]}
    if not isinstance(p["image"], str) or not p["image"].strip():
        bad("image", "expected an image file name")
    res = _number(data["resolution"])
    if res is None or res <= 0:
        bad("resolution", "expected a positive number of metres per pixel")
    p["resolution"] = res
    origin = data["origin"]
    if (not isinstance(origin, list) or len(origin) not in (2, 3)
            or any(_number(v) is None for v in origin)):
        bad("origin", "expected [x, y, yaw]")
    # GridMap has no rotation; like much of ROS (see map_server docs) we ignore yaw.
    p["origin"] = (float(origin[0]), float(origin[1]))
    for key in ("occupied_thresh", "free_thresh"):
        t = _number(data[key])
        if t is None or not 0.0 <= t <= 1.0:
            bad(key, "expected a number in [0, 1]")
        p[key] = t
    if p["free_thresh"] > p["occupied_thresh"]:
        bad("free_thresh", f"expected at most occupied_thresh {p['occupied_thresh']}")
    negate = data.get("negate", 0)
    if negate not in (0, 1):  # True/False compare equal to 1/0
        bad("negate", "expected 0 or 1")
    p["negate"] = int(negate)
    mode = data.get("mode", "trinary")
    # 'scale' only differs from 'trinary' in between-threshold values, which
    # are not free either way; 'raw' stores occupancy values, not colours.
    if mode not in ("trinary", "scale"):
        bad("mode", "expected trinary or scale")
    return p


def _read_pixels(img_path: Path, name: str, path: str) -> np.ndarray:
    """Grey level per pixel, 0..255; colour channels averaged as map_server does."""
    try:
        with Image.open(img_path) as im:
            im.load()
            if im.mode == "L":
                return np.asarray(im, dtype=np.float64)
            # Alpha is dropped: in trinary mode map_server ignores it too.
            rgb = np.asarray(im.convert("RGB"), dtype=np.float64)
            return rgb.mean(axis=2)
    except (OSError, UnidentifiedImageError, ValueError) as e:
        why = e.strerror if isinstance(e, OSError) and e.strerror else str(e)
        why = " ".join(why.split())  # keep the message on one line
        raise InputError(f"{path}: cannot read image {name!r}: {why}") from None


def classify_free(grey: np.ndarray, negate: int, occupied_thresh: float,
                  free_thresh: float) -> np.ndarray:
    """map_server's rule; True only for free pixels (occupied and unknown are False).

    p > occupied_thresh is occupied, p < free_thresh free, the rest unknown.
    """
    p = grey / 255.0 if negate else (255.0 - grey) / 255.0
    return (p < free_thresh) & ~(p > occupied_thresh)


def resample(free_px: np.ndarray, k: float) -> np.ndarray:
    """Group pixels into cells of k x k pixels, anchored at the lower-left corner.

    A cell holds the pixels whose centres fall in it; it is free only if all
    of them are free and it lies wholly inside the image (the part beyond
    the edge is unknown space).
    """
    h, w = free_px.shape
    eps = 1e-9
    n_rows, n_cols = math.ceil(h / k - eps), math.ceil(w / k - eps)
    full_rows, full_cols = math.floor(h / k + eps), math.floor(w / k + eps)
    bottom_up = free_px[::-1]  # row 0 = bottom, so cell rows count from origin
    ri = np.floor((np.arange(h) + 0.5) / k).astype(np.int64)
    ci = np.floor((np.arange(w) + 0.5) / k).astype(np.int64)
    idx = (ri[:, None] * n_cols + ci[None, :]).ravel()
    blocked = np.bincount(idx, weights=(~bottom_up).ravel(), minlength=n_rows * n_cols)
    pixels = np.bincount(idx, minlength=n_rows * n_cols)
    cell_free = ((blocked == 0) & (pixels > 0)).reshape(n_rows, n_cols)
    cell_free[full_rows:, :] = False
    cell_free[:, full_cols:] = False
    return cell_free[::-1].copy()  # back to row 0 = top


def load_ros(text: str, path: str, cell_size: float | None = None,
             origin: tuple[float, float] | None = None) -> GridMap:
    """Load a map_server YAML map; ``cell_size`` in metres resamples it."""
    data, lines = _load_yaml(text, path)
    p = _read_params(data, lines, path)
    img_path = Path(path).parent / p["image"]
    grey = _read_pixels(img_path, p["image"], path)
    free_px = classify_free(grey, p["negate"], p["occupied_thresh"], p["free_thresh"])
    res = p["resolution"]
    if cell_size is None:
        free, cell = free_px, res
    else:
        if cell_size < res * (1 - 1e-9):
            raise InputError(f"{path}: cell size {cell_size} m is smaller than the map "
                             f"resolution {res} m")
        k = cell_size / res
        if abs(k - round(k)) < 1e-9 * k:
            k = float(round(k))  # 0.5 / 0.05 is 10.000000000000002
        free, cell = resample(free_px, k), cell_size
    if not free.any():
        raise InputError(f"{path}: map has no free cell")
    return GridMap(name=Path(path).stem, free=free, resolution_m=cell,
                   origin_m=origin if origin is not None else p["origin"], source=path)
