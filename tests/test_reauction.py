"""A hand-over's re-auction (issue 16): the survivors nearest to a lost
robot's work bid their travel costs to it (agents.handover_bids,
stc.detours.travel_table); the coordinator prices their stretches from the
bids and picks the winners (coordinator.handover, coordinator.mission);
over Zenoh the call waits for the bids (coordinator.reauction)."""
import random
import threading

import numpy as np
import pytest

from agents.handover_bids import StretchBidder
from agents.mission import MissionDriver
from coordinator import handover
from coordinator.mission import MissionCore, Replanning
from coordinator.reauction import ZenohExchange
from protocol.codec import DecodeError, Limits, decode_envelope, encode
from protocol.messages import COORD, Execute, HandoverBid, HandoverCall, Members
from stc.detours import walkable
from stc.entries import CellGraph, bfs_from, bfs_many
from stc.maps import load_map

from test_handover import _office_failures


def _random_walk(rng, cells, n):
    x = rng.choice(sorted(cells))
    out = [x]
    for _ in range(n - 1):
        nb = [y for y in ((x[0] + 1, x[1]), (x[0] - 1, x[1]), (x[0], x[1] + 1), (x[0], x[1] - 1))
              if y in cells]
        x = rng.choice(nb) if nb else x
        out.append(x)
    return out


@pytest.mark.parametrize("name", ["office", "random:40x40:0.2:mega:3"])
def test_many_searches_at_once_are_each_search_alone(name):
    """``bfs_many`` (64 sources a word, the grid's words shifted) gives each
    source's own breadth-first distances, at every cell or at some, up to a
    depth."""
    gm = load_map(name)
    cg = CellGraph(gm.free)
    rng = random.Random(3)
    cells = {tuple(int(v) for v in x) for x in np.argwhere(gm.free)}
    src = [cg.of(x) for x in _random_walk(rng, cells, 70)] + \
        [rng.randrange(len(cg)) for _ in range(30)]   # (clustered, then anywhere; > 64)
    alone = np.stack([bfs_from(cg.nbr, [s], [0]) for s in src])
    assert np.array_equal(bfs_many(cg.index, src), alone)
    at = np.array(sorted(rng.sample(range(len(cg)), 50)) + src[:3] + [src[0]])
    assert np.array_equal(bfs_many(cg.index, src, at), alone[:, at])   # (twice: both)
    assert np.array_equal(bfs_many(cg.index, src, depth=7), np.where(alone <= 7, alone, -1))
    assert (alone > 7).any()   # (the depth cut something)


def test_a_bid_is_its_survivors_travel_costs_to_the_work():
    """A bidder's table: from each cell of the work, the steps to each cell
    of its path (-1 for one a lost robot stands in), then to each cell of
    the work, never through a blocked cell, and -1 past the horizon."""
    gm = load_map("office")
    rng = random.Random(5)
    cells = {tuple(int(v) for v in x) for x in np.argwhere(gm.free)}
    path = _random_walk(rng, cells, 30)
    work = sorted(set(_random_walk(rng, cells, 25)) - set(path))
    blocked = (path[10],)
    bidder = StretchBidder(1, gm.free)
    call = HandoverCall(1, 4, 25, 0, len(path) - 2, tuple(work), tuple(path), blocked)
    bid = bidder.on_call(call)
    assert bid.robot == 1 and bid.auction == 4
    table = np.frombuffer(bid.table, dtype="<i2").reshape(len(work), len(path) + len(work))
    cg = CellGraph(walkable(gm.free, blocked))
    for k, x in enumerate(work):
        d = bfs_from(cg.nbr, [cg.of(x)], [0])
        want = [(-1 if cg.of(y) < 0 or d[cg.of(y)] > 25 else d[cg.of(y)]) for y in path + work]
        assert table[k].tolist() == want
    assert (table[:, 10] == -1).all() and (table > 0).any()
    # bidders in one process (the simulation) share their searches: the
    # same bids, each its own
    shared = {}
    for r in (1, 1, 3):
        other = call._replace(robot=r, path=tuple(path[r:]))
        mine = StretchBidder(r, gm.free).on_call(other)
        assert StretchBidder(r, gm.free, shared).on_call(other) == mine
    assert len(shared) == 1
    assert bidder.on_call(call._replace(robot=2)) is None           # (not its call)
    assert bidder.on_call(call._replace(cells=(path[10],))) is None  # (work where none may go)


