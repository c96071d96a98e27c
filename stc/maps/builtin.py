"""Built-in maps modelled on the paper's Fig. 9 environments (Table 2 sizes).

The drawings are in data/<name>.txt (made by _design.py); robot counts are
the first Table 2 row of each environment, and the starts are fixed so runs
are repeatable without a --starts option.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

from stc.errors import InputError
from stc.grid import GridMap
from stc.maps.text import parse_text


@dataclass(frozen=True)
class _Builtin:
    robots: int
    starts: tuple[tuple[int, int], ...]
    description: str


_BUILTINS: dict[str, _Builtin] = {
    "free": _Builtin(2, ((0, 0), (19, 19)), "20x20 with no obstacles"),
    "free-40": _Builtin(6, ((0, 0), (39, 39), (0, 39), (20, 19), (39, 0), (1, 20)),
                        "40x40 with no obstacles"),
    "outdoor": _Builtin(4, ((0, 0), (29, 29), (0, 29), (15, 14)),
                        "30x30 park: trees, rocks, bushes and ponds scattered about"),
    "outdoor-40": _Builtin(6, ((0, 0), (39, 39), (0, 39), (20, 19), (39, 0), (1, 20)),
                           "40x40 park: a lake, ponds, a ridge, trees and rocks"),
    "bar-maze": _Builtin(3, ((0, 0), (14, 15), (29, 29)),
                         "30x30 serpentine of hooked bars fixed to alternate walls"),
    "office": _Builtin(4, ((0, 0), (39, 39), (0, 39), (20, 19)),
                       "40x40 rooms with desks and tables along a corridor, 3-wide doors"),
    "living-room": _Builtin(2, ((0, 0), (19, 19)),
                            "20x20 room with sofa, tables, cabinets and lamps"),
    "circular-maze": _Builtin(2, ((0, 0), (29, 29)),
                              "30x30 three concentric rings with openings and radial walls"),
}


def builtin_names() -> list[str]:
    return list(_BUILTINS)


def load_builtin(name: str) -> GridMap:
    meta = _BUILTINS.get(name)
    if meta is None:
        raise InputError(f"unknown built-in map {name!r} (known: {', '.join(_BUILTINS)})")
    text = (resources.files("stc.maps") / "data" / f"{name}.txt").read_text()
    free = parse_text(text, f"builtin:{name}")
    return GridMap(name=name, free=free, default_robots=meta.robots,
                   default_starts=meta.starts, source=f"builtin:{name}")


def builtin_info() -> list[dict]:
    """One dict per built-in: name, rows, cols, free_cells, default_robots, description."""
    out = []
    for name, meta in _BUILTINS.items():
        g = load_builtin(name)
        out.append({"name": name, "rows": g.rows, "cols": g.cols,
                    "free_cells": int(g.free.sum()), "default_robots": meta.robots,
                    "description": meta.description})
    return out
