"""The ``astc-swarm`` commands: run, agent, maps, check and bench."""
from __future__ import annotations

import sys
from pathlib import Path

from stc.errors import InputError

from .parser import EXIT_BAD_INPUT, EXIT_INTERRUPTED, build_parser


def _resolve(args):
    from stc.maps import load_map, parse_starts, random_starts

    gm = load_map(args.map, cell_size=args.cell_size, origin=args.origin)
    if args.starts and args.robots is not None:
        raise InputError("give either --starts or --robots, not both")
    if args.starts:
        starts = parse_starts(args.starts, gm)
    elif args.robots is not None:
        starts = random_starts(gm, args.robots, args.seed)
    elif gm.default_starts:
        starts = list(gm.default_starts)
    else:
        raise InputError(f"map {gm.name!r} has no default starts: give --starts or --robots")
    return gm, starts


def cmd_run(args) -> int:
    from coordinator.plan import RunConfig
    from outputs.files import check_out_dir

    # Everything that can be checked is, before planning (which may take minutes).
    if args.out is not None:
        check_out_dir(args.out)
    elif args.animate:
        raise InputError("--animate: needs --out DIR (plan.gif is written there)")
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise InputError(f"--zenoh-config: {args.zenoh_config}: no such file")
    if args.ros2 and args.in_process:
        raise InputError("--ros2: needs the Zenoh transport (not --in-process)")
    if args.execute and args.in_process:
        raise InputError("--execute: needs the Zenoh transport (each robot its agent process)")
    if args.execute and args.out is None:
        raise InputError("--execute: needs --out DIR (timeline.csv is written there as the "
                         "mission runs)")
    if args.ros2_hold is not None and not args.ros2:
        raise InputError("--ros2-hold: only with --ros2")
    if args.ros_domain is not None and not args.ros2:
        raise InputError("--ros-domain: only with --ros2")
    if args.ros_domain is not None and args.ros_domain > 232:
        raise InputError(f"--ros-domain: {args.ros_domain}: ROS 2 domain ids are 0..232")
    if args.stuck_after is not None and not args.execute:
        raise InputError("--stuck-after: only with --execute")
    if args.handover is not None and not args.execute:
        raise InputError("--handover: only with --execute")
    if args.no_spawn and args.in_process:
        raise InputError("--no-spawn: waits for agent processes; not with --in-process")
    if args.speeds is not None and args.speed is not None:
        raise InputError("give either --speeds or --speed, not both")
    if args.return_home and args.execute:
        raise InputError("--return: not with --execute yet (the hand-overs after a failure "
                         "do not plan the way home); plan with --return, or execute without it")
    key = read_key(args.key_file, create=True) if args.key_file and not args.in_process else None
    gm, starts = _resolve(args)
    speeds = _run_speeds(args, len(starts))
    seed = args.seed if args.robots is not None else None
    transport = "in-process" if args.in_process else "zenoh"
    cfg = RunConfig(auctioneer=args.auctioneer, max_iter=args.max_iter, seed=seed,
                    transport=transport, improve=not args.paper,
                    concurrent=None if args.auctions is None else args.auctions == "concurrent",
                    travel="never" if args.paper else args.travel, speeds=speeds,
                    return_home=args.return_home)
    done = []

    def finish(res) -> None:
        """Check, write and summarise the plan (before a --ros2 run holds it)."""
        done.append(_finish_run(args, res))

    if args.in_process:
        from coordinator.planner import plan_in_process

        _in_process_faults()
        finish(plan_in_process(gm, starts, cfg))
    else:
        import asyncio

        import zenoh

        from coordinator.swarm import SwarmError, SwarmOptions, plan_over_zenoh

        opts = SwarmOptions(connect=args.connect, listen=args.listen,
                            zenoh_config=args.zenoh_config, spawn=not args.no_spawn,
                            run_id=args.run_id, lease_ms=args.lease_ms,
                            progress=not args.quiet, key=key,
                            ros2_domain=(args.ros_domain or 0) if args.ros2 else None,
                            ros2_hold=args.ros2_hold, on_plan=finish,
                            execute=args.execute, speed=speeds[0] if speeds else 1.0,
                            speeds=speeds if args.execute else None,
                            out=args.out,
                            stuck_after=args.stuck_after if args.stuck_after is not None else 5.0,
                            reauction=args.handover != "coordinator")
        if args.no_spawn and not args.quiet:
            print(f"waiting for {len(starts)} agents: astc-swarm agent --connect ENDPOINT "
                  f"--run {opts.run_id or '<run id>'} --robot I", file=sys.stderr)
        try:
            res = asyncio.run(plan_over_zenoh(gm, starts, cfg, opts))
        except SwarmError as e:
            print(f"astc-swarm: swarm failed: {e}", file=sys.stderr)
            return 1
        except zenoh.ZError as e:
            where = " ".join(args.connect or args.listen or []) or "the embedded hub"
            raise InputError(f"zenoh: cannot open a session ({where}): {zenoh_reason(e)}")
    if args.execute and "execution" in res.stats:
        code = _finish_mission(args, gm, starts, res)
        if res.stats["execution"].get("interrupted_s") is not None:
            return EXIT_INTERRUPTED   # (Ctrl-C mid-mission: what it did is written)
        return done[0] or code
    return done[0]


