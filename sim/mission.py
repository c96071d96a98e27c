"""An executed mission in one process, on a fake clock (issue 16): the same
executors, simulated robots, mission core and re-planning as a real run,
with faults (kills, pauses past the lease, stuck robots, lost, doubled and
late messages) drawn from one seed, so a seed replays exactly.

Every tick each live agent's executor moves its robot and reports; the
messages cross a faulty wire to the mission core and back; a failure the
coordinator would see (a kill after ``detect`` s, a pause after the lease, a
stuck or silent robot from its executor's Fault) starts a re-planning that
the agents plan in memory (``coordinator.replan.plan_in_memory``) and that is
spliced in ``replan_latency`` s later.  ``check`` is called after every tick.
"""
from __future__ import annotations

import random
import time
from dataclasses import dataclass, field

import numpy as np

from coordinator.mission import MissionCore
from coordinator.replan import plan_in_memory
from agents.handover_bids import StretchBidder
from execution.executor import ExecConfig, Executor, SpliceError
from execution.robot import SimulatedRobot
from protocol.messages import COORD, Execute, Members, ProgressAck, Splice
from stc.speeds import mission_clock

Cell = tuple[int, int]


@dataclass
class MissionFaults:
    kills: list[tuple[float, int]] = field(default_factory=list)            # (t, robot)
    pauses: list[tuple[float, float, int]] = field(default_factory=list)    # (t, seconds, robot)
    stuck: list[tuple[float, int]] = field(default_factory=list)            # (t, robot)
    loss: float = 0.0      # chance a message is lost (each way)
    dup: float = 0.0       # chance it is doubled
    delay: float = 0.0     # extra random delay, up to this (s): reordering
    lease: float = 1.0     # a paused robot is taken for lost after this
    detect: float = 0.01   # a killed robot's token goes this fast


@dataclass
class MissionResult:
    rows: list            # the timeline (execution.timeline.Entry)
    failures: list
    end: float            # mission time the last live robot finished
    core: MissionCore
    replan_latency: list[float]
    refused: list = field(default_factory=list)   # (t, robot): splices that came too late
    # where each robot lost really stopped (its executor's cell), which the
    # coordinator may not know: it drove on unheard after its last report
    stopped: dict = field(default_factory=dict)
    # wall seconds each re-planning computed here (the coordinator's part,
    # and, in this one process, the agents': their bids, or their planning
    # of the work left for "full")
    compute_s: list = field(default_factory=list)


