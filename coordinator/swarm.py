"""The Zenoh coordinator: one process per robot, auctioning over Zenoh.

It opens the hub (by default a Python Zenoh router on a free loopback port,
no multicast), serves the run's map and config, spawns the agent processes,
watches their liveliness tokens, shows progress, collects every robot's tree
and path and tells the agents to leave.  Whatever happens, it returns within
bounded time and leaves no agent process behind.
"""
from __future__ import annotations

import asyncio
import dataclasses
import functools
import json
import os
import secrets
import signal
import socket
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import zenoh

from protocol.codec import Limits, mac
from protocol.keys import Keys
from protocol.messages import ALL, COORD, Award, Exit, Fault, MembersAck, Pose, Progress, Replan
from protocol.runspec import RunSpec, encode_spec
from protocol.zenoh_bus import ZenohBus, zenoh_config
from stc.graph import build_graph
from stc.grid import GridMap
from stc.metrics import reachable_cells
from stc.roots import assign_roots
from stc.speeds import mission_clock

from stc.errors import InputError

from .core import CoordinatorCore, CoreConfig
from .models import ModelChoice, auctions_in_rounds, is_travel
from .plan import (PlanResult, RunConfig, build_plan, checked_faults, default_max_iter,
                   in_rounds)
from .reauction import ZenohExchange


MISSION_REPORTS = (Pose, Progress, Fault, MembersAck)


class SwarmError(RuntimeError):
    """The swarm could not finish; the message names the robot(s) at fault."""


@dataclass
class SwarmOptions:
    connect: list[str] | None = None    # an external Zenoh router
    listen: list[str] | None = None     # where our own hub listens
    zenoh_config: Path | None = None
    spawn: bool = True                  # start the agents here (else they come by hand)
    run_id: str | None = None
    lease_ms: int | None = None
    ready_timeout: float | None = None  # default: 20 s + 0.25 s per robot; then start without
    stall_timeout: float = 10.0         # no progress this long: pause, resume (a lost message)
    give_up: float = 120.0              # no progress at all this long: fail, saying who
    progress: bool = False
    key: bytes | None = None            # message key (default: random when spawning agents)
    on_begin: object = None             # called with {robot: pid} once the auction begins
    on_plan: object = None              # called with the PlanResult as soon as it is chosen
    ros2_domain: int | None = None      # publish the plan on this ROS 2 domain (ros2.rmw_zenoh)
    ros2_hold: float | None = None      # ... for this long (None: until Ctrl-C)
    execute: bool = False               # drive the plan (coordinator.mission)
    speed: float = 1.0                  # cells per second, on the mission
    # a mixed fleet on the mission (each robot's cells per second; ``speed``
    # is not used): every robot drives its tick path (stc.speeds.mission_clock)
    speeds: tuple[float, ...] | None = None
    mission_delay_ms: int = 500         # mission time 0 is this long after the Execute
    out: Path | None = None             # where timeline.csv goes, as the mission runs
    stuck_after: float = 5.0            # a robot this late for its next step is stuck
    # a lost robot's work re-auctioned among the survivors' agents (False:
    # the coordinator prices it itself; coordinator.handover)
    reauction: bool = True


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class AgentProcesses:
    """Local agent processes, forked by ``agents.launcher`` (which has the
    agent code imported once, so a robot starts in milliseconds)."""

    def __init__(self):
        self.proc: asyncio.subprocess.Process | None = None
        self.pids: dict[int, int] = {}
        self.exits: dict[int, int] = {}
        self._reader: asyncio.Task | None = None
        self._stopped = asyncio.Event()

    async def launch(self) -> None:
        """Start the launcher (its imports take a while: the sooner the better).

        It is forked from this process when that is safe (no other thread:
        no Zenoh runtime yet), so it starts with numpy, asyncio and half the
        planner imported (~0.2 s sooner on 2 cores); else it is a new Python."""
        if self.proc is None:
            if _forkable():
                self.proc = await _ForkedLauncher.start()
            else:
                self.proc = await asyncio.create_subprocess_exec(
                    sys.executable, "-m", "agents.launcher", stdin=asyncio.subprocess.PIPE,
                    stdout=asyncio.subprocess.PIPE, cwd=_ROOT)
            self._reader = asyncio.create_task(self._read())

    async def start(self, robots, connect, run, config_file, lease_ms, key=None,
                    grid: list[str] | None = None, spec: bytes | None = None) -> None:
        await self.launch()
        lines = []
        if grid is not None:
            # the launcher builds the map's graph once, before its forks, and
            # hands them the run config (the bytes the coordinator serves)
            lines.append(json.dumps({"op": "prepare", "grid": "\n".join(grid).encode().hex(),
                                     "run": run, "spec": spec.hex() if spec else None}))
        lines += [json.dumps({"op": "spawn", "robot": r, "connect": list(connect), "run": run,
                              "config": str(config_file) if config_file else None,
                              "lease_ms": lease_ms, "key": key.hex() if key else None})
                  for r in robots]
        self.proc.stdin.write(("\n".join(lines) + "\n").encode())
        await self.proc.stdin.drain()

    async def _read(self) -> None:
        assert self.proc is not None
        while True:
            line = await self.proc.stdout.readline()
            if not line:
                break
            msg = json.loads(line)
            if "pid" in msg:
                self.pids[msg["robot"]] = msg["pid"]
            elif "exit" in msg:
                self.exits[msg["robot"]] = msg["exit"]
            elif msg.get("stopped"):
                self._stopped.set()
        self._stopped.set()

    def dead(self) -> list[int]:
        return [r for r, code in self.exits.items() if code != 0]

    def kill(self, robot: int, sig: int = signal.SIGKILL) -> None:
        """Fault injection: signal one robot's process."""
        os.kill(self.pids[robot], sig)

    async def stop(self, grace: float = 5.0) -> list[int]:
        """Let the agents leave, then terminate and kill what is left.
        Returns the robots whose process had to be stopped."""
        if self.proc is None:
            return []
        forced = []
        try:
            if self.proc.returncode is None:
                self.proc.stdin.write((json.dumps({"op": "stop", "grace": grace}) + "\n").encode())
                await self.proc.stdin.drain()
                await asyncio.wait_for(self._stopped.wait(), grace + 5.0)
        except (asyncio.TimeoutError, ConnectionError, BrokenPipeError):
            pass
        finally:
            for r, pid in self.pids.items():
                if r in self.exits:
                    continue
                try:
                    os.kill(pid, signal.SIGKILL)
                    forced.append(r)
                except ProcessLookupError:
                    pass
            if self.proc.returncode is None:
                try:
                    self.proc.kill()
                except ProcessLookupError:
                    pass
            await self.proc.wait()
            if self._reader is not None:
                self._reader.cancel()
        return forced


