"""The ``astc-swarm`` command line."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from stc.errors import InputError

EXIT_BAD_INPUT = 2


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        sub = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        where = f" ({sub})" if sub else ""
        print(f"astc-swarm: error: {message}{where}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _origin(text: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"bad origin {text!r} (expected X,Y in metres)")
    return (x, y)


def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}")
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be positive: {text!r}")
    return v


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}")
    if v < 0:
        raise argparse.ArgumentTypeError(f"must not be negative: {text!r}")
    return v


def _add_map_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--map", default="office",
                   help="built-in name (see `astc-swarm maps`), random[:RxC[:DENSITY[:mega|unit[:SEED]]]], "
                        "or a file: plain text, MovingAI .map or ROS map_server .yaml")
    p.add_argument("--cell-size", type=_positive_float, metavar="METRES",
                   help="the robot's coverage size D: resamples a ROS map; with --origin gives "
                        "any map a metric frame")
    p.add_argument("--origin", type=_origin, metavar="X,Y",
                   help="metres of the grid's lower-left corner (with --cell-size)")
    p.add_argument("--starts", nargs="+", metavar="R,C",
                   help="start cells (unit cells), or @FILE with 'r,c;r,c;...'")
    p.add_argument("--robots", "--agents", dest="robots", type=int, metavar="N",
                   help="number of robots at random free cells in distinct mega cells")
    p.add_argument("--seed", type=int, default=0, help="seed of the random starts (default 0)")


def _add_zenoh_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help="use an external Zenoh router at ENDPOINT (e.g. tcp/10.0.0.5:7447)")
    p.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="where the embedded hub listens (default tcp/127.0.0.1:<free port>)")
    p.add_argument("--zenoh-config", type=Path, metavar="FILE",
                   help="a Zenoh JSON5 config file (TLS, user/password, ...)")
    p.add_argument("--lease-ms", type=_nonneg_int, metavar="MS",
                   help="Zenoh lease of the agents' sessions")
    p.add_argument("--key-file", type=Path, metavar="FILE",
                   help="the run's message key (hex); `run` creates it if missing.  Local agents "
                        "get a fresh key anyway; agents started by hand need this file")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="astc-swarm", description="Multi-robot coverage planning with A-STC.")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="plan a coverage of a map")
    _add_map_args(run)
    run.add_argument("--in-process", action="store_true",
                     help="run every agent in this process (in-memory transport)")
    run.add_argument("--auctioneer", choices=("round-robin", "min-cost"), default="round-robin")
    run.add_argument("--max-iter", type=_nonneg_int, metavar="N",
                     help="auction budget (default 0.375 x reachable free cells)")
    run.add_argument("--out", type=Path, metavar="DIR", help="write plan.json and plan.png here")
    run.add_argument("--quiet", action="store_true", help="print nothing but errors")
    run.add_argument("--paper", action="store_true",
                     help="the paper's A-STC alone, without the improvement phase")
    run.add_argument("--animate", action="store_true",
                     help="also write plan.gif: the robots covering the map step by step")
    _add_zenoh_args(run)
    run.add_argument("--no-spawn", action="store_true",
                     help="do not start agents here: wait for `astc-swarm agent` processes")
    run.add_argument("--run-id", help="run id (default: made up); agents need it to join")

    ag = sub.add_parser("agent", help="run one robot's agent process (joins a coordinator's run)")
    ag.add_argument("--connect", action="append", required=True, metavar="ENDPOINT",
                    help="Zenoh endpoint of the hub, e.g. tcp/10.0.0.5:7447")
    ag.add_argument("--run", required=True, help="the run id")
    ag.add_argument("--robot", type=_nonneg_int, required=True, help="this robot's id")
    ag.add_argument("--zenoh-config", type=Path, metavar="FILE")
    ag.add_argument("--lease-ms", type=_nonneg_int, metavar="MS")
    ag.add_argument("--key-file", type=Path, metavar="FILE",
                    help="the run's message key, as given to the coordinator")

    sub.add_parser("maps", help="list the built-in maps")

    chk = sub.add_parser("check", help="check a plan.json from its paths alone")
    chk.add_argument("plan", type=Path)
    chk.add_argument("--quiet", action="store_true")

    bench = sub.add_parser("bench", help="reproduce the paper's experiments and plan the real "
                                         "maps: report.md, report.csv and PNG plots")
    bench.add_argument("--out", type=Path, required=True, metavar="DIR",
                       help="where report.md, report.csv and the plots go")
    bench.add_argument("--quick", action="store_true", help="a small subset (about a minute)")
    bench.add_argument("--transport", choices=("in-process", "zenoh"), default="in-process",
                       help="zenoh: also run the rows that fit the machine over Zenoh")
    bench.add_argument("--seeds", type=int, metavar="N",
                       help="seeds per Table 3 class (default 3; --quick: 1)")
    bench.add_argument("--jobs", type=int, metavar="N",
                       help="worker processes for the Fig. 7/8 sweeps (default 2; "
                            "the tables always run one at a time)")
    return ap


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

    from outputs.summary import print_summary

    from .plan import RunConfig

    gm, starts = _resolve(args)
    seed = args.seed if args.robots is not None else None
    transport = "in-process" if args.in_process else "zenoh"
    cfg = RunConfig(auctioneer=args.auctioneer, max_iter=args.max_iter, seed=seed,
                    transport=transport, improve=not args.paper)
    if args.zenoh_config is not None and not args.zenoh_config.is_file():
        raise InputError(f"{args.zenoh_config}: no such file")
    if args.in_process:
        from .planner import plan_in_process

        res = plan_in_process(gm, starts, cfg)
    else:
        import asyncio

        from .swarm import SwarmError, SwarmOptions, plan_over_zenoh

        opts = SwarmOptions(connect=args.connect, listen=args.listen,
                            zenoh_config=args.zenoh_config, spawn=not args.no_spawn,
                            run_id=args.run_id, lease_ms=args.lease_ms,
                            progress=not args.quiet,
                            key=_key(args.key_file, create=True) if args.key_file else None)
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
    key = _key(args.key_file, create=False) if args.key_file else None
    return agent_main(args.connect, args.run, args.robot,
                      str(args.zenoh_config) if args.zenoh_config else None, args.lease_ms, key)


def _key(path: Path, *, create: bool) -> bytes:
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
    from .bench import main_from_args

    return main_from_args(args)


COMMANDS = {"run": cmd_run, "maps": cmd_maps, "check": cmd_check, "agent": cmd_agent}
COMMANDS["bench"] = cmd_bench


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


if __name__ == "__main__":
    sys.exit(main())
