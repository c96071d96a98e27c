"""One robot as its own asyncio process on Zenoh (``astc-swarm agent``).

The process connects to an endpoint, holds a liveliness token, fetches the
map and config from the coordinator, builds its sans-I/O ``Agent`` and then
only shuttles messages between the bus and the agent.  It leaves when the
coordinator says so, when the coordinator's token disappears (it was killed),
on SIGINT/SIGTERM, or after ``idle_timeout`` seconds without a message.
"""
from __future__ import annotations

import asyncio
import hmac
import logging
import os
import signal
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import zenoh

from protocol.bus import FaultyBus
from protocol.codec import MAC_BYTES, Limits, mac, peek_auctioneers, peek_result, peek_type
from protocol.keys import Keys
from execution.executor import ExecConfig
from execution.robot import Frame, SimulatedRobot
from protocol.messages import (COORD, Batch, Execute, Exit, HandoverCall, Hello, Members,
                               ProgressAck, Replan, Report, Result, Round, Splice)
from protocol.runspec import RunSpec, decode_spec
from protocol.zenoh_bus import ZenohBus, use_one_thread_runtime, zenoh_config
from stc.graph import build_graph
from stc.roots import Root, assign_roots
from stc.speeds import uniform
from stc.tree import GraphTables

from .agent import Agent, AgentConfig
from .mission import MissionDriver

HELLO_EVERY_S = 0.5
START_TIMEOUT_S = 180.0
QUIET_CHECK_S = 5.0   # after this long without a message, check the coordinator is there
COORD_SEEN_S = 10.0   # once the config came, the coordinator's token must show within this


def _coordinator_there(session: zenoh.Session, keys: Keys, timeout: float = 5.0) -> bool:
    """Is the coordinator's liveliness token there?  The hub answers at once
    (no token: no reply, and the query ends); a query that runs out its
    timeout (a loaded machine, a slow link) proves nothing, and counts as yes."""
    t0 = time.monotonic()
    try:
        if any(r.ok is not None for r in session.liveliness().get(keys.coord_alive,
                                                                  timeout=timeout)):
            return True
    except zenoh.ZError:
        return False
    return time.monotonic() - t0 >= 0.9 * timeout


class AgentExit(Exception):
    """The agent cannot start (no coordinator, bad config); the message says why."""


class Interrupted(Exception):
    """SIGINT/SIGTERM while starting up."""


def _open_spec(raw: bytes, key: bytes | None) -> RunSpec:
    """The run config from its bytes (the coordinator's reply), checked."""
    if key:
        raw, tag = raw[:-MAC_BYTES], raw[-MAC_BYTES:]
        if not hmac.compare_digest(tag, mac(key, raw)):
            raise AgentExit("the run config has a bad authentication code "
                            "(wrong --key-file?)")
    return decode_spec(raw)


def _fetch_spec(session: zenoh.Session, keys: Keys, deadline: float,
                stopping: threading.Event, key: bytes | None) -> RunSpec:
    last = "no answer"
    while time.monotonic() < deadline and not stopping.is_set():
        for reply in session.get(keys.config, timeout=2.0):
            if reply.ok is not None:
                return _open_spec(reply.ok.payload.to_bytes(), key)
            last = f"error reply: {reply.err.payload.to_bytes()[:100]!r}"
        time.sleep(0.1)
    if stopping.is_set():
        raise AgentExit("stopped while waiting for the run config")
    raise AgentExit(f"no run config at {keys.config} ({last})")


def _simulated_robot(robot: int, speed: float, cell_speed: float | None = None
                     ) -> SimulatedRobot:
    """The simulated robot, with the faults ``ASTC_ROBOT_FAULTS`` gives this
    one (fault injection: ``stuck=ROBOT@T`` sticks robot ROBOT at mission
    time T s; items separated by commas).  ``cell_speed``: a mixed fleet's
    robot's own speed (its waypoints come on the mission's ticks)."""
    sim = SimulatedRobot(speed, watchdog=0.5, cell_speed=cell_speed)
    for item in filter(None, (x.strip() for x in os.environ.get("ASTC_ROBOT_FAULTS", "").split(","))):
        kind, _, what = item.partition("=")
        who, _, at = what.partition("@")
        try:
            if kind == "stuck" and int(who) == robot:
                sim.stick(float(at))
            elif kind != "stuck":
                raise ValueError
        except ValueError:
            raise AgentExit(f"ASTC_ROBOT_FAULTS: bad item {item!r} (stuck=ROBOT@SECONDS)")
    return sim


