"""The agents as a system: determinism, message order, wire format, policies."""
import random
from collections import Counter

import pytest

from agents.agent import Agent
from coordinator.inprocess import make_agents, run_in_memory
from protocol.bus import InMemoryBus
from protocol.codec import Limits
from protocol.messages import Award, Quote, Reset, Restore
from stc.graph import build_graph
from stc.maps import load_map, random_starts
from stc.roots import assign_roots


def run(gm, starts, policy="round-robin", shuffle=None, wire=False, shared=True, max_iter=None):
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)
    mi = max_iter if max_iter is not None else int(0.375 * gm.free.sum())
    agents = make_agents(g, roots, auctioneer=policy, max_iter=mi, shared_view=shared)
    bus = InMemoryBus(shuffle=shuffle, wire=Limits(len(starts), g.size) if wire else None)
    reps = run_in_memory(agents, bus, max_deliveries=10_000_000)
    return {r: (rep.edges, rep.path, rep.cost) for r, rep in sorted(reps.items())}, agents


@pytest.fixture(scope="module")
def office():
    gm = load_map("office")
    return gm, list(gm.default_starts)


@pytest.mark.parametrize("policy", ["round-robin", "min-cost"])
def test_same_inputs_same_plan(office, policy):
    gm, starts = office
    a, _ = run(gm, starts, policy)
    b, _ = run(gm, starts, policy)
    assert a == b


@pytest.mark.parametrize("policy", ["round-robin", "min-cost"])
def test_private_views_give_the_same_plan_as_a_shared_view(policy):
    gm = load_map("random:30x30:0.15:unit:4")
    starts = random_starts(gm, 7, 3)
    assert run(gm, starts, policy, shared=True)[0] == run(gm, starts, policy, shared=False)[0]


@pytest.mark.parametrize("seed", range(4))
def test_any_delivery_order_and_the_wire_give_the_same_plan(seed):
    # Private views (as over Zenoh), messages delivered in a random order and
    # through the msgpack codec: agents hold what arrives early.
    gm = load_map("random:24x24:0.2:unit:%d" % seed)
    starts = random_starts(gm, 5, seed)
    policy = ["round-robin", "min-cost"][seed % 2]
    ref, _ = run(gm, starts, policy, shared=False)
    got, agents = run(gm, starts, policy, shuffle=random.Random(seed), wire=True, shared=False)
    assert got == ref
    assert all(not a.held and not a.early for a in agents)


@pytest.mark.parametrize("policy", ["round-robin", "min-cost"])
def test_the_run_ends_with_every_robot_asleep(office, policy):
    gm, starts = office
    _, agents = run(gm, starts, policy, max_iter=10**9)
    k = agents[0].view.seq
    assert all(a.applied == k for a in agents)
    # Algorithm 2 run once more for every robot finds nothing to auction
    assert [a._choose(k) for a in agents] == [None] * len(agents)
    assert agents[0].view.unassigned == 0


def test_max_iter_stops_the_auction_once_every_vertex_is_taken(office):
    gm, starts = office
    plan, agents = run(gm, starts, max_iter=0)
    g = agents[0].g
    owned = set().union(*[set(a.tree.mask) for a in agents])
    assert len(owned) == g.size        # complete although the budget was spent at once
    log = agents[0].view.log
    last_new = max(a.k for a in log if a.loser < 0)
    assert log[-1].k == last_new       # and not one auction more
    assert any(a.loser >= 0 for a in log)  # Rule 2 went on while vertices were left


def test_only_robots_that_can_bid_are_asked():
    # Announcements go to the owner of v_a and its neighbours' owners only.
    gm = load_map("random:40x40:0.1:mega:2")
    starts = random_starts(gm, 10, 1)
    _, agents = run(gm, starts)
    announced = sum(a.stats["announces"] for a in agents)
    auctions = sum(a.stats["auctions"] for a in agents)
    assert announced <= 4 * auctions  # at most owner + 4 neighbours, minus the auctioneer
    assert sum(a.stats["bids"] for a in agents) == announced