_ROOT = str(Path(__file__).resolve().parent.parent)


def _tasks() -> dict[str, str] | None:
    """This process's threads (Linux): id -> name."""
    try:
        out = {}
        for t in os.listdir("/proc/self/task"):
            with open(f"/proc/self/task/{t}/comm") as f:
                out[t] = f.read()
        return out
    except OSError:
        return None


# The threads there were when this module was imported: numpy's OpenBLAS pool
# (fork-safe), maybe others.  They are fit to fork beside only if none had a
# name of its own (Zenoh names its runtime's threads; OpenBLAS keeps the
# process's name).
_BASE_TASKS = _tasks()
_BASE_SAFE = _BASE_TASKS is not None and len(set(_BASE_TASKS.values())) == 1


LAUNCHER_MODES = ("fork", "exec")


def launcher_mode() -> str:
    """``ASTC_LAUNCHER``: "fork" (the default: a fork of this process where
    that is safe, else a new Python) or "exec" (always a new Python)."""
    mode = os.environ.get("ASTC_LAUNCHER") or "fork"
    if mode not in LAUNCHER_MODES:
        raise InputError(f"ASTC_LAUNCHER={mode!r}: expected one of {', '.join(LAUNCHER_MODES)}")
    return mode


def _forkable() -> bool:
    """May this process fork the launcher?  A fork copies no other thread, so
    a Zenoh runtime (its native threads are made once per process, at the
    first session) or a lock another Python thread holds would be broken in
    the copy.  So: no Python thread but this one, and no native thread but
    those there were at import (a new thread's name is not to be trusted: it
    has the process's until it sets its own).  ``ASTC_LAUNCHER=exec`` always
    starts a new Python."""
    if launcher_mode() == "exec" or not hasattr(os, "fork"):
        return False
    if threading.active_count() != 1 or not _BASE_SAFE:
        return False
    now = _tasks()
    return now is not None and set(now) <= set(_BASE_TASKS)