_PREPARED: dict = {}   # the map's rows -> (graph, tables), built before the forks
# run id -> the run config's bytes, as the coordinator serves them (with
# their authentication code): handed to the launcher with the map, so that a
# forked agent need not ask for them (a query costs an agent ~7 ms of CPU at
# start-up, 60 of them half a second of the 2 cores)
_SPECS: dict[str, bytes] = {}


def prepare(grid: list[str], run: str | None = None, spec: bytes | None = None) -> None:
    """Build the STC graph and tables of the map ``grid`` ahead (in the
    launcher, before it forks the agents), and keep the run's config."""
    if run is not None and spec is not None:
        _SPECS.clear()
        _SPECS[run] = spec
    key = tuple(grid)
    if key not in _PREPARED:
        free = np.array([[ch == "." for ch in row] for row in grid], dtype=bool)
        g = build_graph(free)
        _PREPARED.clear()
        _PREPARED[key] = (g, GraphTables(g))


_CONFIGS: dict = {}   # (connect, config file, lease, timeout) -> zenoh.Config


def client_config(connect: list[str], config_file: Path | None, lease_ms: int | None,
                  start_timeout: float = START_TIMEOUT_S) -> zenoh.Config:
    """An agent's Zenoh config, built once per set of arguments: the launcher
    builds it before its forks (~2 ms of CPU each agent need not spend)."""
    key = (tuple(connect), str(config_file) if config_file else None, lease_ms, start_timeout)
    conf = _CONFIGS.get(key)
    if conf is None:
        conf = _CONFIGS[key] = zenoh_config(mode="client", connect=connect,
                                            config_file=config_file, lease_ms=lease_ms,
                                            connect_timeout_ms=int(start_timeout * 1000))
    return conf


def build_agent(spec: RunSpec, robot: int, key: bytes | None = None,
                model: str | None = None) -> tuple[Agent, Limits]:
    """My agent for the run's map, in ``model`` (the spec's first by default):
    the paper's roots (areas hold their starts), or the travel model's roots
    and walks, which the coordinator computed once for all (stc.entries)."""
    prepare(list(spec.grid))   # (at once, when the launcher did it before the fork)
    g, tables = _PREPARED[tuple(spec.grid)]
    model = model or spec.model
    if model not in ("start", "travel", "travel-rounds"):   # (coordinator.models' names)
        raise ValueError(f"unknown model {model!r} to plan")
    if model != "start" and not spec.travel_roots:
        raise ValueError(f"model {model!r} without travel roots in the run config")
    if model in ("travel", "travel-rounds"):
        roots = [Root(v, (r, c), ()) for v, r, c in spec.travel_roots]
        travel = tuple(spec.travel_offsets)
        concurrent = model == "travel-rounds" or spec.concurrent_travel
    else:
        roots, travel = assign_roots(g, list(spec.starts)), ()
        concurrent = spec.concurrent
    cfg = AgentConfig(robot=robot, roots=tuple(roots), auctioneer=spec.auctioneer,
                      max_iter=spec.max_iter, batch=spec.batch, improve=spec.improve,
                      concurrent=concurrent, travel=travel, speeds=spec.speeds,
                      hints=spec.improve)
    return Agent(g, tables, cfg), Limits(spec.robots, g.size, key)


def broadcast_may_wait(raw: bytes, agent: Agent, robot: int) -> bool:
    """May this broadcast wait for robot ``robot``'s next message or tick
    (protocol.zenoh_bus)?  A Batch, or a Round it holds no auction in, only
    brings log entries, which its view takes when it is read anyway; unless
    a message of its own waits for them.  (On Zenoh's thread: a peek only.)"""
    if agent.held:
        return False
    typ = peek_type(raw)
    if typ is Batch:
        return True
    if typ is Round:
        who = peek_auctioneers(raw)
        return who is not None and robot not in who
    return False


