"""A survivor's side of a hand-over's re-auction (issue 16), sans-I/O.

When a robot is lost, the coordinator auctions its work left among the
survivors nearest to it, in one sealed-bid round (coordinator.handover): it
calls each for its travel costs (``HandoverCall``), and each answers with
them (``HandoverBid``): from each cell of the work, the steps to each step
of its own remaining path it could leave it at, and to each other cell of
the work, up to the call's horizon.  That search of the map from its own
path is the survivor's part of its price; the coordinator adds the tour of
the cells it would take, and its remaining path, and picks the winners and
their stretches as the hand-over does (stc.detours).
"""
from __future__ import annotations

import numpy as np

from protocol.messages import HandoverBid, HandoverCall
from stc.detours import TABLE_ENTRIES, TABLE_MAX, travel_table, walkable
from stc.entries import CellGraph, bfs_many

Cell = tuple[int, int]
SHARE_CELLS = 1 << 22   # a shared search of the map at most this many distances


class StretchBidder:
    def __init__(self, robot: int, free: np.ndarray, shared: dict | None = None):
        """``shared``: one dict for bidders in one process (the simulation)
        to share their searches of the map in (the same numbers: each would
        compute them alike); a robot's own agent has none."""
        self.robot = robot
        self.free = free
        self.shared = shared

    def on_call(self, call: HandoverCall) -> HandoverBid | None:
        """Its bid (None: not its call, or a call it cannot answer)."""
        if call.robot != self.robot or not call.cells or \
                len(call.cells) * (len(call.path) + len(call.cells)) > TABLE_ENTRIES:
            return None   # (not its call, or a bid bigger than any called for)
        cg = CellGraph(walkable(self.free, call.blocked))
        cells = [tuple(x) for x in call.cells]
        if any(cg.of(x) < 0 for x in cells):
            return None   # (work in a cell nobody may enter: not a call to answer)
        path = [tuple(x) for x in call.path]
        if self.shared is not None and len(cells) * len(cg) <= SHARE_CELLS:
            table = self._shared_table(cg, cells, path, call)
        else:
            table = travel_table(cg, cells, path, call.horizon)
        return HandoverBid(self.robot, call.auction, table.astype("<i2").tobytes())

    def _shared_table(self, cg: CellGraph, cells, path, call) -> np.ndarray:
        key = (call.blocked, call.cells, call.horizon)
        full = self.shared.get(key)
        if full is None:
            self.shared.clear()   # (the last hand-over's: no one asks for it again)
            full = self.shared[key] = bfs_many(
                cg.index, [cg.of(x) for x in cells], depth=min(call.horizon, TABLE_MAX))
        return travel_table(cg, cells, path, call.horizon, rows=full)