def _recount(view) -> None:
    """The view's incremental bookkeeping equals a recount from its owners."""
    n = len(view.members)
    nbr, owner = view.t.nbr, view.owner
    members = [set() for _ in range(n)]
    for v, o in enumerate(owner):
        if o >= 0:
            members[o].add(v)
    assert members == view.members
    for j in range(n):
        ua = sum(1 for x in members[j] for u in nbr[x] if u >= 0 and owner[u] < 0)
        assert ua == view.unassigned_pairs[j]
        borders, frontier = {}, {}
        for x in members[j]:
            for u in nbr[x]:
                if u >= 0 and owner[u] != j:
                    frontier[u] = frontier.get(u, 0) + 1
                    if owner[u] >= 0:
                        borders[owner[u]] = borders.get(owner[u], 0) + 1
        assert borders == view.borders[j]
        assert frontier == view.frontier[j]
        assert view.nonplain[j] == sum(1 for x in members[j] if not view.t.plain[x])
    pos = view.t.g.pos
    key = (lambda z: (z.real, z.imag))
    assert sorted(view.assigned_z[:view.n_assigned].tolist(), key=key) \
        == sorted((complex(*pos[v]) for v in range(len(owner)) if owner[v] >= 0), key=key)


def test_view_bookkeeping_and_sleep_oracle_are_exact():
    """The view's incremental pair counts equal a recount, and "surely asleep"
    is never said of a robot that would hold an auction (checked at every
    turn of a run)."""
    from agents import agent as agent_mod
    from agents.auctioneer import choose_rule2, rule1_candidates

    gm = load_map("random:30x30:0.2:unit:9")
    starts = random_starts(gm, 8, 2)
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)
    agents = make_agents(g, roots, auctioneer="min-cost", max_iter=10**6)
    view = agents[0].view
    checked = {"said": 0, "turns": 0}
    orig = agent_mod.Agent._take_turn

    def spy(self, k, passes, out):
        checked["turns"] += 1
        for a in agents:
            view._asleep[a.me] = None
            if view.surely_asleep(a.me, k, a.cfg.max_iter, a.alive):
                checked["said"] += 1
                assert not rule1_candidates(a.tree, view, a.t)[0]
                assert choose_rule2(a.me, a.tree, view, a.t, a.root_vertices, g.pos, a.alive) is None
        _recount(view)
        return orig(self, k, passes, out)

    agent_mod.Agent._take_turn = spy
    try:
        run_in_memory(agents)
    finally:
        agent_mod.Agent._take_turn = orig
    assert checked["turns"] > 100 and checked["said"] > 0


def test_view_bookkeeping_through_transfers_resets_restores_and_releases():
    """A fresh view fed a whole improved run's log (transfers that move
    pieces, the Reset and Restores of the improvement phase), then robots'
    releases, keeps its counts equal to a recount after every entry."""
    from agents.view import OwnershipView, root_costs
    from protocol.messages import Release, Restore

    gm = load_map("random:30x30:0.2:unit:3")
    starts = random_starts(gm, 7, 5)
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)
    agents = make_agents(g, roots, auctioneer="round-robin", max_iter=int(0.375 * gm.free.sum()),
                         improve=True)
    run_in_memory(agents)
    log = agents[0].view.log
    assert Counter(type(e).__name__ for e in log)["Reset"] == 1
    assert any(type(e) is Award and e.more for e in log)   # a piece moved at once
    t, rv = agents[0].t, [r.vertex for r in roots]
    view = OwnershipView(t, rv, root_costs(t, rv, (), None))
    for e in log:
        view.apply(e)
        _recount(view)
    if view.snapshot is not None:   # (the improved plan won) and back to the paper's
        before = list(view.snapshot[0])
        view.apply(Restore(len(view.log) + 1))
        _recount(view)
        assert view.owner == before
    for r in (2, 5):
        view.apply(Release(len(view.log) + 1, r))
        _recount(view)
        assert not view.members[r]


def _would_pass(a, view, k) -> bool:
    """Does agent a pass its turn at log position k (Algorithm 2), by the
    rules themselves (not the view's oracle)?"""
    from agents.auctioneer import choose_rule2, rule1_candidates
    if rule1_candidates(a.tree, view, a.t)[0]:
        return False
    if k >= a.cfg.max_iter and not view.growing():
        return True
    return choose_rule2(a.me, a.tree, view, a.t, a.root_vertices, a.g.pos, a.alive) is None