class ResultsMayWait:
    """May this message to robot ``robot`` wait (protocol.zenoh_bus's
    ``defer_own``)?  A Result of the round its agent leads, until the last of
    the round's other auctioneers' has come (its own comes on the loop): the
    leader wakes once a round, not once a result.  It counts on Zenoh's
    thread what it has seen of the round, handed over or put aside, so the
    last result always wakes the loop; a result that does not read so, or of
    another round, never waits.  (On Zenoh's thread: peeks only; the bus
    calls it and queues under one lock, so with several callback threads a
    result put aside is queued before a later one wakes the loop.)"""

    def __init__(self, robot: int):
        self.robot = robot
        self.round: tuple[int, int] | None = None
        self.seen: set[int] = set()

    def __call__(self, raw: bytes, agent: Agent) -> bool:
        # (No test of agent.held: a result brings no log entries, and one
        # handed over uncounted could leave the last of the round waiting.)
        rd = agent.round   # (read once: the loop may close it meanwhile)
        if rd is None or peek_type(raw) is not Result:
            return False
        got = peek_result(raw)
        if got is None:
            return False
        k, r, who = got
        if k != rd.k or r != rd.r or who not in rd.auctioneers or who == self.robot:
            return False
        if self.round != (k, r):
            self.round, self.seen = (k, r), set()
        self.seen.add(who)
        return len(self.seen) < len(rd.auctioneers) - (self.robot in rd.auctioneers)