def simulate_mission(free: np.ndarray, starts: list[Cell], paths: dict[int, list[Cell]],
                     faults: MissionFaults, *, speed: float = 20.0, seed: int = 0,
                     tick: float = 0.01, replan_latency: float = 0.05,
                     stuck_after: float = 0.5, time_limit: float = 600.0, check=None,
                     strategy: str = "handover", speeds=None,
                     auction: bool = True) -> MissionResult:
    """``strategy``: handover (ours), takeover, none (no re-planning), or
    full (the agents re-plan everything left, from where the robots are).
    ``auction``: the hand-over's re-auction has each survivor's agent bid
    (agents.handover_bids; a call or a bid may be lost on a lossy wire, and
    a robot whose process does not run does not answer); False: the
    coordinator prices the work itself.
    ``speeds``: a mixed fleet's speeds by robot id (cells/s; ``speed`` is
    then not used): ``paths`` are the plan's, in each robot's own steps, and
    the mission runs them as tick paths (``stc.speeds.mission_clock``)."""
    rng = random.Random(seed)
    pace = None
    if speeds is not None:
        paths, pace, speed = mission_clock(paths, list(speeds))  # (a sequence by robot id)
    core = MissionCore(free, starts, {r: list(p) for r, p in paths.items()}, speed=speed,
                       delay_ms=0, margin_s=0.25, paces=pace,
                       strategy=strategy if strategy != "full" else "handover")
    shared: dict = {}
    bidders = {r: StretchBidder(r, free, shared) for r in paths}

    def exchange(calls: list) -> list:
        """A re-auction's call: each to its survivor, whose bid
        comes back, at once (the simulated wire's delays are not waited:
        the coordinator's hand-over is one step of the clock)."""
        bids = []
        for call in calls:
            r = call.robot
            if silent(r, t) or (faults.loss and rng.random() < faults.loss):
                continue
            bid = bidders[r].on_call(call)
            if bid is not None and not (faults.loss and rng.random() < faults.loss):
                bids.append(bid)
        return bids

    if auction:
        core.exchange = exchange
    cfg = ExecConfig(stuck_after=stuck_after, resend_after=0.2)
    robots: dict[int, SimulatedRobot] = {}
    execs: dict[int, Executor] = {}
    for dest, msg in core.start():
        assert isinstance(msg, Execute)
        # (a mixed fleet's robot at its own speed, its waypoints on the ticks)
        robots[dest] = SimulatedRobot(speed, cell_speed=speeds[dest] if pace else None)
        execs[dest] = Executor(dest, msg.path, robots[dest], speed, cfg)
    for t, r in faults.kills:
        if r in robots:
            robots[r].kill(t)
    for t, d, r in faults.pauses:
        if r in robots:
            robots[r].pause(t, d)
    for t, r in faults.stuck:
        if r in robots:
            robots[r].stick(t)
    lost: set[int] = set()                 # robots whose process is gone (kill)
    frozen: list[tuple[float, float, int]] = list(faults.pauses)
    wire: list[tuple[float, int, int, object]] = []   # (arrive, src, dest, msg)
    waiting: list[tuple[float, object, dict]] = []    # re-plannings in flight: (due, rp, tours)
    latencies: list[float] = []
    compute: list[float] = []   # (MissionResult.compute_s)
    planning: dict[int, float] = {}   # the agents' planning of a "full" re-planning in flight
    refused: list[tuple[float, int]] = []             # splices that came too late
    rows = []

    def send(src: int, dest: int, msg: object, now: float) -> None:
        if faults.loss and rng.random() < faults.loss:
            return
        for _ in range(2 if faults.dup and rng.random() < faults.dup else 1):
            wire.append((now + rng.random() * faults.delay, src, dest, msg))

    def silent(r: int, now: float) -> bool:
        """Its process does not run now (killed, or paused)."""
        return r in lost or any(t <= now < t + d for t, d, rr in frozen if rr == r)

    t = 0.0
    end = None
    while t < time_limit:
        t = round(t + tick, 9)
        # the coordinator sees what it would: kills, pauses past the lease
        for tk, r in faults.kills:
            if r not in lost and t >= tk:
                lost.add(r)
            if r in lost and t >= tk + faults.detect and r not in core.dead:
                core.on_failure(r, "killed", t)
        for tp, d, r in faults.pauses:
            if d > faults.lease and tp + faults.lease <= t and r not in core.dead:
                core.on_failure(r, "paused past its lease", t)
        # the agents
        for r, ex in execs.items():
            if silent(r, t):
                continue
            if r in core.dead and not ex.halted:
                ex.halt()   # (it learns it was left out: it must not move any more)
            for _, msg in ex.on_tick(t):
                send(r, COORD, msg, t)
        # the wire
        due = [w for w in wire if w[0] <= t]
        wire[:] = [w for w in wire if w[0] > t]
        for _, src, dest, msg in sorted(due, key=lambda w: w[0]):
            if dest == COORD:
                for d2, m2 in core.on_message(src, msg, t):
                    send(COORD, d2, m2, t)
            elif not silent(dest, t):
                ex = execs[dest]
                if isinstance(msg, ProgressAck):
                    ex.on_ack(msg.step)
                elif isinstance(msg, Members):
                    for d2, m2 in ex.on_members(msg.epoch, msg.alive):
                        send(dest, d2, m2, t)
                elif isinstance(msg, Splice) and not ex.halted:
                    try:
                        ex.splice(msg.step, msg.path, msg.at_ms / 1000, msg.epoch)
                    except SpliceError:
                        # as the agent: it stops, and says so (its work is handed over)
                        refused.append((t, dest))
                        for d2, m2 in ex.last_word(t, "refused"):
                            send(dest, d2, m2, t)
        for dest, msg in core.tick(t):
            send(COORD, dest, msg, t)
        # re-planning: the agents plan the work left (strategy "full"), or
        # the coordinator hands it over; spliced in after its latency
        if strategy == "full":
            rp = core.next_problem(t)
            if rp is not None:
                c0 = time.perf_counter()
                waiting.append((t + replan_latency, rp, plan_in_memory(rp.problem)))
                planning[id(rp)] = time.perf_counter() - c0
        elif core.pending:
            seen = min(tt for tt, _ in core.pending)
            c0 = time.perf_counter()
            splices = core.replan(t)
            compute.append(time.perf_counter() - c0)
            waiting.append((t + replan_latency, None, (seen, splices)))
        for item in [w for w in waiting if w[0] <= t]:
            waiting.remove(item)
            _, rp, got = item
            if rp is None:
                seen, out = got
            else:
                c0 = time.perf_counter()
                seen, out = rp.seen_at, core.on_replanned(rp, got, t)
                compute.append(planning.pop(id(rp)) + time.perf_counter() - c0)
            for dest, msg in out:
                if isinstance(msg, Members):
                    send(COORD, dest, msg, t)   # (lossy: sent again until acknowledged)
                else:
                    # (a splice is sent reliably: a lost one would be sent again)
                    wire.append((t, COORD, dest, msg))
            latencies.append(t - seen)
        rows.extend(core.take_rows())
        if check is not None:
            check(core, rows, t)
        if core.finished and not waiting and not wire:
            end = max((st.t_step for r, st in core.tracker.robots.items() if st.alive),
                      default=t)
            break
    rows.extend(core.take_rows())
    stopped = {r: execs[r].path[execs[r].step] for r in core.dead if r in execs}
    return MissionResult(rows, list(core.tracker.failures), end if end is not None else t,
                         core, latencies, refused, stopped, compute)