class _ForkedLauncher:
    """``agents.launcher`` in a fork of this process, with what the asyncio
    subprocess the other way gives: stdin, stdout, returncode, wait, kill."""

    def __init__(self, pid: int, stdin: asyncio.StreamWriter, stdout: asyncio.StreamReader):
        self.pid = pid
        self.stdin = stdin
        self.stdout = stdout
        self._code: int | None = None

    @classmethod
    async def start(cls) -> "_ForkedLauncher":
        loop = asyncio.get_running_loop()
        for f in (sys.stdout, sys.stderr):
            try:
                f.flush()   # (or the child would write what is buffered again)
            except Exception:
                pass
        cmd_r, cmd_w = os.pipe()     # coordinator -> launcher
        say_r, say_w = os.pipe()     # launcher -> coordinator
        pid = os.fork()
        if pid == 0:   # the launcher: it never returns into the coordinator's code
            from agents import launcher

            launcher.child_exit("launcher", lambda: launcher.main_forked(cmd_r, say_w))
        os.close(cmd_r)
        os.close(say_w)
        reader = asyncio.StreamReader()
        await loop.connect_read_pipe(lambda: asyncio.StreamReaderProtocol(reader),
                                     os.fdopen(say_r, "rb", 0))
        wt, wp = await loop.connect_write_pipe(asyncio.streams.FlowControlMixin,
                                               os.fdopen(cmd_w, "wb", 0))
        return cls(pid, asyncio.StreamWriter(wt, wp, None, loop), reader)

    @property
    def returncode(self) -> int | None:
        if self._code is None:
            try:
                pid, status = os.waitpid(self.pid, os.WNOHANG)
            except ChildProcessError:
                self._code = -1
            else:
                if pid:
                    self._code = os.waitstatus_to_exitcode(status)
        return self._code

    async def wait(self) -> int:
        while self.returncode is None:
            await asyncio.sleep(0.02)
        return self._code

    def kill(self) -> None:
        os.kill(self.pid, signal.SIGKILL)


async def _woken(event: asyncio.Event, timeout: float | None) -> None:
    """Wait for ``event``, at most ``timeout`` seconds.  Not asyncio.wait_for:
    before Python 3.12 it swallows a cancellation (Ctrl-C) that lands as the
    event is set, and the run would go on without its agents, which stop on
    Ctrl-C too, and fail ("no robot left") instead of being interrupted."""
    waiter = asyncio.ensure_future(event.wait())
    try:
        await asyncio.wait((waiter,), timeout=timeout)
    finally:
        waiter.cancel()


def _on_sigint(loop: asyncio.AbstractEventLoop, handler, interrupted: list) -> None:
    """Ctrl-C: ``handler`` on the loop, and ``interrupted`` marked at once.
    The terminal's SIGINT reaches the agents too, and their tokens go: when
    the loop was busy (a hand-over, the timeline), the tokens' callbacks
    could be queued before the loop's own for the signal, and every robot
    was taken for lost (a new user's trial; CI).  A Python handler runs
    before the next callback does; the loop's still comes (its wake-up)."""
    loop.add_signal_handler(signal.SIGINT, handler)

    def at_once(signum, frame) -> None:
        interrupted.append(True)
    signal.signal(signal.SIGINT, at_once)


async def _off_the_loop(fn, interrupted: list, wake: asyncio.Event):
    """``fn()`` on a thread of its own, the loop free meanwhile: building a
    plan can take a minute (the timed walks home of --return), and Ctrl-C
    must not wait for it (the loop's signal handler runs only when the loop
    does).  A daemon thread: an interrupted run leaves without it."""
    loop = asyncio.get_running_loop()
    fut = loop.create_future()

    def settle(result, error) -> None:
        if not fut.done():
            if error is not None:
                fut.set_exception(error)
            else:
                fut.set_result(result)
        wake.set()

    def work() -> None:
        try:
            result, error = fn(), None
        except Exception as e:   # (handed to the loop, raised there)
            # (a future cannot hold a StopIteration: it would never complete)
            result, error = None, (RuntimeError(repr(e)) if isinstance(e, StopIteration) else e)
        try:
            loop.call_soon_threadsafe(settle, result, error)
        except RuntimeError:
            pass   # the loop is gone: the run was interrupted

    threading.Thread(target=work, name="astc-build-plan", daemon=True).start()
    while not fut.done():
        await _woken(wake, None)   # (the work's end, a message, or Ctrl-C)
        wake.clear()
        if interrupted:
            raise KeyboardInterrupt
    return fut.result()


