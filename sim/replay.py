"""``python -m sim``: replay one simulated run from its seed and print what
happened.  The options are documented in ``python -m sim --help``."""
from __future__ import annotations

import argparse
import random
import sys
import time

from stc.errors import InputError

PROG = "python -m sim"
KILL_WINDOW = 0.5   # --kill's victims die at simulated moments in [0, KILL_WINDOW)

DESCRIPTION = """\
Replay one simulated run of the swarm and print what happened: every agent and
the coordinator's core in this process, a seeded scheduler, a fake clock and
injected faults.  The same options replay the same run exactly.

Times: every time below is SIMULATED, seconds on the simulation's fake clock
(nothing sleeps, so a run that takes 10 simulated seconds may take a fraction
of a second): --latency, --jitter, --lease, --time-limit, the moments of
--kill-at, --pause-at and of --kill's victims, and the printed time=.  So are
the coordinator's timeouts (ready 2 s, stall 1 s, pause retry 0.25 s, give up
60 s; everyone sees the clock every 0.05 s).  The only REAL time is the printed
wall=, what the replay took on this machine."""

EPILOG = """\
examples:
  python -m sim --map living-room --seed 17 --loss 0.1 --kill 1
  # tests/test_sim.py's @example (the view overflow of issue 14), exactly:
  python -m sim --map random:16x16:0.1:mega:2 --robots 6 --seed 287 --loss 0.05 \\
      --dup 0.1 --jitter 0.002 --kill-at 0.08339898551813114:2 --improve --wire

exit status: 0 the run finished, 1 it did not, 2 bad input."""