def test_a_call_and_a_bid_go_on_the_wire_and_back():
    table = np.arange(-1, 11, dtype="<i2").reshape(3, 4).tobytes()
    call = HandoverCall(2, 7, 60, 3, 9, ((1, 1), (1, 2), (9, 9)), ((2, 2), (2, 3)), ((5, 5),))
    bid = HandoverBid(2, 7, table)
    limits = Limits(robots=4, vertices=100)
    for msg, sender in ((call, COORD), (bid, 2)):
        assert decode_envelope(encode(msg, sender), limits)[3] == msg
    with pytest.raises(DecodeError):   # (a bid speaks for its own robot only)
        decode_envelope(encode(bid, 1), limits)
    with pytest.raises(DecodeError):   # (int16s: an even number of bytes)
        decode_envelope(encode(bid._replace(table=table[:-1]), 2), limits)
    with pytest.raises(DecodeError):   # (only the coordinator calls)
        decode_envelope(encode(call, 2), limits)
    # a big bid (a long walk on a big map) goes through; a big call does not
    big = HandoverBid(2, 7, bytes(2 * 400 * 700))
    assert decode_envelope(encode(big, 2), limits)[3] == big
    with pytest.raises(DecodeError):
        decode_envelope(encode(call._replace(cells=((1, 1),) * 100_000), COORD), limits)


def _bidders_exchange(free, drop=(), log=None):
    """Each call answered by its survivor's own bidder (its own searches of
    the map), every call and bid through the codec."""
    bidders = {}
    limits = Limits(robots=64, vertices=1 << 20)

    def exchange(calls):
        out = []
        for c in calls:
            c = decode_envelope(encode(c, COORD), limits)[3]
            if log is not None:
                log.append(c.robot)
            if c.robot in drop:
                continue
            b = bidders.setdefault(c.robot, StretchBidder(c.robot, free)).on_call(c)
            out.append(decode_envelope(encode(b, c.robot), limits)[3])
        return out
    return exchange


def _core(gm, paths, exchange):
    core = MissionCore(gm.free, [p[0] for p in paths.values()], dict(paths), exchange=exchange)
    core._rp = Replanning(0.0, [])   # (the re-planning MissionCore._auction counts in)
    return core


def test_the_survivors_bids_give_the_plan_the_coordinators_own_searches_give(monkeypatch):
    """On the docked office's nine failures: with no horizon, the hand-over
    priced from the survivors' bids is the one the coordinator's own
    searches give (the same pieces, starts, cuts and finish); with the
    horizon, on these failures, too."""
    gm, failures = _office_failures()
    for slack in (handover.TABLE_MAX, 0):
        monkeypatch.setattr(handover, "HORIZON_SLACK", slack)
        for paths, now, dead, covered in failures:
            core = _core(gm, paths, _bidders_exchange(gm.free))
            mine = handover.hand_over(gm.free, paths, now, dead, covered)
            bid = handover.hand_over(gm.free, paths, now, dead, covered, auction=core._auction)
            assert (bid.pieces, bid.starts, bid.finish, bid.cut) == \
                (mine.pieces, mine.starts, mine.finish, mine.cut)
            assert core._rp.rounds == 1 and core._rp.bids == 5   # (every survivor bid)


def test_a_bidder_that_does_not_answer_is_priced_by_the_coordinator_and_called_once():
    """A survivor that does not answer in time (slow on a loaded machine,
    or dead unseen) is priced by the coordinator's own searches, as without
    an auction, not left out: the plan is the coordinator's (each survivor
    muted in turn, on three of the office's failures); the next try of the
    same re-planning does not call it again."""
    gm, failures = _office_failures()
    for paths, now, dead, covered in failures[::4]:
        mine = handover.hand_over(gm.free, paths, now, dead, covered)
        for mute in (r for r in paths if r not in dead):
            log = []
            core = _core(gm, paths, _bidders_exchange(gm.free, drop={mute}, log=log))
            for _ in range(2):
                ho = handover.hand_over(gm.free, paths, now, dead, covered,
                                        auction=core._auction)
                assert (ho.pieces, ho.starts, ho.finish) == \
                    (mine.pieces, mine.starts, mine.finish)
            assert log.count(mute) == 1 and core._rp.silent == {mute}