@dataclasses.dataclass
class _Counts:
    """What the transports had counted when a planning ended: the next
    planning (the other model, by the same processes) reports its own
    messages and critical path, as each planning in one process does."""
    bus_sent: int = 0
    hops: int = 0
    sent: dict[int, int] = dataclasses.field(default_factory=dict)   # robot -> messages


@dataclasses.dataclass
class _Finished:
    """What ``_collect`` reads of a finished planning's coordinator core."""
    reports: dict
    dead: set
    recoveries: list


def _collect(gm: GridMap, g, starts, cfg: RunConfig, max_iter: int, core: _Finished,
             bus: ZenohBus, choice: ModelChoice, model: str, t0: float,
             before: _Counts) -> tuple[PlanResult, _Counts]:
    """The plan of one planning, from the robots' reports; and the counts at its end."""
    reports = core.reports
    messages = (bus.sent - before.bus_sent
                + sum(r.sent - before.sent.get(i, 0) for i, r in reports.items()))
    alive = [r in reports for r in range(len(starts))]
    hops = max([bus.seen, *(r.hops for r in reports.values())])
    roots = list(choice.entries.roots) if is_travel(model) else None
    res = build_plan(gm, g, starts, reports, alive, dataclasses.replace(cfg, transport="zenoh"),
                     max_iter, auctions=max((r.k for r in reports.values()), default=0),
                     messages=messages, runtime_s=time.perf_counter() - t0,
                     critical_path=hops - before.hops, roots=roots,
                     concurrent=auctions_in_rounds(cfg, model, len(starts)))
    res.stats = {"rejected": bus.rejected + sum(r.rejected for r in reports.values()),
                 "dead": sorted(core.dead), "recoveries": list(core.recoveries)}
    return res, _Counts(bus.sent, hops, {i: r.sent for i, r in reports.items()})


async def plan_over_zenoh(gm: GridMap, starts: list[tuple[int, int]], cfg: RunConfig,
                          opts: SwarmOptions) -> PlanResult:
    t0 = time.perf_counter()
    g = build_graph(gm.free)
    assign_roots(g, starts)  # validates the starts before anything is spawned
    checked_faults()   # (the agents apply it; a bad one is refused before any is spawned)
    if opts.spawn:
        launcher_mode()   # (a bad one is refused before anything starts)
    procs = AgentProcesses() if opts.spawn else None
    if procs is not None:
        await procs.launch()   # (it imports the agents' code while we set up)
    try:
        return await _plan_over_zenoh(gm, starts, cfg, opts, t0, g, procs)
    finally:
        if procs is not None:
            await procs.stop()


def run_spec(gm: GridMap, starts, cfg: RunConfig, opts: SwarmOptions, run: str, max_iter: int,
             model: str, e) -> RunSpec:
    """What every agent of the run is told (the map and the config), with
    the travel model's roots and walks ``e`` (stc.entries.Entries or None)."""
    n = len(starts)
    return RunSpec(run=run, map_name=gm.name, grid=tuple(gm.grid_strings()), starts=tuple(starts),
                   auctioneer=cfg.auctioneer, max_iter=max_iter, batch=cfg.batch,
                   resolution_m=gm.resolution_m, origin_m=gm.origin_m, improve=cfg.improve,
                   concurrent=in_rounds(cfg, "start", n),
                   concurrent_travel=in_rounds(cfg, "travel", n), model=model,
                   speed=mission_clock({}, opts.speeds or (opts.speed,))[2],
                   stuck_after=opts.stuck_after,
                   travel_roots=tuple((r.vertex, *r.entry) for r in e.roots) if e else (),
                   travel_offsets=tuple(e.travel) if e else (),
                   speeds=tuple(cfg.speeds or ()))