@pytest.mark.parametrize("concurrent", [False, True])
def test_a_remembered_asleep_is_still_true_whenever_it_is_read(concurrent):
    """The view remembers "surely asleep" (and, in rounds, the robots that
    passed) until the robot or one bordering it is touched by a move: at
    every turn and round, each robot the memory says is asleep, without
    asking the oracle again, would indeed pass."""
    from agents import agent as agent_mod

    gm = load_map("random:40x40:0.2:unit:5")
    starts = random_starts(gm, 16, 4)
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)
    agents = make_agents(g, roots, auctioneer="round-robin", max_iter=int(0.375 * gm.free.sum()),
                         improve=True, concurrent=concurrent)
    view = agents[0].view
    seen = {"remembered": 0}
    name = "_start_round" if concurrent else "_take_turn"
    orig = getattr(agent_mod.Agent, name)
    asked = []
    oracle = view._surely_asleep

    def counting(*args):
        asked.append(1)
        return oracle(*args)

    view._surely_asleep = counting

    def spy(self, k, *rest):
        self._flush()
        for a in agents:
            before = len(asked)
            if view.surely_asleep(a.me, k, a.cfg.max_iter, a.alive) and len(asked) == before:
                seen["remembered"] += 1
                assert _would_pass(a, view, k), (k, a.me)
        return orig(self, k, *rest)

    setattr(agent_mod.Agent, name, spy)
    try:
        run_in_memory(agents)
    finally:
        setattr(agent_mod.Agent, name, orig)
    assert seen["remembered"] > 20


def test_the_sequential_auction_asks_only_for_the_bids_its_view_cannot_tell(monkeypatch):
    """With the improvement phase (not --paper) the auctioneer of the
    one-at-a-time auction takes the bids the view tells exactly
    (auctioneer.view_bid) instead of asking: the same plan, fewer messages.
    (Unit obstacles: some areas are not plain, and their bids are asked.)"""
    from agents import auction as auction_mod

    gm = load_map("random:30x30:0.08:unit:2")
    starts = random_starts(gm, 6, 1)
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)

    def plan():
        agents = make_agents(g, roots, auctioneer="round-robin",
                             max_iter=int(0.375 * gm.free.sum()), improve=True)
        reps = run_in_memory(agents)
        return ({r: (rep.edges, rep.path) for r, rep in reps.items()},
                sum(a.stats["announces"] for a in agents))

    told, told_asked = plan()
    monkeypatch.setattr(auction_mod, "view_bid", lambda *a: None)
    asked, all_asked = plan()
    assert told == asked
    assert 0 < told_asked < all_asked, (told_asked, all_asked)


def test_a_bidder_answers_before_its_view_catches_up_and_then_catches_up():
    # Private views, each message through its own delivery: when an
    # announcement carries awards that do not touch the bidder's tree, the
    # bid goes out first and the view lags until idle() (or the next read).
    gm = load_map("random:24x24:0.2:unit:1")
    starts = random_starts(gm, 5, 1)
    ref, _ = run(gm, starts, "round-robin", shared=False)
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, starts), auctioneer="round-robin",
                         max_iter=int(0.375 * gm.free.sum()), shared_view=False)
    lagged = []
    for a in agents:
        real = a.handle

        def handle(msg, epoch=0, now=0.0, _a=a, _real=real):
            out = _real(msg, epoch, now)
            if _a.lagging:
                lagged.append((_a.me, len(_a._view.log), _a.applied))
                _a.idle()
                assert not _a.lagging and len(_a._view.log) == _a.applied
            return out
        a.handle = handle
    reps = run_in_memory(agents, InMemoryBus(), max_deliveries=10_000_000)
    got = {r: (rep.edges, rep.path, rep.cost) for r, rep in sorted(reps.items())}
    assert got == ref
    assert lagged, "no bidder ever answered ahead of its view"
    assert all(log < applied for _, log, applied in lagged)


class CountingBus(InMemoryBus):
    """Counts the messages by type (those an agent sends itself apart), and
    checks each Quote as it goes out."""

    def __init__(self, agents):
        super().__init__()
        self.agents = agents
        self.kinds = Counter()
        self.to_self = Counter()

    def send(self, src, dest, msg, epoch=0):
        (self.to_self if dest == src else self.kinds)[type(msg).__name__] += 1
        if isinstance(msg, Quote):
            # asked only where the view cannot tell the robot's exact cost
            a = self.agents[src]
            assert not all(a.t.plain[v] for v in (*a.view.members[dest], *msg.gains))
        super().send(src, dest, msg, epoch)


def improved(spec, n, seed, policy="round-robin", improve=True):
    gm = load_map(spec)
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, random_starts(gm, n, seed)), auctioneer=policy,
                         max_iter=10 ** 9, improve=improve, shared_view=False)
    bus = CountingBus(agents)
    reps = run_in_memory(agents, bus, max_deliveries=10_000_000)
    return {r: (rep.edges, rep.path) for r, rep in sorted(reps.items())}, bus, agents


