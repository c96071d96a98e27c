"""An agent's replicated view of the auction: who owns which vertex, each
robot's estimated cost C_p, and the log of awards that produced them.

The view is a pure function of the award log, so every agent that has applied
the same prefix holds the same view.  ``apply`` is idempotent by award number,
which lets agents that run in one process share one view (an optimisation of
the in-memory runtime that cannot change any result).
"""
from __future__ import annotations

import numpy as np

from protocol.messages import Award


class OwnershipView:
    def __init__(self, n_vertices: int, roots: list[int], root_costs: list[int]):
        self.owner: list[int] = [-1] * n_vertices
        self.owner_np = np.full(n_vertices, -1, dtype=np.int32)
        for robot, v in enumerate(roots):
            self.owner[v] = robot
            self.owner_np[v] = robot
        self.cost: list[int] = list(root_costs)
        self.log: list[Award] = []
        self.unassigned = n_vertices - len(roots)

    @property
    def seq(self) -> int:
        """Number of awards applied (the number of the last auction)."""
        return len(self.log)

    def apply(self, a: Award) -> None:
        if a.k <= len(self.log):
            return  # already applied (shared view, or a duplicate)
        if a.k != len(self.log) + 1:
            raise ValueError(f"award {a.k} applied out of order (view at {len(self.log)})")
        if self.owner[a.vertex] < 0:
            self.unassigned -= 1
        self.owner[a.vertex] = a.winner
        self.owner_np[a.vertex] = a.winner
        self.cost[a.winner] = a.winner_cost
        if a.loser >= 0 and a.loser != a.winner:
            self.cost[a.loser] = a.loser_cost
        self.log.append(a)