async def _plan_over_zenoh(gm: GridMap, starts, cfg: RunConfig, opts: SwarmOptions, t0: float,
                           g, procs) -> PlanResult:
    n = len(starts)
    max_iter = cfg.max_iter if cfg.max_iter is not None else default_max_iter(
        int(reachable_cells(gm.free, starts).sum()))
    run = opts.run_id or f"{os.getpid()}-{secrets.token_hex(3)}"
    keys = Keys(run)
    # Which model the robots plan, first and maybe next (coordinator.models):
    # the travel model's roots and walks are computed once, here, and served
    # with the map.
    choice = ModelChoice(g, gm.free, starts, cfg)
    model = choice.first()
    spec = run_spec(gm, starts, cfg, opts, run, max_iter, model, choice.entries)
    # Per-run message authentication: spawned agents get the key on their
    # launcher's stdin (never on a command line); hand-started ones from
    # --key-file.  Without a key (hand-started agents, no --key-file) the run
    # is open to anyone on the bus.
    key = opts.key if opts.key is not None else (secrets.token_bytes(32) if opts.spawn else None)
    spec_bytes = encode_spec(spec)
    if key:
        spec_bytes += mac(key, spec_bytes)

    if opts.connect:
        conf = zenoh_config(mode="client", connect=opts.connect, config_file=opts.zenoh_config,
                            lease_ms=opts.lease_ms)
        agent_endpoints = list(opts.connect)
    else:
        listen = opts.listen or [f"tcp/127.0.0.1:{free_port()}"]
        conf = zenoh_config(mode="router", listen=listen, config_file=opts.zenoh_config)
        agent_endpoints = [ep.replace("0.0.0.0", "127.0.0.1").replace("[::]", "127.0.0.1")
                           for ep in listen]
    loop = asyncio.get_running_loop()
    core_cfg = CoreConfig(ready_timeout=opts.ready_timeout or 20.0 + 0.25 * n,
                          stall_timeout=opts.stall_timeout, give_up=opts.give_up)
    now_core = {"core": CoordinatorCore(n, core_cfg)}   # the planning in progress
    wake = asyncio.Event()
    session = await asyncio.to_thread(zenoh.open, conf)
    bus = None
    interrupted = []
    try:
        def emit(out) -> None:
            core = now_core["core"]
            for dest, msg in out:
                bus.send(COORD, dest, msg, core.epoch)
            wake.set()

        def on_query(query: zenoh.Query) -> None:
            query.reply(keys.config, spec_bytes)  # immutable bytes: safe off the loop

        # The token before the config: an agent that got the config then
        # asks whether the coordinator is there (agents.process).  The
        # handles are held for the whole run: the entities live while they do.
        held = [session.liveliness().declare_token(keys.coord_alive),
                session.declare_queryable(keys.config, on_query)]

        def on_alive(sample: zenoh.Sample) -> None:
            r = keys.robot_of_alive(str(sample.key_expr))
            if r is None:
                return
            up = sample.kind == zenoh.SampleKind.PUT
            def seen() -> None:
                m = mission.get("core")
                if m is not None:
                    if not up and not interrupted:   # (after Ctrl-C: the agents leave on it)
                        emit(m.on_failure(r, "token gone", mission_now()))
                else:
                    emit(now_core["core"].on_alive(r, up, time.monotonic()))
            try:
                loop.call_soon_threadsafe(seen)
            except RuntimeError:
                pass  # loop closed: shutting down

        def on_sigint() -> None:
            # Ctrl-C reaches the agents too, and their tokens go: a failure
            # that follows it is the interrupt's, not the swarm's.
            interrupted.append(True)
            wake.set()

        mission: dict = {}     # the executed mission, once it runs (coordinator.mission)

        def mission_now() -> float:
            return time.monotonic() - mission["t0"]

        def on_coord(sender: int, msg: object, epoch: int) -> None:
            m = mission.get("core")
            if isinstance(msg, MISSION_REPORTS):
                if m is not None and not interrupted:   # (after Ctrl-C: kept as it was)
                    if sender in m.dead:   # taken for lost: it must stop and leave
                        bus.send(COORD, sender, Exit("you were taken for lost"),
                                 now_core["core"].epoch)
                    else:
                        emit(m.on_message(sender, msg, mission_now()))
                return
            emit(now_core["core"].on_message(sender, msg, epoch, time.monotonic()))

        bus = ZenohBus(session, keys, Limits(n, g.size, key), loop)
        bus.attach(COORD, on_coord)
        held.append(session.liveliness().declare_subscriber(keys.alive_any, on_alive,
                                                            history=True))
        _on_sigint(loop, on_sigint, interrupted)
        progress = _Progress(opts.progress, n, g.size - n, max_iter)
        exited: set[int] = set()
        phases: dict = {}
        spawned = False
        counts = _Counts()
        try:
            while model is not None:
                core = now_core["core"]
                core.start(time.monotonic())
                if not spawned:
                    if procs is not None:
                        await procs.start(range(n), agent_endpoints, run, opts.zenoh_config,
                                          opts.lease_ms, key, grid=list(spec.grid),
                                          spec=spec_bytes)
                    spawned = True
                else:
                    emit([(ALL, Replan(core.epoch, model))])
                replan_sent = time.monotonic()
                t_begin = t_done = None
                while not core.finished:
                    wake.clear()
                    await _woken(wake, 0.1)
                    if interrupted:
                        raise KeyboardInterrupt
                    now = time.monotonic()
                    if choice.plans and core.phase == "hello" and now - replan_sent > 0.5:
                        # (a Replan may be lost, like any message: say it again
                        # until every robot has said hello)
                        replan_sent = now
                        emit([(ALL, Replan(core.epoch, model))])
                    if procs is not None:
                        for r, code in list(procs.exits.items()):
                            if r not in exited:
                                exited.add(r)
                                emit(core.on_exit(r, code, now))
                    emit(core.tick(now))
                    if t_begin is None and core.phase != "hello":
                        t_begin = time.perf_counter()
                        if opts.on_begin is not None:
                            opts.on_begin(dict(core.hello))
                    if t_done is None and core.done_k is not None:
                        t_done = time.perf_counter()
                    progress.update(core)
                if core.phase == "failed":
                    if interrupted:
                        raise KeyboardInterrupt
                    if not choice.plans:
                        raise SwarmError(core.failure)
                    # planning the other model failed: the plan in hand stands
                    phases["failed_model"] = f"{model}: {core.failure}"
                    break
                phases.setdefault("ready_s", round((t_begin or t0) - t0, 3))
                phases[f"{model}_auction_s"] = (round(t_done - t_begin, 3)
                                                if t_done and t_begin else None)
                # (the thread reads a copy: a finished core ignores what comes
                # in, but that is the core's rule, not this code's)
                done = _Finished(dict(core.reports), set(core.dead), list(core.recoveries))
                res, counts = await _off_the_loop(
                    functools.partial(_collect, gm, g, starts, cfg, max_iter, done, bus, choice,
                                      model, t0, counts), interrupted, wake)
                res.stats.update(run=run, pids=dict(core.hello))
                model = await _off_the_loop(functools.partial(choice.after, model, res),
                                            interrupted, wake)
                if model is not None:
                    # plan again, in the other model, with the robots still alive
                    now_core["core"] = CoordinatorCore(n, core_cfg, first_epoch=core.epoch + 1,
                                                       gone=frozenset(core.dead))
        finally:
            progress.close()
            loop.remove_signal_handler(signal.SIGINT)
            if not opts.execute or interrupted or now_core["core"].phase != "finished":
                bus.send(COORD, ALL, Exit("the coordinator is leaving"), now_core["core"].epoch)
        best = choice.best()
        runtime = time.perf_counter() - t0
        phases["total_s"] = round(runtime, 3)
        best.stats["phases"] = phases
        best.plan["metrics"]["runtime_s"] = round(runtime, 4)
        if opts.on_plan is not None:
            opts.on_plan(best)   # (its files are written before it is published and held)
        if opts.execute:
            _on_sigint(loop, on_sigint, interrupted)
            try:
                best.stats["execution"] = await _run_mission(
                    gm, starts, best, opts, mission, emit, wake, procs, exited, interrupted,
                    ZenohExchange(bus, lambda: now_core["core"].epoch) if opts.reauction
                    else None,
                    lambda r: bus.send(COORD, r, Exit("the mission is over for you"),
                                       now_core["core"].epoch))
            finally:
                loop.remove_signal_handler(signal.SIGINT)
                bus.send(COORD, ALL, Exit("the mission is over"), now_core["core"].epoch)
        if opts.ros2_domain is not None and not interrupted:
            await _publish_on_ros2(session, best.plan, opts, loop)
        return best
    finally:
        if procs is not None:
            await procs.stop()    # (before the hub goes: the agents leave on their Exit)
        if bus is not None:
            bus.close()
        session.close()