def zenoh_reason(e: Exception) -> str:
    """Zenoh's error, in one line, without the Rust source locations it cites
    (and the wrapper around a JSON5 message)."""
    import re

    text = str(e).splitlines()[0] if str(e) else type(e).__name__
    m = re.search(r'msg: "(.*?)", location', text)
    if m:
        text = m.group(1)
    return re.sub(r"\s+at /\S+\.rs:\d+\.?", "", text).strip()


def _in_process_faults() -> None:
    """ASTC_FAULTS is for agent processes (and the simulation): --in-process
    refuses a bad one as the other runs do, and says it ignores a good one."""
    from coordinator.plan import checked_faults

    if checked_faults():
        print("astc-swarm: ASTC_FAULTS is for runs over Zenoh; --in-process ignores it",
              file=sys.stderr)


# cells/s: 5 ms a cell, so the speed check (execution.check, 1.5 ms slack for
# the timeline's whole milliseconds) still fails a robot 1.5 times too fast
MAX_MISSION_SPEED = 200.0


def _run_speeds(args, n: int) -> tuple[float, ...] | None:
    """--speeds (one per robot) or --speed (all), checked; None: every robot at 1 cell/s.
    A mission (--execute) of a mixed fleet runs on a clock of ticks: its speeds
    must keep the slowest robot's ticks per cell small (stc.speeds.mission_paces)."""
    from stc.speeds import check_speeds, mission_paces, uniform

    if args.speed is not None:
        speeds = check_speeds((args.speed,) * n, n)
    else:
        speeds = check_speeds(args.speeds, n)
    if args.return_home and speeds is not None and not uniform(speeds):
        raise InputError("--return: the walks home are timed at one speed; give --speed V "
                         "or no speeds with --return")
    if args.execute and speeds is not None and max(speeds) > MAX_MISSION_SPEED:
        raise InputError(f"--execute: {max(speeds):g} cells/s is more than a mission can "
                         f"time ({MAX_MISSION_SPEED:g} at most: its timeline is in whole "
                         "milliseconds)")
    if args.execute and not uniform(speeds):
        mission_paces(speeds)
    return speeds


