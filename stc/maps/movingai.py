"""MovingAI grid benchmark maps (``type octile`` / ``height`` / ``width`` / ``map``)."""
from __future__ import annotations

import re

import numpy as np

from stc.errors import InputError
from stc.maps.text import rows_to_free, split_lines

# Passable terrain: ground, grass and swamp; everything else in the format
# (out of bounds, trees, water) is an obstacle for a ground robot.
MAI_FREE = ".GS"
MAI_BLOCKED = "@OTW"


def is_movingai(text: str) -> bool:
    """A MovingAI file starts with a ``type ...`` line."""
    first = text.split("\n", 1)[0].strip()
    return re.fullmatch(r"type(\s.*)?", first) is not None


def _header_value(lines: list[str], idx: int, path: str, key: str) -> int:
    if idx >= len(lines):
        raise InputError(f"{path}:{idx + 1}: missing '{key} N' line")
    parts = lines[idx].split()
    if len(parts) != 2 or parts[0] != key:
        raise InputError(f"{path}:{idx + 1}: expected '{key} N', got {lines[idx].strip()!r}")
    if not parts[1].isdigit() or int(parts[1]) < 1:
        raise InputError(f"{path}:{idx + 1}: bad {key} {parts[1]!r} (expected a positive integer)")
    return int(parts[1])


def parse_movingai(text: str, path: str) -> np.ndarray:
    """Parse a MovingAI map; returns ``free`` (True = free, row 0 = top)."""
    lines = split_lines(text)
    if not lines or not is_movingai(lines[0]):
        raise InputError(f"{path}:1: expected 'type ...' (a MovingAI map)")
    # The format fixes 'height' before 'width'; some tools swap them.
    first_key = lines[1].split()[0] if len(lines) > 1 and lines[1].split() else "height"
    keys = ("width", "height") if first_key == "width" else ("height", "width")
    dims = {k: _header_value(lines, i + 1, path, k) for i, k in enumerate(keys)}
    if len(lines) < 4 or lines[3].strip() != "map":
        got = repr(lines[3].strip()) if len(lines) >= 4 else "end of file"
        raise InputError(f"{path}:4: expected 'map', got {got}")
    height, width = dims["height"], dims["width"]
    body = [(n, ln.rstrip(" \t")) for n, ln in enumerate(lines[4:], start=5)]
    if len(body) > height:
        raise InputError(f"{path}:{body[height][0]}: more than {height} rows (height {height})")
    if len(body) < height:
        raise InputError(f"{path}: map has {len(body)} rows, expected {height} (height)")
    free = rows_to_free(body, path, MAI_FREE, MAI_BLOCKED, width=width)
    if not free.any():
        raise InputError(f"{path}: map has no free cell")
    return free