async def run_agent(*, connect: list[str], run: str, robot: int, config_file: Path | None = None,
                    lease_ms: int | None = None, key: bytes | None = None,
                    start_timeout: float = START_TIMEOUT_S, idle_timeout: float = 600.0) -> int:
    loop = asyncio.get_running_loop()
    keys = Keys(run)
    stop = asyncio.Event()
    stopping = threading.Event()  # the same, for the start-up threads
    why = {"reason": ""}

    naps: dict = {"fut": None}

    def wake_now() -> None:
        """End the loop's nap (its tick comes at once)."""
        f = naps["fut"]
        if f is not None and not f.done():
            f.set_result(None)

    async def nap(seconds: float) -> None:
        # (a future and a timer: waiting on an Event with wait_for makes a
        # task each time, and 100 agent processes tick on 2 cores)
        fut = naps["fut"] = loop.create_future()
        timer = loop.call_later(seconds, wake_now)
        try:
            await fut
        finally:
            timer.cancel()
            naps["fut"] = None

    def quit_(reason: str) -> None:
        if not stop.is_set():
            why["reason"] = reason
            stop.set()
            stopping.set()
            wake_now()

    async def unless_stopped(coro):
        """Start-up waits give way to SIGINT/SIGTERM at once."""
        task = asyncio.ensure_future(coro)
        halt = asyncio.ensure_future(stop.wait())
        done, _ = await asyncio.wait({task, halt}, return_when=asyncio.FIRST_COMPLETED)
        halt.cancel()
        if task in done:
            return task.result()
        raise Interrupted(why["reason"])

    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, quit_, f"signal {sig.name}")
    conf = client_config(connect, config_file, lease_ms, start_timeout)
    use_one_thread_runtime()
    session = await unless_stopped(asyncio.to_thread(zenoh.open, conf))
    bus = None
    driver = None
    pool: list[ThreadPoolExecutor | None] = [None]   # (the bids' worker)
    try:
        token = session.liveliness().declare_token(keys.alive(robot))

        coord_seen = asyncio.Event()

        def on_coord(sample: zenoh.Sample) -> None:
            gone = sample.kind == zenoh.SampleKind.DELETE
            try:
                if gone:
                    loop.call_soon_threadsafe(quit_, "the coordinator is gone")
                else:
                    loop.call_soon_threadsafe(coord_seen.set)
            except RuntimeError:
                pass

        # history: the coordinator's token is reported (PUT) as soon as this
        # subscription reaches the hub if it is there then, or when it comes.
        live = session.liveliness().declare_subscriber(keys.coord_alive, on_coord, history=True)
        handed = _SPECS.get(run)
        if handed is not None:   # (from my launcher: the coordinator's own bytes)
            spec = _open_spec(handed, key)
        else:
            spec = await unless_stopped(asyncio.to_thread(
                _fetch_spec, session, keys, time.monotonic() + start_timeout, stopping, key))
        # The coordinator answered (or, for a forked agent, declared its token
        # before it spawned me), so its token was there before: if it went
        # before my subscription reached the hub, neither its PUT nor a DELETE
        # will ever come, and I must not wait for a Begin.  (A liveliness query
        # here is no test: right after the subscription, it was seen to miss
        # a token that was there, on a loaded machine.)
        try:
            await unless_stopped(asyncio.wait_for(coord_seen.wait(), COORD_SEEN_S))
        except asyncio.TimeoutError:
            quit_("the coordinator is gone")
        except Interrupted:
            if why["reason"] != "the coordinator is gone":
                raise
            # (its token went while I waited: I leave, as when it goes later)
        if not 0 <= robot < spec.robots:
            raise AgentExit(f"robot {robot} is not in this run ({spec.robots} robots)")
        agent, limits = build_agent(spec, robot, key)
        me = {"agent": agent}   # (a Replan makes a new one)
        bus = ZenohBus(session, keys, limits, loop)
        bus.defer = lambda raw: broadcast_may_wait(raw, me["agent"], robot)
        results_wait = ResultsMayWait(robot)
        bus.defer_own = lambda raw: results_wait(raw, me["agent"])
        faults = os.environ.get("ASTC_FAULTS")
        if faults:  # fault injection (tests): drop, double and delay what we send
            try:
                bus = FaultyBus.from_spec(bus, faults, salt=robot, later=loop.call_later)
            except ValueError as e:
                raise AgentExit(str(e))
        last_msg = [time.monotonic()]
        hello_at = [0.0]     # when I last said hello (while waiting for a Begin)
        # the mission, once the coordinator sends my path (Execute)
        frame = (Frame(spec.resolution_m, spec.origin_m, len(spec.grid))
                 if spec.resolution_m is not None and spec.origin_m is not None else None)
        driver = MissionDriver(robot, spec.speed, frame=frame,
                               lease=(lease_ms or 10_000) / 1000,
                               adapter=_simulated_robot(
                                   robot, spec.speed,
                                   spec.speeds[robot] if not uniform(spec.speeds) else None),
                               cfg=ExecConfig(stuck_after=spec.stuck_after),
                               free=np.array([[ch == "." for ch in row] for row in spec.grid],
                                             dtype=bool))
        mission_msgs = (Execute, Members, ProgressAck, Splice)
        # a hand-over's bid (its search of the map, agents.handover_bids)
        # is computed beside the loop, which drives the robot meanwhile
        bids = pool[0] = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bids")

        def bid_done(fut) -> None:
            if fut.exception() is not None:
                logging.getLogger(__name__).error("a hand-over bid failed: %r",
                                                  fut.exception())
            else:
                send_all(fut.result())

        def hello() -> None:
            hello_at[0] = time.monotonic()
            bus.send(robot, COORD, Hello(robot, os.getpid()), me["agent"].epoch)

        def deliver(sender: int, msg: object, epoch: int = 0) -> None:
            last_msg[0] = time.monotonic()
            if isinstance(msg, Exit):
                driver.halt()
                send_all(driver.tick(time.monotonic()))   # (the last steps reached)
                quit_(msg.reason)
                return
            if isinstance(msg, mission_msgs):
                send_all(driver.on_message(msg, time.monotonic()))
                wake_now()   # (the mission's ticks are frequent: from now on)
                return
            if isinstance(msg, HandoverCall):
                fut = bids.submit(driver.on_message, msg, time.monotonic())
                fut.add_done_callback(lambda f: loop.call_soon_threadsafe(bid_done, f))
                return
            if isinstance(msg, Replan):
                if msg.epoch > me["agent"].epoch:
                    # plan again in another model: a fresh state machine, from
                    # the Replan's epoch (what is older is dropped), and hello
                    new, _ = build_agent(spec, robot, key, msg.model)
                    new.epoch = msg.epoch
                    me["agent"] = new
                    hello()
                    wake_now()   # (hellos again, at their pace)
                return
            agent = me["agent"]
            paused = agent.paused
            emit(agent.handle(msg, epoch, time.monotonic()))
            if agent.paused != paused:
                wake_now()   # (a paused agent says so at its own pace)
            if agent.held and bus.deferred:
                # a broadcast (or a result) may have been put aside just before
                # this message was held for its entries (review): take it now,
                # not at the tick
                loop.call_soon(bus.drain)
            if agent.lagging and agent.catch_up_when_idle:
                loop.call_soon(agent.idle)  # after what is already queued

        def send_all(out) -> None:
            for dest, m in out:
                bus.send(robot, dest, m, me["agent"].epoch)

        def emit(out) -> None:
            agent = me["agent"]
            for dest, m in out:
                if isinstance(m, Report):
                    m = m._replace(sent=bus.sent + 1, rejected=bus.rejected, hops=bus.seen)
                bus.send(robot, dest, m, agent.epoch)
            if agent.dropped:
                quit_("the others took me for dead")

        def tick_period() -> float:
            """How long the loop naps between ticks.  Every wake-up costs an
            agent ~0.2 ms of CPU here, and 100 of them share 2 cores."""
            if driver.running:
                return 0.02   # a robot on its mission reports as it goes
            if driver.executor is not None:
                return 0.25   # halted: its last steps are sent again until acknowledged
            a = me["agent"]
            if not a.started or a.paused or a.catch_up_when_idle:
                # saying hello, saying I am paused, or taking the batches that
                # waited before the turn comes to me (the one-at-a-time auction)
                return 0.25
            return 1.0   # rounds, the improvement phase, waiting for the mission

        bus.attach(robot, deliver)
        last_check = time.monotonic()
        while not stop.is_set():
            agent = me["agent"]
            if not agent.started:
                # Say hello until the auction begins: a hello sent before the
                # coordinator's route to us settled would be lost silently.
                now = time.monotonic()
                if now - hello_at[0] >= HELLO_EVERY_S:
                    hello()
                if now - last_msg[0] > start_timeout:
                    quit_("no begin from the coordinator")
            await nap(tick_period())
            if not stop.is_set():
                bus.drain()
                now = time.monotonic()
                lost = driver.link_lost
                send_all(driver.tick(now))
                if driver.link_lost and not lost:
                    ex = driver.executor
                    print(f"astc-swarm agent {robot}: no step acknowledged for "
                          f"{ex.cfg.link_timeout:g} s: the link is lost; robot halted at step "
                          f"{ex.step}, cell {list(ex.path[ex.step])}", file=sys.stderr, flush=True)
                emit(me["agent"].tick(now))
                # (a robot on its mission, done or not, waits for the end: the
                # coordinator's presence is checked below when it is quiet)
                if now - last_msg[0] > idle_timeout and driver.executor is None:
                    quit_(f"no message for {idle_timeout:.0f} s")
                elif now - last_msg[0] > QUIET_CHECK_S and now - last_check > QUIET_CHECK_S:
                    # Quiet for a while: is the coordinator still there?  (If it
                    # was the hub and went while our link was down, no token
                    # DELETE will ever reach us.)
                    last_check = now
                    if not await asyncio.to_thread(_coordinator_there, session, keys):
                        quit_("the coordinator is gone")
        live.undeclare()
        token.undeclare()
        from protocol import zenoh_bus

        if zenoh_bus.TRACE is not None:  # a developer's switch, see zenoh_bus
            import json as _json
            with open(f"{os.environ['ASTC_TRACE']}.{robot}", "w") as f:
                _json.dump(zenoh_bus.TRACE, f)
        return 0
    finally:
        # Leaving mid-mission (the coordinator gone, a signal, an error): the
        # robot must not drive on with nobody to tell where it is.
        if driver is not None:
            driver.halt()
        if pool[0] is not None:
            pool[0].shutdown(wait=False, cancel_futures=True)
        if bus is not None:
            bus.close()
        session.close()