def _end_by_turns(self, k, out):
    """Agent._end as it would be if the regrowth went by turns from the
    start (as it does after a robot dies): each robot grows its own tree."""
    if self.cfg.improve and max(self.view.cost[r] for r in self.members) > self._top_floor():
        k = self._log_entry(Reset(k + 1), out)
        self._grow_turn(k, out)
    else:
        self._done(k, out)


@pytest.mark.parametrize("policy", ["round-robin", "min-cost"])
@pytest.mark.parametrize("spec,n,seed", [("random:40x40:0.2:mega:3", 12, 4),
                                         ("random:30x30:0.15:unit:2", 6, 7), ("office", 8, 3)])
def test_the_holder_regrows_every_tree_as_their_robots_would(monkeypatch, spec, n, seed, policy):
    """The regrowth that the robot ending the auction runs for everyone gives
    the awards, trees and paths that the robots growing their own, by turns,
    give."""
    plan, bus, agents = improved(spec, n, seed, policy)
    assert bus.kinds["Grow"] == 0 and sum(a.stats["grown"] for a in agents) > 0
    assert sum(a.stats["grown"] > 0 for a in agents) == 1
    monkeypatch.setattr(Agent, "_end", _end_by_turns)
    by_turns, bus2, agents2 = improved(spec, n, seed, policy)
    assert bus2.kinds["Grow"] > 0 and sum(a.stats["grown"] > 0 for a in agents2) > 1
    assert agents2[0].view.log == agents[0].view.log   # every award, in the same order
    assert by_turns == plan


def test_on_plain_vertices_the_chains_need_no_messages():
    """Free vertices only: the chains are searched and quoted from the view
    by the robot holding the phase's turn, so after the auction only the
    batches, the final measurement and the reports go out."""
    plan, bus, agents = improved("random:40x40:0.2:mega:3", 12, 4)
    assert sum(a.stats["transfers"] for a in agents) > 0
    assert bus.kinds["Quote"] == bus.kinds["QuoteReply"] == 0
    _, bus2, agents2 = improved("random:30x30:0.15:unit:2", 6, 7)
    assert sum(a.stats["transfers"] for a in agents2) > 0 and bus2.kinds["Quote"] > 0


def test_the_improvement_phase_goes_in_steps(monkeypatch):
    """The robot that holds the phase grows at most one batch of vertices, or
    carries out one chain, per message it handles (it sends itself the next
    step), so a pause or a quote reply never waits for the whole phase."""
    most = Counter()
    handle = Agent.handle

    def counting(self, msg, epoch=0, now=0.0):
        before = self.stats["grown"]
        out = handle(self, msg, epoch, now)
        most["grown"] = max(most["grown"], self.stats["grown"] - before)
        most["next steps"] = max(most["next steps"], sum(d == self.me for d, _ in out))
        return out

    monkeypatch.setattr(Agent, "handle", counting)
    plan, bus, agents = improved("random:64x64:0:mega:6", 20, 5)
    batch = agents[0].cfg.batch
    grown = sum(a.stats["grown"] for a in agents)
    assert grown > 4 * batch and sum(a.stats["transfers"] for a in agents) > 0
    assert most["grown"] == batch and most["next steps"] == 1
    assert bus.to_self["Grow"] >= grown // batch and bus.to_self["Improve"] > 0


def _plan(spec, n, seed, improve):
    """(robot -> (tree edges, path), the award log, the positions of its Restore entries)."""
    plan, _, agents = improved(spec, n, seed, "min-cost", improve)
    log = agents[0].view.log
    restores = [i for i, a in enumerate(log) if type(a) is Restore]
    return plan, log, restores


def test_when_the_regrown_plan_loses_the_chains_start_from_the_papers_plan():
    """office, 8 robots: the regrown areas end no better than the paper's
    plan, so it is restored and the chains run from its partition, which
    lowers the makespan; living-room, 4 robots: that does not beat the
    paper's plan either, which is restored again and kept, tree for tree
    (its tours shortened, as every improved plan's)."""
    def longest(plan):
        return max(len(path) for _, path in plan.values())

    paper, _, _ = _plan("office", 8, 0, False)
    plan, log, restores = _plan("office", 8, 0, True)
    assert len(restores) == 1 and any(type(a) is Award and a.loser >= 0
                                      for a in log[restores[0]:])
    assert longest(plan) < longest(paper)
    paper, _, _ = _plan("living-room", 4, 0, False)
    plan, log, restores = _plan("living-room", 4, 0, True)
    assert len(restores) == 2
    for r, (edges, path) in plan.items():
        assert edges == paper[r][0] and set(path) == set(paper[r][1])
        assert len(path) <= len(paper[r][1])
    assert sum(len(p) for _, p in plan.values()) < sum(len(p) for _, p in paper.values())


