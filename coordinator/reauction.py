"""A hand-over's re-auction over Zenoh, the coordinator's side (issue 16):
the calls go to the survivors' inboxes and their bids come back.

The hand-over is computed on the coordinator's loop (coordinator.mission),
so the call waits here, blocking: the bids are taken off Zenoh's callback
threads into a queue (``ZenohBus.tap``) without the loop.  A bidder that has
not answered within ``timeout`` is left out (the mission core then calls it
no more while it re-plans that loss: a robot that died or froze unseen
costs one timeout, not one for each try).
"""
from __future__ import annotations

import queue
import time
from typing import Callable

from protocol.codec import DecodeError, decode_envelope, peek_type
from protocol.messages import COORD, HandoverBid, HandoverCall
from protocol.zenoh_bus import ZenohBus

BID_TIMEOUT_S = 0.5   # the call waits this long at most for a survivor's bid
MAX_QUEUED = 64       # bids queued at most (a call goes to 8)


class ZenohExchange:
    def __init__(self, bus: ZenohBus, epoch: Callable[[], int], timeout: float = BID_TIMEOUT_S):
        self.bus, self.epoch, self.timeout = bus, epoch, timeout
        # (bounded: a flood of bids is dropped, not kept for the mission)
        self._bids: queue.Queue[bytes] = queue.Queue(maxsize=MAX_QUEUED)
        self._open = False   # a call waits for its bids
        self.late = 0   # bids that came after their call
        bus.tap = self._tap

    def _tap(self, raw: bytes) -> bool:
        # (Zenoh's thread: a bid is queued for the call waiting, nothing
        # else; one that comes when none waits is dropped here)
        if peek_type(raw) is not HandoverBid:
            return False
        if self._open:
            try:
                self._bids.put_nowait(raw)
            except queue.Full:
                pass
        else:
            self.late += 1
        return True

    def close(self) -> None:
        self.bus.tap = None

    def __call__(self, calls: list[HandoverCall]) -> list[HandoverBid]:
        want = {c.robot: c for c in calls}
        while not self._bids.empty():   # (an earlier call's, queued as it closed)
            self._bids.get_nowait()
            self.late += 1
        self._open = True
        try:
            return self._collect(calls, want)
        finally:
            self._open = False

    def _collect(self, calls, want) -> list[HandoverBid]:
        epoch = self.epoch()
        for c in calls:
            self.bus.send(COORD, c.robot, c, epoch)
        got: list[HandoverBid] = []
        deadline = time.monotonic() + self.timeout
        while want:
            try:
                raw = self._bids.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                break
            try:
                sender, _, _, bid = decode_envelope(raw, self.bus.limits)
            except DecodeError as e:
                self.bus.reject(str(e))
                continue
            call = want.get(sender)
            if call is None or bid.auction != call.auction:
                self.late += 1   # (an earlier call's, or a second copy)
                continue
            got.append(bid)
            del want[sender]
        return got
