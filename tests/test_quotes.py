"""The improvement phase quotes chains that share no robot at once
(``agents.quotes``, issue 17), and its plans stay those of quoting as it goes."""
import pytest

import agents.improvement as improvement
from agents.agent import Agent
from agents.improver import roles
from agents.quotes import QuoteBook
from coordinator.inprocess import make_agents, run_in_memory
from protocol.bus import InMemoryBus
from protocol.messages import Batch, Quote, QuoteReply
from stc.graph import build_graph
from stc.maps import load_map, random_starts
from stc.roots import assign_roots

# maps with partially blocked mega cells: the view cannot tell every cost, so
# the chains need quotes
CASES = [("random:64x64:0.31:unit:1", 20, 0), ("random:30x30:0.15:unit:2", 6, 7),
         ("office", 8, 3)]


def _plan(spec, n, seed, *, concurrent=True, shuffle=None):
    gm = load_map(spec)
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, random_starts(gm, n, seed)),
                         auctioneer="round-robin", max_iter=10 ** 9, improve=True,
                         shared_view=False, concurrent=concurrent)
    bus = InMemoryBus(shuffle=shuffle)
    reps = run_in_memory(agents, bus, max_deliveries=20_000_000)
    paths = {r: (rep.edges, rep.path) for r, rep in sorted(reps.items())}
    log = max((a.view.log for a in agents), key=len)
    return paths, log, bus, agents


def _asking_as_it_goes(monkeypatch) -> None:
    """The phase as it was: no chain asked ahead, and each try of a chain
    asks its quotes again (the book forgets all before every step)."""
    monkeypatch.setattr(improvement, "AHEAD", 0)
    step = Agent._try_next_chain

    def forgetting(self, out):
        self.quote_book.clear()
        step(self, out)

    monkeypatch.setattr(Agent, "_try_next_chain", forgetting)


@pytest.mark.parametrize("concurrent", [True, False])
@pytest.mark.parametrize("spec,n,seed", CASES)
def test_the_book_changes_no_award(monkeypatch, spec, n, seed, concurrent):
    """Every award, in order, and every path are those of the phase that
    asks for each chain's quotes when it tries the chain."""
    paths, log, bus, agents = _plan(spec, n, seed, concurrent=concurrent)
    assert sum(a.quote_book.reused for a in agents) > 0
    _asking_as_it_goes(monkeypatch)
    paths0, log0, bus0, agents0 = _plan(spec, n, seed, concurrent=concurrent)
    assert sum(a.quote_book.reused + a.quote_book.joined for a in agents0) == 0
    assert log == log0
    assert paths == paths0
    assert bus.critical_path <= bus0.critical_path


def test_asking_ahead_shortens_the_critical_path(monkeypatch):
    """On a map whose chains need quotes, the phase waits on fewer round trips."""
    _, _, bus, agents = _plan(*CASES[0])
    _asking_as_it_goes(monkeypatch)
    _, _, bus0, agents0 = _plan(*CASES[0])
    assert sum(a.stats["transfers"] for a in agents) > 100
    # (measured: 593 hops against 737, of which 485 are the auction's)
    assert bus.critical_path < bus0.critical_path - 50


def test_the_chains_asked_ahead_share_no_robot(monkeypatch):
    """The chains quoted at once touch none of the waiting chain's robots nor
    each other's, and each quote asked ahead goes to a robot off the chain
    the holder waits on."""
    seen = []
    ask_ahead = Agent._ask_ahead

    def checked(self, imp, tail, out):
        n0 = len(out)
        ahead = ask_ahead(self, imp, tail, out)
        busy = set(roles(imp.chain))
        for chain in ahead:
            robots = set(roles(chain))
            assert not robots & busy
            busy |= robots
        waiting = set(roles(imp.chain))
        for dest, msg in out[n0:]:
            assert isinstance(msg, Quote) and dest not in waiting
        seen.append(len(ahead))
        return ahead

    monkeypatch.setattr(Agent, "_ask_ahead", checked)
    _plan(*CASES[0])
    assert sum(seen) > 0 and max(seen) >= 2


class QuotesLast(InMemoryBus):
    """Delivers a Quote only when nothing else is on its way: a quote asked
    ahead then reaches its robot after the batch that carries the awards of
    the chain the holder waited on."""

    def _next(self):
        q = self.queue
        for i, item in enumerate(q):
            if type(item[2]) is not Quote:
                del q[i]
                return item
        return q.popleft()


