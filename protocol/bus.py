"""The transport interface, and the in-memory transport.

A bus connects endpoints (robot ids, and ``COORD`` for the coordinator).
``send(src, dest, msg, epoch)`` takes a message to one robot, to ``ALL``
(every other endpoint) or to ``COORD``, stamped with the sender's membership
epoch; ``attach(endpoint, deliver)`` registers the function that gets
``(sender, msg, epoch)`` for that endpoint.  ``connect_agent`` wires a
sans-I/O agent to any bus.  The Zenoh bus (``zenoh_bus``) has the same two
methods.
"""
from __future__ import annotations

from collections import deque
from typing import Callable, Protocol

from .codec import Limits, decode, encode
from .messages import ALL, COORD

Deliver = Callable[[int, object, int], None]


class Bus(Protocol):
    def attach(self, endpoint: int, deliver: Deliver) -> None: ...

    def send(self, src: int, dest: int, msg: object, epoch: int = 0) -> None: ...


def connect_agent(bus: Bus, agent) -> None:
    """Feed the agent whatever reaches its endpoint; send what it answers."""
    me = agent.me

    def deliver(sender: int, msg: object, epoch: int = 0) -> None:
        for dest, out in agent.handle(msg, epoch):
            bus.send(me, dest, out, agent.epoch)

    bus.attach(me, deliver)


class InMemoryBus:
    """Every endpoint in one process, messages in one FIFO (deterministic).

    With ``shuffle`` (a ``random.Random``) it delivers any pending message
    instead of the oldest; with ``wire`` (codec limits) each message is
    encoded and decoded on the way, exactly as on the Zenoh bus.
    """

    def __init__(self, *, shuffle=None, wire: Limits | None = None):
        self.endpoints: dict[int, Deliver] = {}
        self.queue: deque = deque()
        self.shuffle = shuffle
        self.wire = wire
        self.sent = 0
        self.delivered = 0

    def attach(self, endpoint: int, deliver: Deliver) -> None:
        self.endpoints[endpoint] = deliver

    def send(self, src: int, dest: int, msg: object, epoch: int = 0) -> None:
        if self.wire is not None:
            _, epoch, msg = decode(encode(msg, src, epoch, self.wire.key), self.wire)
        self.sent += 1
        self.queue.append((src, dest, msg, epoch))

    def _next(self):
        q = self.queue
        if self.shuffle is None or len(q) == 1:
            return q.popleft()
        i = self.shuffle.randrange(len(q))
        q.rotate(-i)
        item = q.popleft()
        q.rotate(i)
        return item

    def run(self, max_deliveries: int | None = None) -> None:
        """Deliver until nothing is pending."""
        q = self.queue
        eps = self.endpoints
        while q:
            src, dest, msg, epoch = self._next()
            if dest == ALL:
                targets = [d for e, d in eps.items() if e != src]
            else:
                d = eps.get(dest)
                targets = [d] if d is not None else []
            for deliver in targets:
                self.delivered += 1
                deliver(src, msg, epoch)
            if max_deliveries is not None and self.delivered > max_deliveries:
                raise RuntimeError("in-memory run did not terminate")


__all__ = ["Bus", "InMemoryBus", "connect_agent", "ALL", "COORD"]
