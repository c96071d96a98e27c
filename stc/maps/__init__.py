"""Map loading: built-in maps, seeded random maps and map files.

``load_map`` takes a built-in name, a ``random[:...]`` spec or a path, and
tells a file's format from its content (MovingAI, ROS map_server YAML or
plain text), because extensions in the wild are unreliable (.map is used
for several formats).
"""
from __future__ import annotations

import dataclasses
import difflib
import math
from pathlib import Path

from stc.errors import InputError
from stc.grid import GridMap
from stc.maps.builtin import builtin_info, builtin_names, load_builtin
from stc.maps.movingai import is_movingai, parse_movingai
from stc.maps.random_map import load_random
from stc.maps.ros import is_ros_yaml, load_ros
from stc.maps.starts import docked_starts, load_starts_file, parse_starts, random_starts
from stc.maps.text import parse_text

__all__ = ["load_map", "builtin_names", "builtin_info", "parse_starts", "random_starts",
           "load_starts_file", "docked_starts"]


def _check_frame(cell_size, origin) -> None:
    if cell_size is not None and not (math.isfinite(cell_size) and cell_size > 0):
        raise InputError(f"--cell-size: bad value {cell_size!r} (expected a positive number of metres)")
    if origin is not None and (len(origin) != 2 or not all(math.isfinite(v) for v in origin)):
        raise InputError(f"--origin: bad value {origin!r} (expected X,Y in metres)")


def _read_text(path: str) -> str:
    p = Path(path)
    if not p.exists():
        raise InputError(f"{path}: no such file")
    if not p.is_file():
        raise InputError(f"{path}: not a file")
    try:
        data = p.read_bytes()
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror}") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        if data[:2] in (b"P2", b"P5") or data[:8] == b"\x89PNG\r\n\x1a\n":
            raise InputError(f"{path}: is an image; load it through its ROS map .yaml") from None
        raise InputError(f"{path}: not a text map file") from None


def _no_such_map(spec: str) -> InputError:
    """A spec that is neither a built-in name, a random spec nor a file.  A
    bare word is more likely a mistyped name than a missing file, so it gets
    the near names (difflib) or the list of what there is."""
    head, sep, rest = spec.partition(":")
    if "/" in spec or "\\" in spec or (Path(spec).suffix and not sep):
        return InputError(f"{spec}: no such file")
    names = builtin_names()
    if sep:  # only random specs take fields
        close = [f"random:{rest}"] if difflib.get_close_matches(head, ["random"], cutoff=0.6) else []
    else:
        close = difflib.get_close_matches(spec, names + ["random"], n=3, cutoff=0.6)
    hint = (f"did you mean {' or '.join(close)}?" if close else
            f"built-in maps: {', '.join(names)}; or random[:...], or a map file")
    return InputError(f"no such map or file {spec!r} ({hint})")


def load_map(spec: str, *, cell_size: float | None = None,
             origin: tuple[float, float] | None = None) -> GridMap:
    """Load a map from a built-in name, ``random[:...]`` spec or file path.

    For a ROS map, ``cell_size`` (metres, the coverage size D) resamples the
    image and ``origin`` overrides the YAML's.  For other maps the grid is
    kept as it is and the two just give it a metric frame (origin (0, 0)
    when only the cell size is given).
    """
    _check_frame(cell_size, origin)
    if not spec.strip():
        raise InputError("map: empty map name or path")
    if spec in builtin_names():
        grid = load_builtin(spec)
    elif spec == "random" or spec.startswith("random:"):
        grid = load_random(spec)
    else:
        if not Path(spec).exists():
            raise _no_such_map(spec)
        text = _read_text(spec)
        if is_movingai(text):
            free = parse_movingai(text, spec)
        elif is_ros_yaml(text, spec):
            return load_ros(text, spec, cell_size=cell_size, origin=origin)
        else:
            free = parse_text(text, spec)
        grid = GridMap(name=Path(spec).stem, free=free, source=spec)
    if cell_size is None and origin is not None:
        raise InputError("--origin: needs --cell-size for a map without a metric frame")
    if cell_size is not None:
        grid = dataclasses.replace(grid, resolution_m=float(cell_size),
                                   origin_m=tuple(map(float, origin)) if origin else (0.0, 0.0))
    return grid