@pytest.mark.parametrize("spec,n,seed", [("living-room", 2, 0), ("random:30x30:0.15:unit:2", 6, 7)])
def test_improved_plans_shorten_the_stc_tours_and_the_papers_do_not(spec, n, seed):
    """With the improvement phase each robot walks its tree's cells by a
    shortened tour (stc.walk); in the paper's mode it walks the STC tour."""
    from stc.trajectory import coverage_path

    for improve in (False, True):
        plan, _, agents = improved(spec, n, seed, improve=improve)
        saved = 0
        for a in agents:
            root = a.cfg.roots[a.me]
            stc = coverage_path(a.g, a.tree.mask, root.vertex, root.entry, list(root.lead_in))
            path = list(plan[a.me][1])
            assert set(path) == set(stc) and path[:len(root.lead_in) + 1] == stc[:len(root.lead_in) + 1]
            assert len(path) <= len(stc)
            saved += len(stc) - len(path)
        assert (saved > 0) == improve


@pytest.mark.parametrize("concurrent", [True, False])
def test_views_nobody_reads_are_not_brought_up_to_date(concurrent):
    # Issue 17: an award that came in a message and does not touch my tree
    # waits until my view is read.  In the improvement phase one robot
    # holds the turn and reads its view; the others follow their own trees
    # only, so their views stay behind their logs, and the plans are the
    # shared view's all the same.  Reading a view catches it up.
    gm = load_map("random:32x32:0.2:mega:1")
    starts = random_starts(gm, 6, 1)
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)

    def agents_(shared):
        return make_agents(g, roots, auctioneer="round-robin", max_iter=int(0.375 * gm.free.sum()),
                           improve=True, concurrent=concurrent, shared_view=shared)

    ref_agents = agents_(True)
    ref = {r: (rep.edges, rep.path, rep.cost) for r, rep in run_in_memory(ref_agents).items()}
    agents = agents_(False)
    got = {r: (rep.edges, rep.path, rep.cost) for r, rep in run_in_memory(agents).items()}
    assert got == ref
    assert any(type(e) is Reset for e in ref_agents[0].view.log), "no improvement phase ran"
    behind = [a for a in agents if len(a._view.log) < a.applied]
    assert behind, "every view was brought up to date although nobody read it"
    assert len(behind) < len(agents), "the phase's holder too left its view behind"
    shared = ref_agents[0].view
    for a in agents:
        v = a.view   # (reading it catches it up)
        assert len(v.log) == a.applied == len(shared.log)
        assert v.owner == shared.owner and v.cost == shared.cost


def test_hints_of_the_log_change_no_plan():
    # Issue 17: in the one-at-a-time auction an agent with a view of its own
    # sends the log ahead to the robot likely to hold the turn after the
    # next; that robot catches up early.  The plans are the same as without
    # hints (and as with the shared view), also when the messages come in
    # any order.
    gm = load_map("random:32x32:0.2:mega:2")
    starts = random_starts(gm, 7, 2)
    g = build_graph(gm.free)
    roots = assign_roots(g, starts)

    def plan(hints, shared=False, shuffle=None):
        agents = make_agents(g, roots, auctioneer="round-robin", max_iter=int(0.375 * gm.free.sum()),
                             improve=True, concurrent=False, shared_view=shared, hints=hints)
        bus = CountingBus(agents) if shuffle is None else InMemoryBus(shuffle=shuffle)
        reps = run_in_memory(agents, bus)
        return {r: (rep.edges, rep.path, rep.cost) for r, rep in reps.items()}, bus

    ref, _ = plan(False, shared=True)
    got, bus = plan(True)
    assert got == ref
    hinted = bus.kinds["Batch"]
    unhinted = plan(False)[1].kinds["Batch"]
    assert hinted > unhinted, (hinted, unhinted)
    assert plan(True, shuffle=random.Random(3))[0] == ref