def test_a_quote_asked_ahead_is_answered_after_the_log_moved_on(monkeypatch):
    """A Quote may reach its robot after entries beyond its log position:
    the robot still answers (its tree is unchanged, or the holder will not
    use the answer), so the run ends, with the plan of an orderly run.
    (Dropping it as stale, as the other steps are, stalls this run.)"""
    late = []
    quote_at_k = Agent._quote_at_k

    def counting(self, msg, out):
        if msg.k < self.applied:
            late.append(msg.k)
        quote_at_k(self, msg, out)

    paths, log, _, _ = _plan(*CASES[0])
    monkeypatch.setattr(Agent, "_quote_at_k", counting)
    monkeypatch.setattr(f"{__name__}.InMemoryBus", lambda shuffle=None: QuotesLast())
    got, got_log, _, _ = _plan(*CASES[0])
    assert got == paths and got_log == log
    assert late


def test_the_book_keeps_a_quote_while_its_robot_is_unchanged():
    book = QuoteBook()
    key = (3, (10, 11), ())
    a = book.ask(key, version=5)
    assert book.lookup(key, 5) == [5, a, None]
    assert book.lookup(key, 6) is None            # its area changed since: ask again
    assert book.answer(QuoteReply(0, 4, a, True, 1, 1)) is None   # not that robot's
    reply = QuoteReply(0, 3, a, True, 7, 7)
    assert book.answer(reply) == key and book.lookup(key, 5)[2] == reply
    assert book.answer(reply) is None             # a copy
    b = book.ask(key, version=6)
    assert b != a and book.answer(QuoteReply(0, 3, a, True, 7, 7)) is None
    book.clear()
    assert book.lookup(key, 6) is None and book.answer(QuoteReply(0, 3, b, True, 1, 1)) is None


def test_a_chain_asked_ahead_is_not_searched_again_while_its_robots_stand():
    book = QuoteBook()
    chain = [((5,), 1, 2), ((9,), 2, 4)]
    book.asked_ahead(1, chain, {1: 3, 2: 0, 4: 7})
    version = [0, 3, 0, 0, 7]
    free = [True] * 5
    assert book.ahead_from(1, version, free) == chain
    assert book.ahead_from(2, version, free) is None        # asked from another robot
    assert book.ahead_from(1, [0, 3, 1, 0, 7], free) is None   # robot 2 changed since
    assert book.ahead_from(1, version, [True, True, True, True, False]) is None  # 4 is busy
    book.clear()
    assert book.ahead_from(1, version, free) is None


@pytest.mark.parametrize("concurrent", [True, False])
def test_quotes_under_message_loss_give_the_fault_free_plan(concurrent):
    """5 % of messages lost, in the deterministic simulation: stalls are
    recovered by a pause and a resume, which must forget the quotes on their
    way (their replies, of the old epoch, are dropped; waiting for them would
    stall again, for good), and the plan is the fault-free one."""
    from sim import Faults
    from test_sim import simulate

    spec, n, seed = "office", 8, 3
    ref = simulate(spec, n, seed, Faults(), improve=True, concurrent=concurrent, check=False)[3]
    got, agents = simulate(spec, n, seed, Faults(loss=0.05), improve=True,
                           concurrent=concurrent, check=False)[3:6:2]
    assert got.finished, got.failure
    assert got.recoveries and sum(a.quote_book.sent for a in agents) > 0
    assert ({r: (rep.edges, rep.path) for r, rep in got.reports.items()}
            == {r: (rep.edges, rep.path) for r, rep in ref.reports.items()})


def test_a_held_quote_is_answered_when_the_log_jumps_past_it():
    """A Quote that came before the entries up to its position waits
    (``held``); when the entries that fill the gap carry the log past its
    position in one go, it is answered all the same (the other held steps
    are stale then and dropped)."""
    gm = load_map("random:30x30:0.15:unit:2")
    g = build_graph(gm.free)
    for stop in range(100, 2000, 5):   # stopped mid-run, with logs apart
        agents = make_agents(g, assign_roots(g, random_starts(gm, 6, 7)),
                             auctioneer="round-robin", max_iter=10 ** 9, improve=True,
                             shared_view=False)
        try:
            run_in_memory(agents, InMemoryBus(), max_deliveries=stop)
        except RuntimeError:
            pass
        lead = max(agents, key=lambda a: a.applied)
        r = min((a for a in agents if not a.done), key=lambda a: a.applied, default=None)
        if r is not None and not r.held and not r.early and lead.applied >= r.applied + 5:
            break
    else:
        pytest.fail("no moment with logs 5 entries apart")
    a0, log = r.applied, lead.view.log
    k = a0 + 3   # (entry k is log[k - 1])
    out = r.handle(Quote(k, lead.me, 99, (), (), tuple(log[a0 + 1:k])), r.epoch)
    assert out == [] and r.held and r.applied == a0     # entry a0 + 1 is missing
    out = r.handle(Batch(tuple(log[a0:a0 + 5])), r.epoch)
    assert r.applied == a0 + 5 > k
    replies = [m for dest, m in out if isinstance(m, QuoteReply)]
    assert [(q.robot, q.attempt, q.ok, q.cost_final) for q in replies] == \
        [(r.me, 99, True, r.tree.cost)]