def test_a_bid_that_cannot_be_is_not_taken_and_a_bid_is_asked_for_once():
    """A bid whose distances cannot be (below the cells' Manhattan distance:
    a bidder claiming ways it does not have, or past the horizon) is not
    taken: its bidder is priced by the coordinator, and the plan is the one
    honest bids give.  A second try of the same re-planning with the same
    call does not call again: the bids are kept."""
    gm, failures = _office_failures()
    paths, now, dead, covered = failures[4]
    honest = _bidders_exchange(gm.free)
    liar, log = 2, []

    def exchange(calls):
        log.extend(c.robot for c in calls)
        bids = honest(calls)
        return [b._replace(table=bytes(len(b.table))) if b.robot == liar else b for b in bids]
    core = _core(gm, paths, exchange)
    mine = handover.hand_over(gm.free, paths, now, dead, covered)
    for _ in range(2):
        ho = handover.hand_over(gm.free, paths, now, dead, covered, auction=core._auction)
        assert (ho.pieces, ho.finish) == (mine.pieces, mine.finish)
    assert ho.pieces.get(liar)   # (zeros would have won it everything, or nothing)
    assert core._rp.silent == {liar} and sorted(log) == sorted(r for r in paths if r not in dead)
    assert core._rp.rounds == 1 and core._rp.bids == 4


def test_work_too_big_for_a_bid_is_priced_by_the_coordinator_for_everyone(monkeypatch):
    """When a bid would be bigger than TABLE_ENTRIES for any bidder, nobody
    is called (not some called and the rest left out): the coordinator
    prices the work itself, for all."""
    gm, failures = _office_failures()
    paths, now, dead, covered = failures[0]
    called = []
    core = _core(gm, paths, lambda calls: called.extend(calls) or [])
    monkeypatch.setattr(handover, "TABLE_ENTRIES", 1000)
    ho = handover.hand_over(gm.free, paths, now, dead, covered, auction=core._auction)
    mine = handover.hand_over(gm.free, paths, now, dead, covered)
    assert called == [] and (ho.pieces, ho.finish) == (mine.pieces, mine.finish)


def test_with_no_bid_at_all_the_coordinator_prices_the_work_itself():
    gm, failures = _office_failures()
    paths, now, dead, covered = failures[0]
    core = _core(gm, paths, lambda calls: [])
    ho = handover.hand_over(gm.free, paths, now, dead, covered, auction=core._auction)
    mine = handover.hand_over(gm.free, paths, now, dead, covered)
    assert (ho.pieces, ho.finish) == (mine.pieces, mine.finish) and core._rp.bids == 0


def test_work_beyond_every_bidders_horizon_is_priced_by_the_coordinator(monkeypatch):
    """Bids that cannot cover the work (here every horizon 0: a bidder knows
    no way anywhere) do not lose it: the coordinator prices it itself, the
    plan its own searches give (fuzzed: the last survivor of 4, its way back
    from the work past its horizon, and all the work was dropped)."""
    gm, failures = _office_failures()
    paths, now, dead, covered = failures[1]
    monkeypatch.setattr(handover, "HORIZON_SLACK", -handover.TABLE_MAX)
    core = _core(gm, paths, _bidders_exchange(gm.free))
    ho = handover.hand_over(gm.free, paths, now, dead, covered, auction=core._auction)
    mine = handover.hand_over(gm.free, paths, now, dead, covered)
    assert core._rp.bids == 5
    assert ho is not None and (ho.pieces, ho.starts, ho.finish) == \
        (mine.pieces, mine.starts, mine.finish)


def test_the_mission_core_re_auctions_a_loss_and_splices_what_the_bids_decide():
    """MissionCore with an exchange: a robot lost, one call to each of its
    survivors, and the splices (and the membership before them) those of
    the coordinator's own pricing."""
    gm, failures = _office_failures()
    paths, now, dead, covered = failures[3]
    [victim] = dead
    out = {}
    for exchange in (None, _bidders_exchange(gm.free)):
        core = MissionCore(gm.free, [p[0] for p in paths.values()], dict(paths), speed=1.0,
                           margin_s=2.0, exchange=exchange)
        core.start()
        core.on_failure(victim, "killed", float(now))
        out[exchange is None] = [m for _, m in core.replan(float(now))]
        rp = core.replanning[-1]
        assert (rp.rounds, rp.bids) == ((0, 0) if exchange is None else (1, 5))
    assert out[True] == out[False] and any(not isinstance(m, Members) for m in out[True])


def test_an_agent_bids_while_it_drives_and_not_once_left_out():
    gm = load_map("office")
    path = [(1, c) for c in range(1, 8)]
    assert all(gm.free[x] for x in path)
    d = MissionDriver(1, 10.0, free=gm.free)
    call = HandoverCall(1, 1, 50, 0, 5, ((2, 1), (2, 2)), tuple(path), ())
    assert d.on_message(call, 0.0) == []        # (no mission yet: nothing to bid from)
    d.on_message(Execute(1, 0, tuple(path)), 0.0)
    [(dest, bid)] = d.on_message(call, 0.1)
    assert dest == COORD and isinstance(bid, HandoverBid) and bid.auction == 1
    table = np.frombuffer(bid.table, dtype="<i2").reshape(2, len(path) + 2)
    assert table[0, 0] == 1 and table[1, 1] == 1     # (each beside its path)
    d.on_message(Members(1, (0, 2)), 0.2)            # left out: halts for good
    assert d.on_message(call, 0.3) == []
    assert MissionDriver(1, 10.0).on_message(call, 0.0) == []   # (no map: no bids)


