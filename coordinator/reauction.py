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


class ZenohExchange:
    def __init__(self, bus: ZenohBus, epoch: Callable[[], int], timeout: float = BID_TIMEOUT_S):
        self.bus, self.epoch, self.timeout = bus, epoch, timeout
        self._bids: queue.Queue[bytes] = queue.Queue()
        self.rounds = 0
        self.late = 0   # bids that came after their round
        bus.tap = self._tap

    def _tap(self, raw: bytes) -> bool:
        # (Zenoh's thread: a bid is queued for the round waiting, nothing else)
        if peek_type(raw) is HandoverBid:
            self._bids.put(raw)
            return True
        return False

    def close(self) -> None:
        self.bus.tap = None

    def __call__(self, calls: list[HandoverCall]) -> list[HandoverBid]:
        self.rounds += 1
        want = {c.robot: c for c in calls}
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
