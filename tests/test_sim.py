"""Deterministic simulation of the swarm under faults (issue 4, item 7).

All agents and the coordinator's core in one process, a seeded scheduler and
a fake clock (the sim package); kills, pauses past the lease, loss,
duplication, delays and reordering.  The invariants are checked after every
step; a failing example is a seed and a fault list, and replays exactly.
"""
from __future__ import annotations

import random

import pytest
from hypothesis import HealthCheck, example, given, settings, strategies as st

from coordinator.inprocess import make_agents, run_in_memory
from coordinator.plan import RunConfig, build_plan
from protocol.codec import Limits
from protocol.messages import Award, Begin, Release
from sim import Faults, Simulation
from stc.checker import check_plan
from stc.graph import build_graph
from stc.maps import load_map, random_starts
from stc.roots import assign_roots


def make(spec: str, n: int, seed: int, improve: bool = False, policy: str = "round-robin",
         concurrent: bool = False):
    gm = load_map(spec)
    starts = random_starts(gm, n, seed)
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, starts), auctioneer=policy,
                         max_iter=int(0.375 * gm.free.sum()), shared_view=False, improve=improve,
                         concurrent=concurrent)
    return gm, starts, g, agents


class Invariants:
    """Checked after every step of a simulation."""

    def __init__(self, agents):
        self.agents = agents
        self.entries: dict[int, dict[int, object]] = {}   # k -> robot -> entry
        self.seen = {a.me: 0 for a in agents}
        self.steps = 0

    @property
    def log(self) -> dict:
        return {k: next(iter(by.values())) for k, by in self.entries.items()}

    def __call__(self, sim: Simulation) -> None:
        self.steps += 1
        gone = sim.core.dead | sim.killed
        for a in self.agents:
            if a.me in sim.killed:
                continue
            # (read without catching the view up: the agent's view may lag its
            # log, issue 17, and the checks must not change when it catches up)
            log = a._view.log + a.lagging
            # the logs of live robots are prefixes of one log: one winner per entry
            # (a robot stopped mid-auction may hold an entry nobody else ever saw;
            # it is declared dead and its log no longer counts)
            for e in log[self.seen[a.me]:]:
                by = self.entries.setdefault(e.k, {})
                by[a.me] = e
                for r, other in by.items():
                    if r not in gone and a.me not in gone:
                        assert other == e, f"entry {e.k}: {other} at robot {r}, {e} at robot {a.me}"
            self.seen[a.me] = len(log)
            if a.dropped:
                continue
            # its own tree is its share of its own view: connected, acyclic, with its start
            tree = a.tree
            assert tree.root in tree.mask
            if not a.lagging:
                assert set(tree.mask) == a._view.members[a.me], \
                    f"robot {a.me}: tree and view differ"
            assert len(tree.edges()) == len(tree.mask) - 1
        # a released robot owns nothing, now or later
        live = {k: e for k, by in self.entries.items() for r, e in by.items() if r not in gone}
        released = {e.robot for e in live.values() if type(e) is Release}
        for k, e in live.items():
            if type(e) is Award and e.winner in released:
                rel = min(kk for kk, ee in live.items()
                          if type(ee) is Release and ee.robot == e.winner)
                assert k < rel, f"entry {k} gives a vertex to robot {e.winner}, released at {rel}"
        for a in self.agents:
            if a.me not in sim.killed and not a.dropped and not a.lagging:
                for r in a._view.gone:
                    assert not a._view.members[r], \
                        f"robot {a.me} still sees dead robot {r} own vertices"

    def full_tree_check(self) -> None:
        for a in self.agents:
            if a.dropped:
                continue
            adj = {v: [] for v in a.tree.mask}
            for u, w in a.tree.edges():
                adj[u].append(w)
                adj[w].append(u)
            seen, stack = {a.tree.root}, [a.tree.root]
            while stack:
                for y in adj[stack.pop()]:
                    if y not in seen:
                        seen.add(y)
                        stack.append(y)
            assert seen == set(a.tree.mask)


def plan_of(gm, starts, g, res):
    alive = [r in res.reports for r in range(len(starts))]
    return build_plan(gm, g, starts, res.reports, alive, RunConfig(), 0, auctions=0, messages=0,
                      runtime_s=0.0).plan


def simulate(spec, n, seed, faults, *, improve=False, policy="round-robin", check=True,
             concurrent=False):
    gm, starts, g, agents = make(spec, n, seed, improve, policy, concurrent)
    inv = Invariants(agents) if check else None
    sim = Simulation(agents, faults, seed, wire=Limits(n, g.size), check=inv)
    res = sim.run()
    return gm, starts, g, res, inv, agents