async def _run_mission(gm: GridMap, starts, best: PlanResult, opts: SwarmOptions,
                       mission: dict, emit, wake: asyncio.Event, procs, exited: set,
                       interrupted: list, exchange, dismiss) -> dict:
    """Every live robot drives its timed path; failures are handed over to
    the survivors as they come (coordinator.mission); the timeline goes to
    ``opts.out/timeline.csv`` as it grows.  Returns what plan.json's
    ``execution`` records."""
    from execution.live import LiveView
    from execution.timeline import FailuresWriter, TimelineWriter

    from .mission import MissionCore

    paths = {r["id"]: [tuple(x) for x in r["path"]] for r in best.plan["robots"]
             if r["alive"] and r["path"]}
    # (a mixed fleet drives tick paths on one clock of ticks)
    paths, pace, steps_per_s = mission_clock(paths, opts.speeds or (opts.speed,))
    core = MissionCore(gm.free, list(starts), paths, speed=steps_per_s, paces=pace,
                       delay_ms=opts.mission_delay_ms, exchange=exchange)
    out = Path(opts.out) if opts.out is not None else None
    timeline = TimelineWriter(out / "timeline.csv") if out else None
    failures = FailuresWriter(out / "failures.csv") if out else None
    live = LiveView(opts.progress, gm.name)
    mission["t0"] = time.monotonic() + opts.mission_delay_ms / 1000
    mission["core"] = core
    emit(core.start())
    for r in range(len(starts)):   # (robots lost while planning: they leave now)
        if r not in paths:
            dismiss(r)
    latencies = []
    written = 0   # failures written so far
    stopped_at = None   # Ctrl-C: the mission time it came (what was done is kept)
    try:
        while not core.finished and core.tracker.alive:
            wake.clear()
            await _woken(wake, 0.05)
            now = time.monotonic() - mission["t0"]
            if interrupted:
                stopped_at = max(0.0, now)   # (before the mission's start: at 0)
                break
            if procs is not None:
                for r, code in list(procs.exits.items()):
                    if r not in exited:
                        exited.add(r)
                        emit(core.on_failure(r, f"process exited ({code})", now))
            if core.pending:
                seen = min(t for t, _ in core.pending)
                try:
                    emit(core.replan(now, clock=lambda: time.monotonic() - mission["t0"]))
                except Exception as e:   # (a bug must not end the mission: the rest goes on)
                    core.pending = []
                    print(f"astc-swarm: re-planning after a loss failed ({type(e).__name__}: "
                          f"{e}); the survivors keep their paths", file=sys.stderr)
                latencies.append(round(time.monotonic() - mission["t0"] - seen, 4))
                for r in core.dead:
                    dismiss(r)
            emit(core.tick(now))
            rows = core.take_rows()
            wall = time.monotonic()
            if timeline:
                timeline.write(rows, wall)
                timeline.tick(wall)
                failures.write(core.tracker.failures[written:], wall)
                written = len(core.tracker.failures)
            live.update(core.tracker, now)
    finally:
        if exchange is not None:
            exchange.close()
        live.close()
        rows = core.take_rows()
        if timeline:
            timeline.write(rows, time.monotonic())
            timeline.close()
            failures.write(core.tracker.failures[written:], time.monotonic())
            failures.close()
    tr = core.tracker
    stop = ({"interrupted_s": round(stopped_at, 3), "completion_s": None}
            if stopped_at is not None else {})
    return {"timeline": "timeline.csv" if out else None,
            # (a mixed fleet: no one speed; robots[].speed has each, and
            # ``ticks_per_s`` the clock their paths were driven on)
            "speed": None if pace else opts.speed,
            **({"ticks_per_s": steps_per_s} if pace else {}),
            "completion_s": round(max((st.t_step for st in tr.robots.values() if st.alive),
                                      default=0.0), 3),
            "covered": tr.covered_count, "reachable": tr.reachable,
            "failures": [{"t": round(f.t, 3), "robot": f.robot, "kind": f.kind,
                          "may_be_in": [list(x) for x in f.may_be_in]}
                         for f in tr.failures],
            "replan_latency_s": latencies, "strategy": core.strategy,
            # who priced the lost robots' work: the survivors' bids, or the
            # coordinator itself (--handover)
            "handover": "auction" if exchange is not None else "coordinator",
            # each hand-over's re-auction: its rounds of bids, the bids that
            # came, and the bidders that missed a round (left out of the rest)
            "reauction": [{"rounds": rp.rounds, "bids": rp.bids, "silent": sorted(rp.silent)}
                          for rp in core.replanning],
            # each hand-over's membership: when its Members went out, who is in
            # it, and how long until every member had acknowledged it (null:
            # not all did, as one was lost before: the next one followed)
            "membership": [{"epoch": m.epoch, "t": round(m.t, 3), "alive": list(m.alive),
                            "agreed_s": (round(m.agreed_at - m.t, 3)
                                         if m.agreed_at is not None else None)}
                           for m in core.memberships],
            "margin_s": round(core.margin_used_s, 3),
            # cells a hand-over's last resort left, finding no timed way to them
            **({"unreached": [list(x) for x in core.unreached]} if core.unreached else {}),
            # each robot at the mission's end (robots[].alive keeps the plan's
            # meaning: false there means no path, and the plan is kept whole)
            "alive": [r in tr.robots and tr.robots[r].alive for r in range(len(starts))],
            "steps": [tr.robots[r].step if r in tr.robots else 0 for r in range(len(starts))],
            # interrupted (Ctrl-C): when, and no completion (the robots stopped
            # where they were; what they covered is in the timeline)
            **stop}


