"""Zenoh key expressions.  Everything of a run lives under ``astc/<run>/``,
so two runs on one bus never hear each other."""
from __future__ import annotations

import re

_RUN = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def check_run_id(run: str) -> str:
    if not _RUN.match(run):
        raise ValueError(f"bad run id {run!r} (letters, digits, '-' and '_', at most 64)")
    return run


class Keys:
    def __init__(self, run: str):
        self.run = check_run_id(run)
        base = f"astc/{run}"
        self.all = f"{base}/all"              # batches, begin, done, exit
        self.coord = f"{base}/coord"          # hello, report -> coordinator
        self.config = f"{base}/config"        # queryable: the map and the run's config
        self.alive_any = f"{base}/alive/*"
        self.coord_alive = f"{base}/alive/coord"
        self._base = base

    def inbox(self, robot: int) -> str:
        return f"{self._base}/r/{robot}"

    def alive(self, robot: int) -> str:
        return f"{self._base}/alive/{robot}"

    def robot_of_alive(self, key: str) -> int | None:
        tail = key.rsplit("/", 1)[-1]
        return int(tail) if tail.isdigit() else None