def assert_complete(gm, starts, g, res):
    assert res.finished, res.failure
    plan = plan_of(gm, starts, g, res)
    chk = check_plan(plan)
    assert chk.ok, chk.problems
    assert chk.metrics["coverage_rate"] == 1.0
    for r in range(len(starts)):
        assert (r in res.reports) == (r not in res.dead)
    return plan


# -- fault scenarios ----------------------------------------------------------------

MAPS = [("living-room", 4), ("random:14x14:0.15:unit:3", 5), ("random:16x16:0.1:mega:2", 6)]


@st.composite
def scenarios(draw):
    spec, n = draw(st.sampled_from(MAPS))
    seed = draw(st.integers(0, 2 ** 31))
    kind = draw(st.sampled_from(["kill", "kill-half", "pause", "loss", "mixed"]))
    rng = random.Random(seed)
    f = Faults(jitter=draw(st.sampled_from([0.0, 0.002])), dup=draw(st.sampled_from([0.0, 0.1])))
    if kind == "kill":
        f.kills = [(rng.uniform(0, 0.15), rng.randrange(n))]
    elif kind == "kill-half":
        f.kills = [(rng.uniform(0, 0.15), r) for r in rng.sample(range(n), n // 2)]
    elif kind == "pause":
        t0 = rng.uniform(0, 0.1)
        f.pauses = [(t0, t0 + rng.uniform(1.5, 3.0), rng.randrange(n))]
        f.lease = 1.0
    elif kind == "loss":
        f.loss = 0.1
    else:
        f.loss = 0.05
        f.kills = [(rng.uniform(0, 0.15), rng.randrange(n))]
    improve = draw(st.booleans())
    policy = draw(st.sampled_from(["round-robin", "min-cost"]))
    concurrent = draw(st.booleans())
    return spec, n, seed, f, improve, policy, concurrent


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
# found by this test: robot 4's Begin was lost, and it acted on a view that
# still held the start of robot 2, which never joined (agents/view.py overflowed)
@example(("random:16x16:0.1:mega:2", 6, 287,
          Faults(loss=0.05, dup=0.1, latency=0.0005, jitter=0.002,
                 kills=[(0.08339898551813114, 2)], pauses=[], lease=1.0), True, "round-robin",
          False))
# found by agents.phase: two held copies of a Done both acted on ('finish' while done)
@example(("random:14x14:0.15:unit:3", 5, 512,
          Faults(loss=0.0, dup=0.1, latency=0.0005, jitter=0.002,
                 kills=[(0.02128449231066092, 0), (0.13343956032246634, 3)], pauses=[],
                 lease=1.0), False, "min-cost", False))
def test_simulated_faults_keep_every_invariant(scenario):
    check_scenario(scenario)


@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenarios())
def test_simulated_faults_keep_every_invariant_at_length(scenario):
    """The same on 300 scenarios (CI runs it: ``pytest -m slow``)."""
    check_scenario(scenario)


def check_scenario(scenario) -> None:
    spec, n, seed, faults, improve, policy, concurrent = scenario
    gm, starts, g, res, inv, agents = simulate(spec, n, seed, faults, improve=improve, policy=policy,
                                               concurrent=concurrent)
    assert res.time < 300, "the run did not end in bounded time"
    assert_complete(gm, starts, g, res)
    inv.full_tree_check()
    killed = {r for _, r in faults.kills}
    assert res.dead >= killed - {r for r in killed if r in res.reports}
    assert not (res.dead & set(res.reports))


def test_a_duplicate_held_with_its_original_is_acted_on_once():
    """Found by the scenario search: with duplication a Grow turn and its copy
    can both wait for the same earlier awards; once those arrive only the
    first may act (the copy would grow from a stale log position)."""
    f = Faults(loss=0.0, dup=0.1, latency=0.0005, jitter=0.002,
               kills=[(0.027673770023446342, 2), (0.10432117944561539, 1)], lease=1.0)
    gm, starts, g, res, inv, agents = simulate("random:14x14:0.15:unit:3", 5, 217, f,
                                               improve=True, policy="min-cost")
    assert_complete(gm, starts, g, res)
    inv.full_tree_check()
    assert sum(a.stats["duplicates"] for a in agents) > 0


@pytest.mark.parametrize("seed", range(6))
def test_same_seed_same_result(seed):
    f = Faults(loss=0.05, dup=0.05, jitter=0.002, kills=[(0.05, 1)])
    a = simulate("living-room", 4, seed, f, check=False)[3]
    f = Faults(loss=0.05, dup=0.05, jitter=0.002, kills=[(0.05, 1)])
    b = simulate("living-room", 4, seed, f, check=False)[3]
    assert a.reports == b.reports and a.dead == b.dead and a.time == b.time
    assert a.recoveries == b.recoveries


@pytest.mark.parametrize("improve", [False, True])
@pytest.mark.parametrize("policy", ["round-robin", "min-cost"])
@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("concurrent", [False, True])
def test_duplication_and_reordering_change_nothing(seed, policy, improve, concurrent):
    spec, n = MAPS[seed % len(MAPS)]
    gm, starts, g, agents = make(spec, n, seed, improve, policy, concurrent)
    ref = run_in_memory(agents)
    f = Faults(dup=0.3, jitter=0.003)
    res = simulate(spec, n, seed, f, improve=improve, policy=policy, concurrent=concurrent)[3]
    assert res.finished and not res.recoveries and not res.dead
    assert {r: (m.edges, m.path) for r, m in res.reports.items()} == \
        {r: (m.edges, m.path) for r, m in ref.items()}


def test_ten_percent_loss_still_gives_a_complete_plan():
    for seed in range(4):
        spec, n = MAPS[seed % len(MAPS)]
        gm, starts, g, res, inv, _ = simulate(spec, n, seed, Faults(loss=0.1))
        assert not res.dead, "loss alone must not cost a robot"
        assert_complete(gm, starts, g, res)


def test_a_robot_paused_past_its_lease_is_left_out_and_ignored():
    f = Faults(pauses=[(0.02, 3.0, 2)], lease=1.0)
    gm, starts, g, res, inv, agents = simulate("living-room", 4, 1, f)
    assert 2 in res.dead and 2 not in res.reports
    assert agents[2].dropped  # it woke up, read the news, and stayed out
    plan = assert_complete(gm, starts, g, res)
    assert plan["robots"][2]["alive"] is False and plan["robots"][2]["path"] == []


def test_half_the_robots_killed_at_once():
    f = Faults(kills=[(0.03, r) for r in (0, 2, 4)])
    gm, starts, g, res, inv, _ = simulate("random:16x16:0.1:mega:2", 6, 4, f)
    assert res.dead == {0, 2, 4}
    assert_complete(gm, starts, g, res)


class _BeginLostTo(Simulation):
    """A simulation in which the Begin never reaches one robot."""

    def __init__(self, *args, victim: int, **kw):
        super().__init__(*args, **kw)
        self.victim = victim

    def send(self, src, dest, msg, epoch):
        if isinstance(msg, Begin):
            for r in self.agents:
                if r != self.victim:
                    super().send(src, r, msg, epoch)
            return
        super().send(src, dest, msg, epoch)


@pytest.mark.parametrize("improve", [False, True])
def test_a_robot_whose_begin_is_lost_waits_and_is_started_by_the_resume(improve):
    """Robot 2 never joins (its start is released at Begin) and robot 4 never
    hears the Begin: it must act on nothing until a Resume starts it, or its
    view, still holding robot 2's start, parts from everyone else's."""
    gm, starts, g, agents = make("random:16x16:0.1:mega:2", 6, 287, improve)
    inv = Invariants(agents)
    sim = _BeginLostTo(agents, Faults(kills=[(0.0, 2)]), 287, wire=Limits(6, g.size),
                       check=inv, victim=4)
    res = sim.run()
    assert_complete(gm, starts, g, res)
    inv.full_tree_check()
    assert res.dead == {2}
    assert res.recoveries, "robot 4 can only have been started by a Resume"
    assert agents[4].view.gone >= {2}


def test_rounds_give_the_fault_free_plan_whatever_the_recoveries():
    """(Found by the code review: a round a pause cut short used up its number,
    and round-robin's priority came from it.)"""
    spec, n, seed = "random:16x16:0.1:mega:2", 6, 0
    _, _, _, agents = make(spec, n, seed, improve=False, concurrent=True)
    ref = {r: rep.edges for r, rep in run_in_memory(agents).items()}
    res = simulate(spec, n, seed, Faults(loss=0.05), improve=False, concurrent=True,
                   check=False)[3]
    assert res.recoveries
    assert {r: rep.edges for r, rep in res.reports.items()} == ref


def test_a_recovery_after_the_first_restore_goes_on_with_its_chains():
    # Review of issue 17's changes (the bug was older): after the first
    # Restore the chains from the paper's partition still run, and a second
    # Restore may come.  A recovery there (here at log entry 116, with 5 %
    # loss) took the plan for final, and the costs differed from the
    # fault-free run's.
    spec, n, seed = "random:16x16:0.1:mega:2", 5, 2
    ref = simulate(spec, n, seed, Faults(), improve=True)[3]
    got = simulate(spec, n, seed, Faults(loss=0.05), improve=True)[3]
    assert got.recoveries, "no recovery: the case is gone"
    assert ({r: (rep.edges, rep.cost) for r, rep in got.reports.items()}
            == {r: (rep.edges, rep.cost) for r, rep in ref.reports.items()})