async def _publish_on_ros2(session: zenoh.Session, plan: dict, opts: SwarmOptions,
                           loop: asyncio.AbstractEventLoop) -> None:
    """The plan on the ROS 2 graph, as rmw_zenoh publishes (ros2.rmw_zenoh),
    kept there (transient local: a node that starts later gets it too) until
    Ctrl-C or SIGTERM, or for ``ros2_hold`` seconds."""
    from ros2.rmw_zenoh import PlanPublisher

    pub = await asyncio.to_thread(PlanPublisher, session, opts.ros2_domain)
    stop = asyncio.Event()
    try:
        topics = await asyncio.to_thread(pub.publish, plan)
        if opts.progress:
            print(f"ros2: {len(topics)} topics on domain {opts.ros2_domain} "
                  + ("until Ctrl-C" if opts.ros2_hold is None else f"for {opts.ros2_hold:g} s"),
                  file=sys.stderr)
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, stop.set)
        try:
            await _woken(stop, opts.ros2_hold)   # (None: no timeout)
        finally:
            for sig in (signal.SIGINT, signal.SIGTERM):
                loop.remove_signal_handler(sig)
    finally:
        await asyncio.to_thread(pub.close)


class _Progress:
    """A rich progress display: auctions, vertices assigned, agents."""

    def __init__(self, enabled: bool, n: int, to_assign: int, max_iter: int):
        self.p = None
        if not enabled:
            return
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.p = Progress(TextColumn("{task.description:<22}"), BarColumn(),
                          TextColumn("{task.completed:>6.0f}/{task.total:<6.0f}"),
                          TimeElapsedColumn(), transient=True)
        self.ready = self.p.add_task("agents ready", total=n)
        self.assign = self.p.add_task("vertices assigned", total=max(1, to_assign))
        self.auct = self.p.add_task("auctions (of maxIter)", total=max(1, max_iter))
        self.rep = self.p.add_task("agents asleep, reported", total=n)
        self.p.start()

    def update(self, core: CoordinatorCore) -> None:
        if self.p is None:
            return
        self.p.update(self.ready, completed=len(core.hello))
        assigned = sum(1 for a in core.log.values() if type(a) is Award and a.loser < 0)
        self.p.update(self.assign, completed=min(assigned, self.p.tasks[self.assign].total))
        self.p.update(self.auct, completed=min(core.auctions, self.p.tasks[self.auct].total))
        self.p.update(self.rep, completed=len(core.reports))

    def close(self) -> None:
        if self.p is not None:
            self.p.stop()