class _LoopbackBus:
    """The coordinator's bus as ZenohExchange sees it: each call is answered
    from another thread, as Zenoh's callbacks are, by that survivor's real
    bidder, encoded as on the wire, after a stale bid of an earlier call;
    robots in ``mute`` never answer."""

    def __init__(self, free, mute=()):
        self.limits = Limits(robots=8, vertices=1 << 20)
        self.tap = None
        self.bidders = {r: StretchBidder(r, free) for r in range(8)}
        self.mute = set(mute)
        self.rejected = 0
        self.threads = []

    def reject(self, why):
        self.rejected += 1

    def send(self, src, dest, msg, epoch=0):
        if dest in self.mute:
            return
        bid = self.bidders[dest].on_call(msg)

        def answer():
            stale = bid._replace(auction=bid.auction - 1)
            assert self.tap(encode(stale, dest)) and self.tap(encode(bid, dest))
        th = threading.Thread(target=answer)
        self.threads.append(th)
        th.start()


def test_a_call_over_the_bus_waits_for_every_bid_and_no_longer_than_its_timeout():
    gm = load_map("office")
    path = tuple((1, c) for c in range(1, 8))
    calls = [HandoverCall(r, 3, 50, 0, 5, ((2, 1), (2, 2)), path, ()) for r in (1, 2, 3)]
    bus = _LoopbackBus(gm.free, mute={2})
    ex = ZenohExchange(bus, lambda: 1, timeout=0.3)
    honest = bus.bidders[1].on_call(calls[0])
    # a bid that comes while no call waits is dropped, not taken later
    assert bus.tap(encode(honest._replace(table=bytes(len(honest.table))), 1))
    bids = ex(calls)
    for th in bus.threads:
        th.join()
    assert sorted(b.robot for b in bids) == [1, 3]              # the mute one left out
    assert all(b.auction == 3 for b in bids) and ex.late == 3   # the stale ones dropped
    assert [b for b in bids if b.robot == 1] == [honest]
    ex.close()
    assert bus.tap is None


def test_a_simulated_mission_re_auctions_each_loss_and_covers_everything():
    """The deterministic mission simulation with the agents' bidders: two
    kills, on a lossy wire (a call or a bid may be lost); every loss is
    re-auctioned, and the mission covers every cell it can reach."""
    from execution.check import check_timeline
    from sim.mission import MissionFaults, simulate_mission

    gm, failures = _office_failures()
    paths = failures[0][0]
    T = max(len(p) for p in paths.values()) / 40.0
    starts = [p[0] for p in paths.values()]
    m = simulate_mission(gm.free, starts, paths,
                         MissionFaults(kills=[(0.3 * T, 1), (0.6 * T, 4)], loss=0.05),
                         speed=40.0, seed=2)
    chk = check_timeline(m.rows, gm.free, {r: starts[r] for r in paths}, m.failures)
    assert chk.ok, chk.problems
    tr = m.core.tracker
    assert tr.covered_count + len(m.core.unreached) >= tr.reachable - 6   # (the dead ones' cells)
    assert [rp.rounds >= 1 for rp in m.core.replanning] == [True, True]
    assert all(rp.bids >= 1 for rp in m.core.replanning)


def test_a_simulated_mission_with_the_bids_is_the_one_with_the_coordinators_pricing():
    """The simulation's bidders (sharing their searches) decide the same
    hand-over as the coordinator's own pricing: the same timeline, to the
    step (on two of the office's failures)."""
    from sim.mission import MissionFaults, simulate_mission

    gm, failures = _office_failures()
    paths = failures[0][0]
    T = max(len(p) for p in paths.values()) / 40.0
    starts = [p[0] for p in paths.values()]
    for at, victim in ((0.3, 0), (0.6, 3)):
        got = [simulate_mission(gm.free, starts, paths, MissionFaults(kills=[(at * T, victim)]),
                                speed=40.0, auction=auction) for auction in (True, False)]
        assert [(e.t, e.robot, e.row, e.col) for e in got[0].rows] == \
            [(e.t, e.robot, e.row, e.col) for e in got[1].rows]
        assert got[0].core.replanning[0].bids == 5 and got[1].core.replanning[0].bids == 0
