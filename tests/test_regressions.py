"""Bugs a code review found (this session), each as a test that failed
before its fix."""
from __future__ import annotations

import asyncio

import msgpack
import pytest

from coordinator.core import CoordinatorCore
from coordinator.inprocess import make_agents, run_in_memory
from protocol.bus import FaultyBus, InMemoryBus
from protocol.codec import BIG, CODES, PROTOCOL_VERSION, DecodeError, Limits, decode, encode
from protocol.messages import (COORD, Award, Batch, Begin, Bid, Hello, Paused, Release, Reset)
from stc.graph import build_graph
from stc.maps import load_map, random_starts
from stc.roots import assign_roots


def test_entries_past_a_gap_do_not_outlive_a_pause():
    """Robot 0 decided entries m+1.. and died before anyone else had m+1; a
    survivor holding m+2, m+3 past the gap must not apply them after the
    coordinator's Release (numbered m+1 in their place)."""
    gm = load_map("random:24x24:0.1:mega:1")
    starts = random_starts(gm, 3, 1)
    g = build_graph(gm.free)

    def mk():
        return make_agents(g, assign_roots(g, starts), auctioneer="round-robin",
                           max_iter=int(0.375 * gm.free.sum()), shared_view=False,
                           concurrent=True)
    ref = mk()
    run_in_memory(ref, InMemoryBus())
    log = ref[0].view.log
    m = next(i for i in range(5, len(log) - 3)
             if all(type(a) is Award and 2 not in (a.winner, a.loser) for a in log[i:i + 3]))
    a = mk()[2]
    a.handle(Begin((0, 1, 2)), 0)
    a.handle(Batch(tuple(log[:m])), 0)
    a.handle(Batch(tuple(log[m + 1:m + 3])), 0)   # m+2, m+3: m+1's batch was lost
    assert sorted(a.early) == [m + 2, m + 3]
    core = CoordinatorCore(3)
    core.start(0.0)
    for r in range(3):
        core.on_message(r, Hello(r, r), 0, 0.0)
    core.on_message(0, Batch(tuple(log[:m + 3])), 0, 0.0)
    (_, pause), = core.on_alive(0, False, 0.1)
    (_, paused), = a.handle(pause, pause.epoch)
    core.on_message(2, paused, pause.epoch, 0.2)
    (_, resume), = core.on_message(1, Paused(pause.epoch, 1, m, ()), pause.epoch, 0.2)
    assert resume.entries == (Release(m + 1, 0),)
    a.handle(resume, resume.epoch)
    assert a.applied == m + 1 == max(core.log)
    assert type(a.view.log[-1]) is Release


def test_a_robot_that_said_hello_and_then_exited_is_counted_once():
    c = CoordinatorCore(3)
    c.start(0.0)
    c.on_message(0, Hello(0, 100), 0, 0.1)
    c.on_exit(0, 1, 0.2)
    assert c.on_message(1, Hello(1, 101), 0, 0.3) == []   # robot 2 is still to come
    assert c.phase == "hello"


def test_releasing_a_robot_that_owned_nothing_keeps_the_papers_plan():
    """The first Resume releases the robots that never joined; that must not
    throw away the plan from before the regrowth (the fallback)."""
    gm = load_map("random:24x24:0.1:mega:1")
    starts = random_starts(gm, 3, 1)
    g = build_graph(gm.free)
    view = make_agents(g, assign_roots(g, starts), auctioneer="round-robin",
                       max_iter=100)[0].view
    view.release(2)                      # never joined: its start is free
    view.apply(Reset(1))
    assert view.snapshot is not None
    view.apply(Release(2, 2))            # owned nothing then
    assert view.snapshot is not None
    view.apply(Release(3, 1))            # owned its start
    assert view.snapshot is None


def test_a_huge_hop_count_cannot_stop_a_robot_sending():
    from protocol.keys import Keys
    from protocol.zenoh_bus import ZenohBus

    class Pub:
        out: list = []

        def put(self, raw):
            self.out.append(raw)

    class Session:
        pub = Pub()

        def declare_publisher(self, key, **kw):
            return self.pub

        def declare_subscriber(self, key, cb):
            return None

    limits = Limits(4, 100)
    s = Session()
    loop = asyncio.new_event_loop()
    try:
        bus = ZenohBus(s, Keys("r"), limits, loop)
        bus.attach(1, lambda *a: None)
        bus._on_raw(encode(Batch(()), 3, 0, None, BIG - 1))
        bus.send(1, COORD, Bid(1, 1, 5, False, 10, -1), 0)
        assert decode(s.pub.out[-1], limits)[2] == Bid(1, 1, 5, False, 10, -1)
    finally:
        loop.close()


@pytest.mark.parametrize("spec", ["loss =2", "loss=nan", "delay=inf", " dup = 1.5"])
def test_the_fault_spec_checks_the_range_of_every_value(spec):
    with pytest.raises(ValueError, match="ASTC_FAULTS"):
        FaultyBus.parse(spec)


@pytest.mark.parametrize("envelope", [
    [PROTOCOL_VERSION, CODES[Batch], 0, 0, 0, [[[1, -1, 3]]]],   # Release of robot -1
    [PROTOCOL_VERSION, CODES[Batch], 0, 0, 0, [[[1, 2, 1]]]],    # a Reset naming a robot
    [PROTOCOL_VERSION, CODES[Batch], -1, 0, 0, [[]]],            # sender ALL
])
def test_ids_out_of_range_do_not_decode(envelope):
    with pytest.raises(DecodeError):
        decode(msgpack.packb(envelope), Limits(4, 100))
