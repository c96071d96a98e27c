"""The coordinator's side of an executed mission (issue 16), sans-I/O.

After planning, every live robot gets its timed path (``Execute``) and drives
it on the mission clock; the agents report poses and progress, which the
tracker (``execution.mission``) turns into coverage, an ETA and the
timeline.  A robot that fails (its token goes, its process exits, its lease
runs out, or its executor says it is stuck or silent) leaves work behind,
which ``replan`` hands to the survivors (``coordinator.handover``: pieces of
its remaining walk, each a detour of the survivor that can take it with
the least delay) and splices into their executors (``Splice``).  With
``strategy`` "takeover" one survivor takes it all (the baseline), with
"none" it is left (cells lost).  ``next_problem``/``on_replanned`` are the
other way: a problem the agents plan (``coordinator.replan``: the full
re-planning of everything left, from where the robots are).

Every hand-over starts a new *membership* (``Members``: its number, the
epoch, and the robots still in it), sent to every robot of the mission
before the splices, which carry its number: a member acknowledges it
(``MembersAck``; sent again until it does), a robot left out of it halts for
good, and a splice of an older membership than the last splice the agent
took is stale (that later one was planned from it).
The membership is agreed when every member has acknowledged it
(``memberships``: when each began and was agreed).

Inputs: ``start``, ``on_message``, ``on_failure``, ``tick`` (with the
caller's mission clock, in seconds); each returns the messages to send.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from execution.mission import MissionTracker
from execution.timeline import Entry
from protocol.messages import (Execute, Fault, HandoverBid, HandoverCall, Members, MembersAck,
                               Pose, Progress, Splice)
from stc.timing import Reservations

from . import handover, replan

Cell = tuple[int, int]
Out = list[tuple[int, object]]


@dataclass
class Replanning:
    """One re-planning, from the failure seen to the new paths sent."""
    seen_at: float                    # mission time the failure that started it was seen
    robots: list[int]                 # the robots whose work it re-plans
    problem: replan.Problem | None = None
    done_at: float | None = None
    rounds: int = 0                   # its re-auctions' calls (handover: one a try)
    bids: int = 0                     # the bids that came
    silent: set[int] = field(default_factory=set)   # bidders that did not answer
    tables: dict = field(default_factory=dict)       # the bids taken, by what they answered


def _read_bid(bid: HandoverBid, call: HandoverCall) -> np.ndarray | None:
    """A bid's table, or None if it is not one: not the call's shape, or a
    distance that cannot be (past the horizon, below the cells' Manhattan
    distance, a cell of the work not 0 from itself)."""
    n, width = len(call.cells), len(call.path) + len(call.cells)
    if len(bid.table) != 2 * n * width:
        return None
    t = np.frombuffer(bid.table, dtype="<i2").reshape(n, width)
    a = np.array(call.cells, dtype=np.int64).reshape(n, 2)
    b = np.array(call.path + call.cells, dtype=np.int64).reshape(width, 2)
    manhattan = np.abs(a[:, None, :] - b[None, :, :]).sum(axis=2)
    if (t < -1).any() or (t > call.horizon).any() or ((t >= 0) & (t < manhattan)).any() or \
            (t[np.arange(n), len(call.path) + np.arange(n)] != 0).any():
        return None
    return t


def _driven(given: list[list[Cell]], step: int, cell: Cell) -> list[list[Cell]]:
    """The paths of ``given`` (newest first) that have the robot in ``cell``
    at ``step``: those it may have been driving then."""
    return [p for p in reversed(given) if p[min(step, len(p) - 1)] == cell]


@dataclass
class Membership:
    """One membership of the mission (after a hand-over)."""
    epoch: int
    t: float                          # mission time it began (its Members went out)
    alive: tuple[int, ...]
    agreed_at: float | None = None    # when the last member acknowledged it
    acked: set[int] = field(default_factory=set)


MEMBERS_EVERY = 0.25   # s: a membership not yet acknowledged is sent again this often


@dataclass
class MissionCore:
    free: np.ndarray
    starts: list[Cell]
    paths: dict[int, list[Cell]]      # each live robot's timed path (one cell per step)
    speed: float = 1.0                # cells per second, every robot (steps per second)
    # a mixed fleet (issue 16, item 3): each robot's ticks per cell
    # (stc.speeds.mission_paces); then every path is a tick path (each cell
    # held its robot's pace), a step is a tick and ``speed`` is ticks per
    # second: one clock for all, as the plan's timed paths are in ticks
    paces: dict[int, int] | None = None
    delay_ms: int = 500               # mission time 0 is this long after Execute
    margin_s: float = 1.0             # a cut path goes on this long before its new tail
    strategy: str = "handover"        # handover | takeover | none (see replan)
    replanning: list[Replanning] = field(default_factory=list)
    # the survivors' re-auction of a lost robot's work: one call to each
    # bidder -> the bids that came back (the transport's: over Zenoh each
    # survivor's agent answers; None: the coordinator prices the work
    # itself, with the same code, coordinator.handover)
    exchange: Callable[[list[HandoverCall]], list[HandoverBid]] | None = None

    def __post_init__(self):
        n = len(self.starts)
        self.tracker = MissionTracker(self.free, self.starts, [self.speed] * n,
                                      [self.paths.get(r, [self.starts[r]]) for r in range(n)],
                                      robots=sorted(self.paths))
        self.dead: dict[int, int] = {}       # robot -> the step it stopped at
        # cells a dead robot may stand in past its last report -> from step
        self.blocked: dict[Cell, int] = {}
        # every path each robot was given (its plan's, then one per splice):
        # a robot that refuses a splice drove one of those before it
        self._given: dict[int, list[list[Cell]]] = {}
        # tails survivors handed on (coordinator.handover's relays): handed
        # over again should their taker not cover them
        self.relayed: list[list[Cell]] = []
        self.pending: list[tuple[float, int]] = []   # failures not yet planned for
        self.planning: Replanning | None = None
        # the largest margin a splice was given (s): a robot close behind one
        # that dies can bump into it this long after (execution.check's grace)
        self.margin_used_s = max(2, math.ceil(self.margin_s * self.speed)) / self.speed
        self.memberships: list[Membership] = []
        self._members_sent = -math.inf
        # cells a hand-over found no timed way to, left (its last resort)
        self.unreached: list[Cell] = []
        self._auctions = 0   # re-auctions so far (each call's number)
        self._rp: Replanning | None = None   # the re-planning in hand

    def _auction(self, tender: handover.Tender) -> dict:
        """A hand-over's re-auction (coordinator.handover's ``Auction``):
        the call to each of its bidders that has not missed one in this
        re-planning; returns each answer's travel costs.  A bidder that was
        called for the same (the same work, cells blocked, horizon and
        path) in this re-planning is not called again: its bid is kept."""
        self._auctions += 1
        tender.number = self._auctions
        rp = self._rp if self._rp is not None else Replanning(0.0, [])
        cells = tuple(tuple(x) for x in tender.cells)
        blocked = tuple(sorted(tender.obstacles))
        out, calls = {}, []
        for r, (path, lo, hi) in sorted(tender.takers.items()):
            key = (r, cells, blocked, tender.horizon, tuple(path), lo, hi)
            if key in rp.tables:
                out[r] = rp.tables[key]
            elif r not in rp.silent:
                calls.append((key, HandoverCall(r, tender.number, tender.horizon, lo, hi, cells,
                                                tuple(tuple(x) for x in path), blocked)))
        bids = self.exchange([c for _, c in calls]) if calls else []
        for key, c in calls:
            b = next((b for b in bids if b.robot == c.robot and b.auction == c.auction), None)
            table = _read_bid(b, c) if b is not None else None
            if table is None:
                rp.silent.add(c.robot)   # (no bid, or not one to take: called no more)
            else:
                out[c.robot] = rp.tables[key] = table
        rp.rounds += 1 if calls else 0
        rp.bids += sum(1 for _, c in calls if c.robot in out)
        return out

    @property
    def epoch(self) -> int:
        """The mission's membership number (0: everyone, as planned)."""
        return self.memberships[-1].epoch if self.memberships else 0

    def _new_membership(self, now: float) -> Out:
        """The robots still in, under a new number: to every robot."""
        m = Membership(self.epoch + 1, now,
                       tuple(r for r in sorted(self.paths) if r not in self.dead))
        self.memberships.append(m)
        self._members_sent = now
        msg = Members(m.epoch, m.alive)
        return [(r, msg) for r in sorted(self.paths)]

    # -- the mission's life -------------------------------------------------
    def start(self) -> Out:
        return [(r, Execute(r, self.delay_ms, tuple(tuple(x) for x in p)))
                for r, p in sorted(self.paths.items())]

    @property
    def finished(self) -> bool:
        return (self.tracker.finished and not self.pending and self.planning is None)

    def step_at(self, t: float) -> int:
        return max(0, math.floor(t * self.speed))

    # -- inputs -------------------------------------------------------------
    def on_message(self, sender: int, msg: object, now: float) -> Out:
        if isinstance(msg, (Pose, Progress)):
            self.tracker.on_message(sender, msg)
        elif isinstance(msg, MembersAck):
            m = self.memberships[-1] if self.memberships else None
            if m is not None and sender == msg.robot and msg.epoch == m.epoch \
                    and msg.robot in m.alive and msg.robot not in self.dead:
                m.acked.add(msg.robot)
                self._agreed(now)
        elif isinstance(msg, Fault):
            if sender == msg.robot and msg.robot in self.paths and msg.robot not in self.dead:
                if msg.kind == "refused" and msg.robot in self._given:
                    # it could not follow a splice: it drove a path from
                    # before it, and stopped there (it sent its last steps
                    # first).  Not always the path before the last splice: a
                    # second hand-over may have spliced it again before its
                    # refusal of the first came in.  The newest earlier path
                    # that has it where it stopped is the one it drove.
                    given = self._given[msg.robot]
                    st = self.tracker.robots[msg.robot]
                    self.paths[msg.robot] = (_driven(given[:-1], st.step, st.cell)
                                             or [given[-2]])[0]
                return self.on_failure(msg.robot, msg.kind, now, said=True)
        return []

    def on_failure(self, robot: int, kind: str, now: float, said: bool = False) -> Out:
        """Robot ``robot`` is lost (``kind``: why).  ``said``: it said so
        itself (a Fault, after its last steps: it stopped where it reported).
        Else it may have driven on unheard since its last report, as far as
        its schedule had it go by now (a robot never runs ahead of its
        timed path): the cells of its path up to there are blocked too."""
        if robot not in self.paths or robot in self.dead:
            return []
        st = self.tracker.robots[robot]
        step = st.step
        path = self.paths[robot]
        given = self._given.get(robot)
        if given and path[min(step, len(path) - 1)] != st.cell:
            # a splice sent to it had not reached it yet: it drove the newest
            # path before that one that has it where it was last heard (else
            # its cell, the obstacle, would be taken from a path it never
            # drove, and survivors sent through where it stands)
            path = self.paths[robot] = (_driven(given, step, st.cell) or [path])[0]
        may_be_in: list[Cell] = []
        if not said:
            here = path[min(step, len(path) - 1)]
            # (and where a live robot is now, it is not)
            taken = {st.cell for r, st in self.tracker.robots.items() if st.alive and r != robot}
            # every path it may be driving: a splice sent to it may not have
            # reached it before it died, though it is where both have it now
            # (the splice leaves its old path later; found by fuzzing: it
            # drove on along the old one, out of the cells blocked)
            drives = _driven(given or [], step, here)
            for p in drives or [path]:
                # (one step further: it may be on its way into the next cell)
                for x in p[step + 1:min(self.step_at(now) + 1, len(p) - 1) + 1]:
                    if x != here and x not in taken and x not in may_be_in:
                        may_be_in.append(x)
        if not self.tracker.on_failure(now, robot, kind, tuple(may_be_in)):
            return []
        # its cell, and any it may have reached, are obstacles from then on
        self.dead[robot] = step
        for x in may_be_in:
            self.blocked.setdefault(x, step)
        self.pending.append((now, robot))
        return []

    def tick(self, now: float) -> Out:
        out = self.tracker.acks(now)
        m = self.memberships[-1] if self.memberships else None
        if m is not None and m.agreed_at is None and now - self._members_sent >= MEMBERS_EVERY:
            # (a Members or its ack may be lost: again to those that have not)
            self._members_sent = now
            msg = Members(m.epoch, m.alive)
            out += [(r, msg) for r in m.alive if r not in m.acked and r not in self.dead]
        return out

    def _agreed(self, now: float) -> None:
        """The newest membership is agreed once every member still alive
        has acknowledged it (one lost since leaves it to the next)."""
        m = self.memberships[-1]
        if m.agreed_at is None and all(r in m.acked for r in m.alive if r not in self.dead):
            m.agreed_at = now

    def take_rows(self) -> list[Entry]:
        return self.tracker.take_rows()

    # -- re-planning ----------------------------------------------------------
    def next_problem(self, now: float) -> Replanning | None:
        """The next problem to plan (the failures so far), or None."""
        if self.paces and max(self.paces.values()) > 1:
            raise ValueError("the full re-planning times every robot alike: not for a mixed fleet")
        if self.planning is not None or not self.pending:
            return None
        seen = min(t for t, _ in self.pending)
        robots = sorted({r for _, r in self.pending})
        self.pending = []
        covered = {tuple(int(v) for v in x) for x in np.argwhere(self.tracker.covered)}
        margin = max(2, math.ceil(self.margin_s * self.speed))
        pb = replan.problem(self.free, self.paths, self.step_at(now), self.dead, covered,
                            margin=margin, blocked=self.blocked)
        rp = Replanning(seen, robots, pb)
        if pb is None:
            rp.done_at = now
            self.replanning.append(rp)
            return None
        self.planning = rp
        return rp

    def replan(self, now: float, clock=None) -> Out:
        """Hand the work of the robots lost so far to the survivors (the
        strategy's way), at once; returns the splices.  ``clock`` (mission
        time now): the robots move on while this computes, so a splice that
        would come too late (its step passed, by the schedule) is computed
        again from then, with twice the margin."""
        if not self.pending:
            return []
        seen = min(t for t, _ in self.pending)
        robots = sorted({r for _, r in self.pending})
        self.pending = []
        rp = self._rp = Replanning(seen, robots)
        self.replanning.append(rp)
        rp.done_at = t0 = now
        if self.strategy == "none":
            return self._new_membership(t0)
        covered = {tuple(int(v) for v in x) for x in np.argwhere(self.tracker.covered)}
        margin = max(2, math.ceil(self.margin_s * self.speed))
        for _attempt in range(4):
            now_step = self.step_at(now)
            # a survivor whose path ends within the margin waits in its last
            # cell until then: a splice can only start a margin ahead
            paths = {r: (p if r in self.dead else
                         p + [p[-1]] * max(0, now_step + margin - (len(p) - 1)))
                     for r, p in self.paths.items()}
            backs = self._back_out(paths, now_step + margin)
            tries = ([(0, False, True)] if self.strategy == "takeover" else
                     [(handover.RELAYS, True, False), (0, True, False),
                      (handover.RELAYS, False, False), (0, False, False), (0, False, True)])
            first_ho, new = None, None
            for relays, reverse, whole in tries:
                ho = handover.hand_over(self.free, paths, now_step, self.dead, covered,
                                        margin=margin, whole=whole,
                                        blocked=self.blocked, relayed=self.relayed,
                                        relays=relays, pace=self.paces, reverse=reverse,
                                        auction=self._auction if self.exchange else None)
                if ho is None:
                    if first_ho is None:
                        return self._new_membership(t0)   # (nothing to hand over)
                    break   # (the takeover, tried last, may have nothing)
                first_ho = first_ho or ho
                try:
                    new = handover.timed_paths(ho, self.free, paths, self.dead, self.paces)
                    break
                except RuntimeError:
                    # (the timed search found no way: a relay's giver, or a
                    # taker at the end of a reversed stretch, parked in a door
                    # another must pass, or a slow robot met a faster one in
                    # a dead end: the hand-over without relays, then with each
                    # stretch walked as the dead robot would have, at last
                    # the takeover's, other movers)
                    continue
            skipped: list[Cell] = []
            if new is None:
                # the last resort, when none could be timed: the first
                # hand-over, less the cells no timed way reaches (a robot
                # parked for good in the way into a dead end shuts it to one
                # that comes later: found by fuzzing), kept in ``unreached``
                ho = first_ho
                new = handover.timed_paths(ho, self.free, paths, self.dead, self.paces,
                                           skipped=skipped)
            steps = {r: min(at, len(self.paths[r]) - 1) for r, at in ho.starts.items()}
            for r, k0 in backs.items():   # (its old path and the new agree up to k0)
                if r in steps:
                    steps[r] = min(steps[r], k0)
            if clock is None:
                break
            now = clock()
            # (a padded path's splice is at its last step, its detour later)
            if all(ho.starts[r] > self.step_at(now) for r in steps):
                break
            margin *= 2
        self.margin_used_s = max(self.margin_used_s, margin / self.speed)
        self.relayed += ho.relayed
        self.unreached += skipped   # (of the attempt kept, not of those computed again)
        # the new membership once the hand-over is made (a hand-over that
        # fails makes none), its Members first: the splices carry its number
        out = self._new_membership(t0)
        return out + self._splice(new, steps)

    def _back_out(self, paths: dict[int, list[Cell]], k0_of: int) -> dict[int, int]:
        """A survivor that can be told only once it has entered the first
        of the cells a lost robot may stand in (its step ``k0``, the margin
        ahead, is the first of a run of them) steps back out of it at once,
        into the cell it came from, where nobody is then: its path in
        ``paths`` is changed so (the hand-over re-routes it from there).
        Before, it drove on through every cell of the run (fuzzed: into the
        lost robot, which stood two cells on).  Returns each one's k0."""
        obstacles = handover.dead_obstacles(paths, self.dead, self.blocked)
        out: dict[int, int] = {}
        for r, p in paths.items():
            k0 = k0_of
            if r in self.dead or k0 + 1 >= len(p) or k0 < 1 or p[k0] not in obstacles \
                    or p[k0 - 1] in obstacles or p[k0 - 1] == p[k0]:
                continue
            q = (self.paces or {}).get(r, 1)
            res, back = Reservations(), p[k0 - 1]
            for o, po in paths.items():
                if o != r:
                    res.add(o, po[:self.dead[o] + 1] if o in self.dead else po)
            # (it holds its cell its pace, then back; nobody in the way then)
            run = k0 + 1
            while run < len(p) and p[run] == p[k0] and run - k0 < q:
                run += 1
            if any(res.busy(t, back) for t in range(run, run + q + 1)) or \
                    res.swap(run, p[k0], back):
                continue
            paths[r] = p[:run] + [back] * q + p[k0 - 1:]
            out[r] = k0
        return out

    def _splice(self, new: dict[int, list[Cell]], steps: dict[int, int]) -> Out:
        out: Out = []
        for r, whole in new.items():
            step = steps[r]
            self._given.setdefault(r, [self.paths[r]]).append(whole)
            self.paths[r] = whole
            # (rounded up: a robot may run late, never ahead of the schedule
            # the hand-over's reservations and blocked cells assume)
            out.append((r, Splice(r, step, tuple(tuple(x) for x in whole[step:]),
                                  math.ceil(1000 * step / self.speed), self.epoch)))
            self.tracker.robots[r].last_step = len(whole) - 1
        return out

    def on_replanned(self, rp: Replanning, tours: dict[int, list[Cell]], now: float) -> Out:
        """The participants' tours of their shares: splice them in.  If one
        of them died meanwhile, the work is planned again (with it)."""
        self.planning = None
        pb = rp.problem
        if any(r in self.dead for r in pb.participants):
            # (its share is left again; the deaths are pending: plan it all anew)
            self.pending.append((rp.seen_at, rp.robots[0]))
            return []
        new = replan.splice(pb, self.free, self.paths, tours, self.dead)
        rp.done_at = now
        self.replanning.append(rp)
        return self._new_membership(now) + self._splice(
            new, {r: min(pb.splice[r], len(self.paths[r]) - 1) for r in new})
