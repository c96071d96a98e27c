"""The ``astc-swarm`` commands: run, agent, maps, check and bench."""
from __future__ import annotations

import sys
from pathlib import Path

from stc.errors import InputError

from .parser import EXIT_BAD_INPUT, build_parser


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
    from rich.console import Console

    from coordinator.plan import RunConfig
    from outputs.summary import print_summary

    gm, starts = _resolve(args)
    seed = args.seed if args.robots is not None else None
    transport = "in-process" if args.in_process else "zenoh"
    cfg = RunConfig(auctioneer=args.auctioneer, max_iter=args.max_iter, seed=seed,
                    transport=transport, improve=not args.paper)
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise InputError(f"{args.zenoh_config}: no such file")
    if args.in_process:
        from coordinator.planner import plan_in_process

        res = plan_in_process(gm, starts, cfg)
    else:
        import asyncio

        from coordinator.swarm import SwarmError, SwarmOptions, plan_over_zenoh

        opts = SwarmOptions(connect=args.connect, listen=args.listen,
                            zenoh_config=args.zenoh_config, spawn=not args.no_spawn,
                            run_id=args.run_id, lease_ms=args.lease_ms,
                            progress=not args.quiet,
                            key=read_key(args.key_file, create=True) if args.key_file else None)
        if args.no_spawn and not args.quiet:
            print(f"waiting for {len(starts)} agents: astc-swarm agent --connect ENDPOINT "
                  f"--run {opts.run_id or '<run id>'} --robot I", file=sys.stderr)
        import zenoh

        try:
            res = asyncio.run(plan_over_zenoh(gm, starts, cfg, opts))
        except SwarmError as e:
            print(f"astc-swarm: swarm failed: {e}", file=sys.stderr)
            return 1
        except zenoh.ZError as e:
            where = " ".join(args.connect or args.listen or []) or "the embedded hub"
            raise InputError(f"zenoh: cannot open a session ({where}): "
                             f"{str(e).splitlines()[0] if str(e) else type(e).__name__}")
    plan = res.plan
    from stc.checker import check_plan

    chk = check_plan(plan)
    written = []
    if args.out is not None:
        from outputs.files import write_outputs

        written = write_outputs(plan, args.out, animate=args.animate)
    if not args.quiet:
        print_summary(plan, res.pockets, Console(), res.stats.get("recoveries"))
        if written:
            Console().print("wrote " + ", ".join(str(p) for p in written))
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
    res = check_plan(plan)
    if not args.quiet:
        m = res.metrics
        if res.ok:
            print(f"{args.plan}: ok: makespan {m['makespan']}, LB {m['lower_bound']:.2f}, "
                  f"Cr {m['coverage_rate']:.3f}, Rc {m['repeated_coverage']:.3f}, "
                  f"Br {m['bias_ratio']:.3f}")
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
        return 130
