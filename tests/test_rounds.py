"""Concurrent auctions in rounds (agents.rounds): the plan is a pure function
of map, starts and config, bids from the view equal the trees' own, and the
critical path is far shorter than one auction at a time."""
from __future__ import annotations

import random

import pytest

from coordinator.inprocess import make_agents, run_in_memory
from coordinator.plan import RunConfig
from coordinator.planner import plan_in_process
from protocol.bus import InMemoryBus
from protocol.codec import Limits
from protocol.messages import Award, Result, Round
from stc.checker import check_plan
from stc.graph import build_graph
from stc.maps import load_map, random_starts
from stc.roots import assign_roots

from helpers import view_bids_checked

CASES = [("office", None, 0), ("random:40x40:0.1:mega:2", 12, 3), ("random:30x30:0.15:unit:2", 6, 7),
         ("living-room", None, 0),
         # the last round's awards reach past a batch boundary: they must still reach everyone
         ("random:48x48:0.1:mega:2", 16, 2)]


def _starts(spec, n, seed):
    gm = load_map(spec)
    return gm, (random_starts(gm, n, seed) if n else list(gm.default_starts))


def _run(gm, starts, *, improve, policy="round-robin", shuffle=None, wire=False, shared=True):
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, starts), auctioneer=policy,
                         max_iter=int(0.375 * gm.free.sum()), shared_view=shared, improve=improve,
                         concurrent=True)
    bus = InMemoryBus(shuffle=shuffle, wire=Limits(len(starts), g.size) if wire else None)
    reps = run_in_memory(agents, bus, max_deliveries=10_000_000)
    return {r: (rep.edges, rep.path, rep.cost) for r, rep in sorted(reps.items())}, agents, bus


@pytest.mark.parametrize("spec,n,seed", CASES)
@pytest.mark.parametrize("improve", [False, True])
def test_concurrent_plans_are_complete_and_valid(spec, n, seed, improve):
    gm, starts = _starts(spec, n, seed)
    res = plan_in_process(gm, starts, RunConfig(improve=improve, concurrent=True))
    chk = check_plan(res.plan)
    assert chk.ok, chk.problems
    assert chk.metrics["coverage_rate"] == 1.0
    assert res.plan["config"]["auctions"] == "concurrent"


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("policy", ["round-robin", "min-cost"])
def test_any_delivery_order_and_private_views_give_the_same_plan(seed, policy):
    gm, starts = _starts("random:24x24:0.2:unit:%d" % seed, 5, seed)
    ref, _, _ = _run(gm, starts, improve=True, policy=policy)
    got, agents, _ = _run(gm, starts, improve=True, policy=policy, shuffle=random.Random(seed),
                          wire=True, shared=False)
    assert got == ref
    assert all(not a.held and not a.early for a in agents)


def test_rounds_hold_many_auctions_and_shorten_the_critical_path():
    gm, starts = _starts("random:64x64:0.1:mega:3", 20, 1)
    seq = plan_in_process(gm, starts, RunConfig(concurrent=False))
    conc = plan_in_process(gm, starts, RunConfig(concurrent=True))
    assert check_plan(conc.plan).ok
    hs, hc = seq.plan["metrics"]["critical_path_hops"], conc.plan["metrics"]["critical_path_hops"]
    assert 0 < hc * 4 < hs, (hc, hs)
    # every vertex was auctioned, in far fewer rounds than auctions
    _, agents, _ = _run(gm, starts, improve=False)
    leader = agents[0]
    assert 0 < leader.stats["rounds"] * 3 < leader.stats["auctions"]


def test_the_leader_keeps_only_awards_no_earlier_award_touches():
    """In every round, no kept award's participants include a robot that an
    award kept before it (in the round's order) changes: its winner or its loser."""
    gm, starts = _starts("random:40x40:0.1:mega:2", 12, 3)
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, starts), auctioneer="round-robin",
                         max_iter=int(0.375 * gm.free.sum()), shared_view=False, concurrent=True)
    leader = agents[0]
    kept_rounds = []
    close = type(leader)._close_round

    def spy(self, rd, out):
        # the participants of each result, on the view at the round's start
        who = {j: (self.view.participants(res.award[0].vertex) | {j}) if res.award else None
               for j, res in rd.results.items()}
        k0 = rd.k
        close(self, rd, out)
        kept = [a for a in self.view.log[k0:] if type(a) is Award and a.k > k0]
        kept_rounds.append((kept, who))

    leader._close_round = spy.__get__(leader)
    run_in_memory(agents, InMemoryBus(), max_deliveries=10_000_000)
    assert any(len(kept) > 1 for kept, _ in kept_rounds)
    for kept, who in kept_rounds:
        changed = set()
        for a in kept:
            assert not who[a.by] & changed, (a, changed)
            changed |= {a.winner, a.loser} - {-1}


@pytest.mark.parametrize("spec,n,seed", [("random:30x30:0.15:unit:2", 6, 7),
                                         ("random:40x40:0.1:mega:2", 12, 3), ("office", None, 0)])
def test_bids_from_the_view_are_the_trees_own(spec, n, seed):
    """Whenever the view can tell a robot's bid (plain vertices), it is the one
    the robot's tree gives (Algorithm 3), all through a run."""
    gm, starts = _starts(spec, n, seed)
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, starts), auctioneer="round-robin",
                         max_iter=int(0.375 * gm.free.sum()), shared_view=True, concurrent=True)
    assert view_bids_checked(agents, seed) > 50


def test_round_and_result_travel_on_the_wire():
    from protocol.codec import decode, encode

    L = Limits(6, 300)
    r = Round(12, 3, (0, 2, 5), (Award(12, 7, 2, 16, -1, 0),))
    assert decode(encode(r, -2 + 2, 1), L) == (0, 1, r)
    res = Result(12, 3, 5, (Award(13, 9, 5, 20, 1, 12),))
    assert decode(encode(res, 5), L) == (5, 0, res)
    import pytest as _pt

    from protocol.codec import DecodeError
    with _pt.raises(DecodeError):
        decode(encode(res, 4), L)   # a result must come from its auctioneer
