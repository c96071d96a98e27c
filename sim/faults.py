"""What can go wrong in a simulated run.  Every time is simulated seconds
on the simulation's fake clock."""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class Faults:
    loss: float = 0.0         # chance a delivery is lost
    dup: float = 0.0          # chance a delivery is doubled
    latency: float = 0.0005   # base one-way delay (s)
    jitter: float = 0.0       # extra random delay up to this (s): reordering
    kills: list[tuple[float, int]] = field(default_factory=list)            # (time, robot)
    pauses: list[tuple[float, float, int]] = field(default_factory=list)    # (from, to, robot)
    lease: float = 1.0        # a paused robot's token goes after this long