def agent_main(connect: list[str], run: str, robot: int, config_file: str | None = None,
               lease_ms: int | None = None, key: bytes | None = None) -> int:
    """Process entry point (also the target of spawned agent processes)."""
    try:
        coro = run_agent(connect=connect, run=run, robot=robot,
                         config_file=Path(config_file) if config_file else None,
                         lease_ms=lease_ms, key=key)
        prof = os.environ.get("ASTC_CPROFILE")
        if prof:  # a developer's switch: profile this agent process
            import cProfile

            # (CPU time, not wall: with 100 processes on 2 cores a function's
            # wall time is mostly other processes' turns)
            pr = cProfile.Profile(time.thread_time)
            try:
                return pr.runcall(asyncio.run, coro)
            finally:
                pr.dump_stats(f"{prof}.{robot}")
        return asyncio.run(coro)
    except AgentExit as e:
        print(f"astc-swarm agent {robot}: {e}", file=sys.stderr)
        return 2
    except Interrupted as e:
        # A start-up thread may still be inside zenoh.open; leave without
        # waiting for it (the kernel closes whatever it opened).
        print(f"astc-swarm agent {robot}: stopped ({e})", file=sys.stderr)
        sys.stderr.flush()
        os._exit(130)
    except zenoh.ZError as e:
        print(f"astc-swarm agent {robot}: zenoh: {e}", file=sys.stderr)
        return 2