def _finish_mission(args, gm, starts, res) -> int:
    """After an executed mission: plan.json's ``execution``, coverage.png,
    mission.gif (--animate), and the timeline checked."""
    from execution.check import check_timeline, mission_speeds
    from execution.plots import plot_coverage, write_mission_gif
    from execution.timeline import read_failures, read_timeline
    from outputs.files import write_plan

    ex = res.stats["execution"]
    stopped = ex.get("interrupted_s")   # Ctrl-C: the robots stopped where they were
    out = args.out
    entries = read_timeline(out / "timeline.csv")
    fails = read_failures(out / "failures.csv")
    alive = {r["id"] for r in res.plan["robots"] if r["alive"] and r["path"]}
    # a robot close behind one that dies may bump into it before any re-plan
    # can reach it (the splices start a margin ahead): counted, not failed
    chk = check_timeline(entries, gm.free, {r: tuple(starts[r]) for r in alive}, fails,
                         tolerance=0.002, grace=float(ex.get("margin_s", 1.0))
                         + max(ex.get("replan_latency_s") or [0.0]),
                         speeds=mission_speeds(res.plan["robots"], ex),
                         complete=stopped is None)
    ex["check"] = "ok" if chk.ok else chk.problems[:5]
    ex["bumps"] = chk.metrics.get("bumps", 0)
    ex["cut_off"] = chk.metrics.get("cut_off", 0)
    res.plan["execution"] = ex
    write_plan(res.plan, out)
    from execution.mission import curve_of
    import numpy as np

    first: dict = {}
    for e in entries:
        first.setdefault((e.row, e.col), e.t)
    reach = int(ex["reachable"]) or 1
    plot_coverage(curve_of(np.sort(list(first.values())), reach), fails, out / "coverage.png",
                  title=gm.name)
    written = [out / "timeline.csv", out / "failures.csv", out / "coverage.png"]
    from ros2.bag import write_rosbag   # again, now with /robot_<i>/pose over mission time

    written.append(write_rosbag(res.plan, out, timeline=[(e.t, e.robot, e.row, e.col)
                                                         for e in entries]))
    if args.animate:
        write_mission_gif(entries, gm.free, len(starts), fails, out / "mission.gif",
                          name=gm.name)
        written.append(out / "mission.gif")
    if stopped is not None:   # (whatever --quiet says: the run did not do what was asked)
        print(f"astc-swarm: interrupted: the mission stopped at {stopped:.2f} s, "
              f"{ex['covered']}/{ex['reachable']} cells covered; wrote "
              + ", ".join(str(p) for p in [out / "plan.json", *written]), file=sys.stderr)
    elif not args.quiet:
        cut = (f" ({ex['cut_off']} cut off: where a lost robot may stand, or only behind one)"
               if ex.get("cut_off") else "")
        print(f"mission: {ex['covered']}/{ex['reachable']} cells covered{cut}, "
              f"{len(ex['failures'])} failure{'' if len(ex['failures']) == 1 else 's'} "
              f"(timeline check: {'ok' if chk.ok else 'FAILED'}), done at "
              f"{ex['completion_s']:.2f} s; wrote "
              + ", ".join(str(p) for p in written))
    if not chk.ok:
        for p in chk.problems:
            print(f"astc-swarm: timeline check failed: {p}", file=sys.stderr)
        return 1
    return 0


def _finish_run(args, res) -> int:
    plan = res.plan
    from stc.checker import check_plan

    chk = check_plan(plan)
    written = []
    if args.out is not None:
        from outputs.files import write_outputs

        try:
            written = write_outputs(plan, args.out, animate=args.animate)
        except OSError as e:
            raise InputError(f"--out: cannot write {e.filename or args.out}: "
                             f"{e.strerror or e}") from None
    if not args.quiet:
        from rich.console import Console

        from outputs.summary import print_summary

        print_summary(plan, res.pockets, Console(), res.stats.get("recoveries"))
        if written:
            # plain print: paths are the user's, never rich markup
            print("wrote " + ", ".join(str(p) for p in written))
        else:
            print("astc-swarm: nothing written (give --out DIR for plan.json and plan.png)",
                  file=sys.stderr)
    if not chk.ok:
        for p in chk.problems:
            print(f"astc-swarm: plan check failed: {p}", file=sys.stderr)
        return 1
    return 0


def cmd_maps(args) -> int:
    from rich.console import Console
    from rich.table import Table

    from stc.maps import builtin_info

    t = Table(title="built-in maps")
    for col in ("name", "size", "free cells", "robots", "description"):
        t.add_column(col)
    for info in builtin_info():
        t.add_row(info["name"], f"{info['rows']}x{info['cols']}", str(info["free_cells"]),
                  str(info["default_robots"]), info["description"])
    Console().print(t)
    return 0


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def plan_shape_problems(plan: dict) -> list[str]:
    """The fields ``check`` needs (plan-format.md), missing or of the wrong
    type, each named by its path in the plan (``map.grid``,
    ``robots[2].start``); the checker itself judges their content."""
    out = []

    def need(obj: dict, key: str, where: str, ok, what: str) -> None:
        if key not in obj:
            out.append(f"missing {where}")
        elif not ok(obj[key]):
            out.append(f"{where} is {json_type(obj[key])}, expected {what}")

    need(plan, "format", "format", lambda x: isinstance(x, str), "a string")
    need(plan, "map", "map", lambda x: isinstance(x, dict), "an object")
    if isinstance(plan.get("map"), dict):
        m = plan["map"]
        need(m, "rows", "map.rows", _is_int, "an integer")
        need(m, "cols", "map.cols", _is_int, "an integer")
        need(m, "grid", "map.grid",
             lambda x: isinstance(x, list) and all(isinstance(r, str) for r in x),
             "a list of strings")
    need(plan, "robots", "robots", lambda x: isinstance(x, list), "a list")
    for i, rob in enumerate(plan.get("robots") if isinstance(plan.get("robots"), list) else []):
        if not isinstance(rob, dict):
            out.append(f"robots[{i}] is {json_type(rob)}, expected an object")
            continue
        need(rob, "id", f"robots[{i}].id", _is_int, "an integer")
        need(rob, "start", f"robots[{i}].start",
             lambda x: isinstance(x, list) and len(x) == 2 and all(map(_is_int, x)),
             "[row, col]")
        need(rob, "path", f"robots[{i}].path", lambda x: isinstance(x, list), "a list")
    if "metrics" in plan and not isinstance(plan["metrics"], dict):
        out.append(f"metrics is {json_type(plan['metrics'])}, expected an object")
    return out


