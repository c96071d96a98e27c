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
        print(f"{self.prog}: error: {message}", file=sys.stderr)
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

    sub.add_parser("maps", help="list the built-in maps")

    chk = sub.add_parser("check", help="check a plan.json from its paths alone")
    chk.add_argument("plan", type=Path)
    chk.add_argument("--quiet", action="store_true")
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

    from .plan import RunConfig, write_plan
    from .summary import print_summary

    gm, starts = _resolve(args)
    seed = args.seed if args.robots is not None else None
    cfg = RunConfig(auctioneer=args.auctioneer, max_iter=args.max_iter, seed=seed,
                    transport="in-process")
    from .planner import plan_in_process

    res = plan_in_process(gm, starts, cfg)
    plan = res.plan
    from stc.checker import check_plan

    chk = check_plan(plan)
    if args.out is not None:
        write_plan(plan, args.out)
        from .plot import render_plan

        render_plan(plan, args.out / "plan.png")
    if not args.quiet:
        print_summary(plan, res.pockets, Console())
        if args.out is not None:
            Console().print(f"wrote {args.out / 'plan.json'} and {args.out / 'plan.png'}")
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


COMMANDS = {"run": cmd_run, "maps": cmd_maps, "check": cmd_check}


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