class _Parser(argparse.ArgumentParser):
    """A usage error is one line and exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        print(f"{PROG}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if v != v or v in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"not a finite number: {text!r}")
    return v


def _chance(text: str) -> float:
    v = _number(text)
    if not 0.0 <= v < 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1): {text!r}")
    return v


def _seconds(text: str) -> float:
    v = _number(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must not be negative: {text!r}")
    return v


def _positive_seconds(text: str) -> float:
    v = _seconds(text)
    if v == 0:
        raise argparse.ArgumentTypeError(f"must be positive: {text!r}")
    return v


def _count(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must not be negative: {text!r}")
    return v


def _robots(text: str) -> int:
    v = _count(text)
    if v < 1:
        raise argparse.ArgumentTypeError(f"need at least 1 robot: {text!r}")
    return v


def _kill_at(text: str) -> tuple[float, int]:
    parts = text.split(":")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected T:ROBOT, got {text!r}")
    return (_seconds(parts[0]), _count(parts[1]))


def _pause_at(text: str) -> tuple[float, float, int]:
    parts = text.split(":")
    if len(parts) != 3:
        raise argparse.ArgumentTypeError(f"expected T0:T1:ROBOT, got {text!r}")
    t0, t1 = _seconds(parts[0]), _seconds(parts[1])
    if t1 <= t0:
        raise argparse.ArgumentTypeError(f"the pause must end after it starts: {text!r}")
    return (t0, t1, _count(parts[2]))


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog=PROG, description=DESCRIPTION, epilog=EPILOG,
                 formatter_class=argparse.RawDescriptionHelpFormatter)
    m = ap.add_argument_group("the run")
    m.add_argument("--map", default="living-room", metavar="SPEC",
                   help="a built-in name, random[:RxC[:DENSITY[:mega|unit[:SEED]]]] or a map "
                        "file (default living-room)")
    m.add_argument("--robots", type=_robots, default=4, metavar="N",
                   help="robots, at random free cells in distinct mega cells drawn from --seed "
                        "(default 4)")
    m.add_argument("--seed", type=_count, default=0, metavar="S",
                   help="seeds everything: the starts, the scheduler (delays, losses, "
                        "duplicates) and --kill's moments and victims (default 0)")
    m.add_argument("--auctioneer", choices=("round-robin", "min-cost"), default="round-robin",
                   help="the paper's auctioneer policy (default round-robin)")
    m.add_argument("--improve", action="store_true",
                   help="run the improvement phase after the paper's auction (default: the "
                        "paper's A-STC alone)")
    m.add_argument("--concurrent", action="store_true",
                   help="auctions in rounds (agents.rounds), as the default mode plans; "
                        "without it one at a time, as the paper")
    m.add_argument("--wire", action="store_true",
                   help="pass every message through the codec (encode, then decode), as "
                        "tests/test_sim.py does; needed to replay its examples exactly")
    f = ap.add_argument_group("faults (every time is simulated seconds)")
    f.add_argument("--loss", type=_chance, default=0.0, metavar="P",
                   help="chance that a delivery is lost, in [0, 1) (default 0)")
    f.add_argument("--dup", type=_chance, default=0.0, metavar="P",
                   help="chance that a delivery arrives twice, in [0, 1) (default 0)")
    f.add_argument("--latency", type=_seconds, default=0.0005, metavar="S",
                   help="simulated one-way delay of every message (default 0.0005)")
    f.add_argument("--jitter", type=_seconds, default=0.0, metavar="S",
                   help="simulated extra delay, uniform in [0, S), so messages overtake each "
                        "other (default 0)")
    f.add_argument("--kill", type=_count, default=0, metavar="K",
                   help=f"kill K distinct robots at random simulated moments in [0, {KILL_WINDOW}) "
                        "(default 0)")
    f.add_argument("--kill-at", type=_kill_at, action="append", default=[], metavar="T:ROBOT",
                   help="kill ROBOT at simulated time T; repeatable (a failing test's kills)")
    f.add_argument("--pause-at", type=_pause_at, action="append", default=[],
                   metavar="T0:T1:ROBOT",
                   help="ROBOT stops reading at simulated T0 and at T1 reads what queued up; "
                        "repeatable")
    f.add_argument("--lease", type=_positive_seconds, default=1.0, metavar="S",
                   help="simulated: a paused robot's liveliness token goes this long after it "
                        "stops (default 1.0)")
    f.add_argument("--time-limit", type=_positive_seconds, default=600.0, metavar="S",
                   help="stop after this much simulated time (default 600)")
    return ap


def run(args) -> int:
    from coordinator.inprocess import make_agents
    from coordinator.plan import RunConfig, build_plan
    from protocol.codec import Limits
    from stc.checker import check_plan
    from stc.graph import build_graph
    from stc.maps import load_map, random_starts
    from stc.roots import assign_roots

    from .faults import Faults
    from .simulation import Simulation

    if args.kill > args.robots:
        raise InputError(f"--kill: {args.kill} robots to kill but only {args.robots} robots")
    for _, r in args.kill_at:
        if r >= args.robots:
            raise InputError(f"--kill-at: no robot {r} (robots are 0..{args.robots - 1})")
    for _, _, r in args.pause_at:
        if r >= args.robots:
            raise InputError(f"--pause-at: no robot {r} (robots are 0..{args.robots - 1})")
    t0 = time.perf_counter()
    rng = random.Random(args.seed)
    gm = load_map(args.map)
    starts = random_starts(gm, args.robots, args.seed)
    g = build_graph(gm.free)
    agents = make_agents(g, assign_roots(g, starts), auctioneer=args.auctioneer,
                         max_iter=int(0.375 * gm.free.sum()), shared_view=False,
                         improve=args.improve, concurrent=args.concurrent)
    kills = [(rng.uniform(0, KILL_WINDOW), r) for r in rng.sample(range(args.robots), args.kill)]
    faults = Faults(loss=args.loss, dup=args.dup, latency=args.latency, jitter=args.jitter,
                    kills=kills + list(args.kill_at), pauses=list(args.pause_at),
                    lease=args.lease)
    wire = Limits(args.robots, g.size) if args.wire else None
    res = Simulation(agents, faults, args.seed, wire=wire, time_limit=args.time_limit).run()
    wall = time.perf_counter() - t0
    print(f"finished={res.finished} dead={sorted(res.dead)} time={res.time:.3f}s (simulated) "
          f"reports={sorted(res.reports)} recoveries={res.recoveries} failure={res.failure}")
    if res.finished:
        alive = [r in res.reports for r in range(len(starts))]
        plan = build_plan(gm, g, starts, res.reports, alive, RunConfig(improve=args.improve, concurrent=args.concurrent), 0,
                          auctions=0, messages=0, runtime_s=0.0).plan
        chk = check_plan(plan)
        print(f"plan: makespan {plan['metrics']['makespan']}, coverage rate "
              f"{plan['metrics']['coverage_rate']:.3f}, check "
              + ("ok" if chk.ok else "FAILED: " + "; ".join(chk.problems)))
    print(f"wall={wall:.3f}s (real)")
    return 0 if res.finished else 1


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run(args)
    except InputError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