def json_type(x) -> str:
    """How JSON would call a value (for error messages)."""
    if x is None:
        return "null"
    if isinstance(x, bool):
        return "a boolean"
    if isinstance(x, (int, float)):
        return "a number"
    if isinstance(x, str):
        return "a string"
    if isinstance(x, list):
        return "a list"
    return "an object"


def cmd_check(args) -> int:
    import json

    from stc.checker import check_plan

    try:
        plan = json.loads(args.plan.read_text())
    except FileNotFoundError:
        raise InputError(f"{args.plan}: no such file")
    except json.JSONDecodeError as e:
        raise InputError(f"{args.plan}:{e.lineno}:{e.colno}: invalid JSON: {e.msg}")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{args.plan}: cannot read: {e}")
    if not isinstance(plan, dict):
        raise InputError(f"{args.plan}: not a plan (expected a JSON object)")
    shape = plan_shape_problems(plan)
    if shape:
        more = f" and {len(shape) - 3} more" if len(shape) > 3 else ""
        raise InputError(f"{args.plan}: not a complete plan: {'; '.join(shape[:3])}{more}")
    res = check_plan(plan)
    if not args.quiet:
        m = res.metrics
        if res.ok:
            timed = ""
            if any(r.get("speed", 1) != 1 for r in plan["robots"] if r.get("alive", True)):
                timed = f", mission time {m['mission_time_s']:.2f} s"
            print(f"{args.plan}: ok: makespan {m['makespan']}, LB {m['lower_bound']:.2f}, "
                  f"Cr {m['coverage_rate']:.3f}, Rc {m['repeated_coverage']:.3f}, "
                  f"Br {m['bias_ratio']:.3f}{timed}")
    for p in res.problems:
        print(f"{args.plan}: {p}", file=sys.stderr)
    return 0 if res.ok else 1


def cmd_agent(args) -> int:
    from agents.process import agent_main

    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise InputError(f"{args.zenoh_config}: no such file")
    try:
        from protocol.keys import check_run_id

        check_run_id(args.run)
    except ValueError as e:
        raise InputError(str(e))
    key = read_key(args.key_file, create=False) if args.key_file else None
    return agent_main(args.connect, args.run, args.robot,
                      str(args.zenoh_config) if args.zenoh_config else None, args.lease_ms, key)


def read_key(path: Path, *, create: bool) -> bytes:
    """A run key file: 64 hex digits.  ``run`` makes one (readable by its
    owner only) when the file does not exist yet."""
    import os
    import secrets

    if not path.exists():
        if not create:
            raise InputError(f"{path}: no such file")
        key = secrets.token_bytes(32)
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(key.hex() + "\n")
        return key
    try:
        text = path.read_text().strip()
        key = bytes.fromhex(text)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: not a key file (expected hex digits): {e}")
    if len(key) < 16:
        raise InputError(f"{path}: key too short ({len(key)} bytes, need at least 16)")
    return key


def cmd_bench(args) -> int:
    from bench.command import main_from_args

    return main_from_args(args)


COMMANDS = {"run": cmd_run, "maps": cmd_maps, "check": cmd_check, "agent": cmd_agent,
            "bench": cmd_bench}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except InputError as e:
        print(f"astc-swarm: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("astc-swarm: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
