"""A deterministic simulation of the swarm: every agent and the coordinator's
core in one process, a seeded scheduler, a fake clock, and injected faults
(``sim.faults.Faults``).

Messages take a random time to arrive (so they overtake each other), may be
lost or duplicated; robots may be killed (they stop; the coordinator hears
of it as from a liveliness token) or paused (they stop reading, their token
goes after the lease, and later they read everything that queued up).
Every time here is simulated (the fake clock ``Simulation.now``): nothing
sleeps.  Everything comes from one ``random.Random(seed)``, so a seed
replays exactly (``python -m sim --help``).
"""
from __future__ import annotations

import heapq
import random
from dataclasses import dataclass

from agents.agent import Agent
from coordinator.core import CoordinatorCore, CoreConfig
from protocol.codec import Limits, decode, encode
from protocol.messages import ALL, COORD, Hello, Report

from .faults import Faults

TICK = 0.05       # how often agents and coordinator see the clock
DETECT = 0.01     # a killed process's token goes this fast (the kernel closes its socket)


@dataclass
class SimResult:
    reports: dict[int, Report]
    dead: set[int]
    time: float
    finished: bool
    failure: str | None
    deliveries: int
    recoveries: list
    log: dict


class Simulation:
    def __init__(self, agents: list[Agent], faults: Faults, seed: int, *,
                 core_cfg: CoreConfig | None = None, wire: Limits | None = None,
                 check=None, time_limit: float = 600.0):
        self.agents = {a.me: a for a in agents}
        self.faults = faults
        self.rng = random.Random(seed)
        self.core = CoordinatorCore(len(agents), core_cfg or CoreConfig(
            ready_timeout=2.0, stall_timeout=1.0, pause_retry=0.25, pause_tries=8, give_up=60.0))
        self.wire = wire
        self.check = check          # called after every step: check(sim)
        self.time_limit = time_limit
        self.now = 0.0
        self.seq = 0
        self.events: list = []
        self.killed: set[int] = set()
        self.paused: dict[int, float] = {}      # robot -> until
        self.backlog: dict[int, list] = {}      # what a paused robot will read
        self.replaying = 0
        self.deliveries = 0

    # -- the scheduler ------------------------------------------------------
    def _at(self, t: float, kind: str, *payload) -> None:
        self.seq += 1
        heapq.heappush(self.events, (t, self.seq, kind, payload))

    def send(self, src: int, dest: int, msg: object, epoch: int) -> None:
        if self.wire is not None:
            _, epoch, msg = decode(encode(msg, src, epoch, self.wire.key), self.wire)
        if dest == ALL:
            targets = [r for r in self.agents if r != src] + ([COORD] if src != COORD else [])
        else:
            targets = [dest]
        f, rng = self.faults, self.rng
        if dest == src:  # an agent's next step, to itself: local, no fault
            self._at(self.now, "msg", src, src, msg, epoch)
            return
        for t in targets:
            if src == t:
                continue
            if f.loss and rng.random() < f.loss:
                continue
            copies = 2 if f.dup and rng.random() < f.dup else 1
            for _ in range(copies):
                delay = f.latency + (rng.random() * f.jitter if f.jitter else 0.0)
                self._at(self.now + delay, "msg", src, t, msg, epoch)

    def _out(self, src: int, out, epoch: int) -> None:
        for dest, msg in out:
            self.send(src, dest, msg, epoch)

    # -- running ------------------------------------------------------------
    def run(self) -> SimResult:
        core = self.core
        core.start(0.0)
        for t, r in self.faults.kills:
            self._at(t, "kill", r)
        for t0, t1, r in self.faults.pauses:
            self._at(t0, "pause", r, t1)
        for r in self.agents:
            self._at(self.rng.random() * 0.01, "hello", r)
        self._at(TICK, "tick")
        while self.events and self.now < self.time_limit:
            if core.finished and not self.paused and not self.replaying:
                break  # (a paused robot still wakes up and reads what it missed)
            t, _, kind, payload = heapq.heappop(self.events)
            self.now = t
            if kind == "msg":
                self._deliver(*payload)
            elif kind == "replay":
                self.replaying -= 1
                self._deliver(*payload)
            elif kind == "tick":
                if not core.finished:
                    self._out(COORD, core.tick(t), core.epoch)
                for r, a in self.agents.items():
                    if r not in self.killed and r not in self.paused:
                        self._out(r, a.tick(t), a.epoch)
                self._at(t + TICK, "tick")
            elif kind == "hello":
                # like the agent process: say hello until the auction begins
                r = payload[0]
                if r not in self.killed and not self.agents[r].started:
                    self.send(r, COORD, Hello(r, 1000 + r), 0)
                    self._at(t + 0.5, "hello", r)
            elif kind == "kill":
                r = payload[0]
                if r not in self.killed:
                    self.killed.add(r)
                    self._at(t + DETECT, "gone", r)
            elif kind == "gone":
                self._out(COORD, core.on_alive(payload[0], False, t), core.epoch)
                if core.phase == "hello":
                    self._out(COORD, core.on_exit(payload[0], 9, t), core.epoch)
            elif kind == "pause":
                r, until = payload
                if r not in self.killed:
                    self.paused[r] = until
                    self.backlog.setdefault(r, [])
                    self._at(t + self.faults.lease, "lease", r)
                    self._at(until, "wake", r)
            elif kind == "lease":
                r = payload[0]
                if r in self.paused:
                    self._out(COORD, core.on_alive(r, False, t), core.epoch)
            elif kind == "wake":
                r = payload[0]
                self.paused.pop(r, None)
                for item in self.backlog.pop(r, []):
                    self.replaying += 1
                    self._at(t, "replay", *item)
                self._out(COORD, core.on_alive(r, True, t), core.epoch)
            if self.check is not None:
                self.check(self)
        return SimResult({r: m for r, m in core.reports.items()}, set(core.dead), self.now,
                         core.phase == "finished", core.failure, self.deliveries,
                         list(core.recoveries), dict(core.log))

    def _deliver(self, src: int, dest: int, msg: object, epoch: int) -> None:
        self.deliveries += 1
        if dest == COORD:
            self._out(COORD, self.core.on_message(src, msg, epoch, self.now), self.core.epoch)
            return
        if dest in self.killed:
            return
        if dest in self.paused:
            self.backlog[dest].append((src, dest, msg, epoch))
            return
        a = self.agents[dest]
        self._out(dest, a.handle(msg, epoch, self.now), a.epoch)

