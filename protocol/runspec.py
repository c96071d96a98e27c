"""What the coordinator serves each agent: the map and the run's config.

Agents fetch it from the ``config`` queryable, so an agent started by hand on
another machine needs only the endpoint, the run id and its robot id.
"""
from __future__ import annotations

from dataclasses import dataclass

import msgpack

from .codec import DecodeError


@dataclass(frozen=True)
class RunSpec:
    run: str
    map_name: str
    grid: tuple[str, ...]                 # '.' free, '#' blocked
    starts: tuple[tuple[int, int], ...]
    auctioneer: str
    max_iter: int
    batch: int
    resolution_m: float | None = None
    origin_m: tuple[float, float] | None = None
    improve: bool = False
    concurrent: bool = False          # the start model's auctions in rounds
    concurrent_travel: bool = False   # ... and the travel model's
    model: str = "start"              # the model planned first (start | travel)
    speed: float = 1.0                # cells per second, on a mission (--execute)
    stuck_after: float = 5.0          # a robot this late for its next step is taken as stuck
    # the travel model (stc.entries), when the coordinator may ask for it:
    # each robot's root vertex and its first cell, and its walk there
    travel_roots: tuple[tuple[int, int, int], ...] = ()
    travel_offsets: tuple[int, ...] = ()
    # issue 16: each robot's speed in cells/s (() all 1): costs are times
    speeds: tuple[float, ...] = ()

    @property
    def robots(self) -> int:
        return len(self.starts)


def encode_spec(s: RunSpec) -> bytes:
    return msgpack.packb({
        "run": s.run, "map_name": s.map_name, "grid": list(s.grid),
        "starts": [list(x) for x in s.starts], "auctioneer": s.auctioneer,
        "max_iter": s.max_iter, "batch": s.batch, "resolution_m": s.resolution_m,
        "origin_m": list(s.origin_m) if s.origin_m is not None else None,
        "improve": s.improve, "concurrent": s.concurrent,
        "concurrent_travel": s.concurrent_travel, "model": s.model, "speed": s.speed,
        "stuck_after": s.stuck_after,
        "travel_roots": [list(x) for x in s.travel_roots],
        "travel_offsets": list(s.travel_offsets),
        "speeds": [float(v) for v in s.speeds],
    })


def decode_spec(raw: bytes) -> RunSpec:
    try:
        d = msgpack.unpackb(raw, raw=False)
        grid = tuple(str(r) for r in d["grid"])
        if not grid or any(len(r) != len(grid[0]) or set(r) - {".", "#"} for r in grid):
            raise ValueError("bad grid")
        starts = tuple((int(a), int(b)) for a, b in d["starts"])
        spec = RunSpec(run=str(d["run"]), map_name=str(d["map_name"]), grid=grid, starts=starts,
                       auctioneer=str(d["auctioneer"]), max_iter=int(d["max_iter"]),
                       batch=int(d["batch"]),
                       resolution_m=None if d["resolution_m"] is None else float(d["resolution_m"]),
                       origin_m=None if d["origin_m"] is None else tuple(float(v) for v in d["origin_m"]),
                       improve=bool(d.get("improve", False)),
                       concurrent=bool(d.get("concurrent", False)),
                       concurrent_travel=bool(d.get("concurrent_travel",
                                                    d.get("concurrent", False))),
                       model=str(d.get("model", "start")),
                       speed=float(d.get("speed", 1.0)),
                       stuck_after=float(d.get("stuck_after", 5.0)),
                       travel_roots=tuple((int(v), int(r), int(c))
                                          for v, r, c in d.get("travel_roots", ())),
                       travel_offsets=tuple(int(x) for x in d.get("travel_offsets", ())),
                       speeds=tuple(float(v) for v in d.get("speeds", ())))
    except Exception as e:
        raise DecodeError(f"bad run spec: {e}") from None
    if spec.batch < 1 or spec.max_iter < 0 or not spec.speed > 0:
        raise DecodeError("bad run spec: batch, max_iter or speed out of range")
    if spec.model not in ("start", "travel") or (
            spec.travel_roots and not len(spec.travel_roots) == len(spec.travel_offsets)
            == len(spec.starts)) or (spec.model == "travel" and not spec.travel_roots):
        raise DecodeError("bad run spec: model or travel roots")
    if spec.speeds and (len(spec.speeds) != len(spec.starts)
                        or not all(0 < v < float("inf") for v in spec.speeds)):
        raise DecodeError("bad run spec: speeds")
    return spec
