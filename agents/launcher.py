"""A local agent host: imports the agent code once, then forks one process
per robot on request (``python -m agents.launcher``).

A new Python process spends ~0.15 s of CPU importing numpy, zenoh and the
planner; forking from a process that already has them costs milliseconds, so
60 robots start in well under a second on two cores.  The launcher opens no
Zenoh session and runs no thread, so forking it is safe; each child opens its
own session after the fork.

Protocol on stdin/stdout, one JSON object per line:
  in:  {"op": "prepare", "grid": "<hex of the map's rows, joined by newlines>",
        "run": "...", "spec": "<hex of the run config as the coordinator serves it>"}
       {"op": "spawn", "robot": 3, "connect": [...], "run": "...", "config": null, "lease_ms": null}
       {"op": "signal", "robot": 3, "signal": 9}
       {"op": "stop", "grace": 5.0}
  out: {"robot": 3, "pid": 1234}    {"robot": 3, "exit": 0}
When stdin closes (the coordinator is gone) it stops its agents the same way.
"""
from __future__ import annotations

import gc
import json
import os
import select
import signal
import sys
import time


def _say(obj: dict) -> None:
    """Tell the coordinator; once it is gone there is nobody to tell, but the
    agents must still be stopped, so a broken pipe is not an error here."""
    try:
        sys.stdout.write(json.dumps(obj) + "\n")
        sys.stdout.flush()
    except (BrokenPipeError, OSError):
        pass


def set_name(name: str) -> None:
    """The process's name as ``ps``, ``top`` and ``pgrep`` show it (Linux;
    at most 15 bytes), so each robot can be found (``pkill -x astc-agent-3``)."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(15, name.encode()[:15], 0, 0, 0)   # PR_SET_NAME
    except Exception:
        pass   # (elsewhere the name stays python's)


def child_exit(who: str, body) -> None:
    """Run a forked child's ``body`` and end the process with its exit code:
    a child must never return into its parent's code."""
    code = 1
    try:
        code = body()
    except BaseException as e:  # noqa: BLE001
        try:
            print(f"astc-swarm {who}: {type(e).__name__}: {e}", file=sys.stderr)
        except Exception:
            pass
    finally:
        try:
            sys.stderr.flush()
        except Exception:
            pass
        os._exit(code if isinstance(code, int) else 1)


def _agent(cmd: dict) -> int:
    set_name(f"astc-agent-{int(cmd['robot'])}")
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    devnull = os.open(os.devnull, os.O_RDWR)
    os.dup2(devnull, 0)
    os.dup2(2, 1)  # the launcher's stdout is its channel to the coordinator
    from agents.process import agent_main

    key = bytes.fromhex(cmd["key"]) if cmd.get("key") else None
    return agent_main(cmd["connect"], cmd["run"], int(cmd["robot"]), cmd.get("config"),
                      cmd.get("lease_ms"), key)


def _spawn(cmd: dict) -> int:
    from pathlib import Path

    from agents.process import client_config

    # (built here, once: every fork has it)
    client_config(cmd["connect"], Path(cmd["config"]) if cmd.get("config") else None,
                  cmd.get("lease_ms"))
    pid = os.fork()
    if pid:
        return pid
    child_exit(f"agent {cmd.get('robot')}", lambda: _agent(cmd))   # the child: one robot


def main_forked(cmd_fd: int, say_fd: int) -> int:
    """The launcher in a fork of its coordinator (coordinator.swarm): stdin
    from ``cmd_fd``, stdout to ``say_fd``, and, as a new Python would have
    it, none of the coordinator's signal handlers and no other file."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)   # (main's first step too, but sooner)
    signal.set_wakeup_fd(-1)
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGCHLD):
        signal.signal(sig, signal.SIG_DFL)
    os.dup2(cmd_fd, 0)
    os.dup2(say_fd, 1)
    # None of the coordinator's files, sockets or pipes (its loop's, another
    # run's launcher pipe, an embedding program's): a new Python would not
    # have them either, and the agents forked from here would hold them open.
    os.closerange(3, os.sysconf("SC_OPEN_MAX"))
    sys.stdin = open(0, closefd=False)
    sys.stdout = open(1, "w", closefd=False)
    return main()


def _reap(children: dict[int, int]) -> None:
    while children:
        try:
            pid, status = os.waitpid(-1, os.WNOHANG)
        except ChildProcessError:
            return
        if pid == 0:
            return
        robot = children.pop(pid, None)
        if robot is not None:
            _say({"robot": robot, "exit": os.waitstatus_to_exitcode(status)})


def _reap_until(children: dict[int, int], deadline: float) -> None:
    """Reap children as they exit until none is left or the deadline passes."""
    while children and time.monotonic() < deadline:
        _reap(children)
        time.sleep(0.02)


def _signal_all(children: dict[int, int], sig: int) -> None:
    for pid in list(children):
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass


def _stop(children: dict[int, int], grace: float) -> None:
    _reap_until(children, time.monotonic() + grace)
    _signal_all(children, signal.SIGTERM)
    _reap_until(children, time.monotonic() + 1.0)
    _signal_all(children, signal.SIGKILL)
    while children:
        try:
            pid, status = os.waitpid(-1, 0)
        except ChildProcessError:
            break
        robot = children.pop(pid, None)
        if robot is not None:
            _say({"robot": robot, "exit": os.waitstatus_to_exitcode(status)})


def main() -> int:
    # Ctrl-C reaches the whole process group; the coordinator decides when we stop.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    set_name("astc-launcher")
    import agents.process  # noqa: F401  (the preload: numpy, zenoh, the planner)

    children: dict[int, int] = {}
    robots: dict[int, int] = {}
    buf = b""
    fd = sys.stdin.fileno()
    while True:
        ready, _, _ = select.select([fd], [], [], 0.05)
        _reap(children)
        if not ready:
            continue
        chunk = os.read(fd, 65536)
        if not chunk:
            _stop(children, 2.0)
            return 0
        buf += chunk
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            if not line.strip():
                continue
            cmd = json.loads(line)
            op = cmd.get("op")
            if op == "prepare":
                # the run's map, so its STC graph and tables are built once,
                # here, and every fork has them (copy-on-write) instead of
                # building them again (~70 ms of CPU each on a 100x100 map)
                from agents.process import prepare

                prepare(bytes.fromhex(cmd["grid"]).decode().split("\n"), cmd.get("run"),
                        bytes.fromhex(cmd["spec"]) if cmd.get("spec") else None)
                # What is imported and built now stays as it is in every fork:
                # out of the collector's sight, so that a child's collections
                # do not write to (and copy) the pages they share.
                gc.freeze()
            elif op == "spawn":
                pid = _spawn(cmd)
                children[pid] = int(cmd["robot"])
                robots[int(cmd["robot"])] = pid
                _say({"robot": int(cmd["robot"]), "pid": pid})
            elif op == "signal":
                pid = robots.get(int(cmd["robot"]))
                if pid in children:
                    try:
                        os.kill(pid, int(cmd["signal"]))
                    except ProcessLookupError:
                        pass
            elif op == "stop":
                _stop(children, float(cmd.get("grace", 5.0)))
                _say({"stopped": True})
                return 0


if __name__ == "__main__":
    sys.exit(main())
