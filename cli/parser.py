"""The ``astc-swarm`` command line: the parser (options, their types and
help), in one place so that the tests and the docs read the same thing."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130   # (128 + SIGINT, as a shell reports it)


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line and exit code 2."""

    def error(self, message: str):  # type: ignore[override]
        sub = self.prog.split(" ", 1)[1] if " " in self.prog else ""
        where = f" ({sub})" if sub else ""
        print(f"astc-swarm: error: {message}{where}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def package_version() -> str:
    """The installed package's version (its metadata, so it is the one pip
    installed); a source tree that was never installed has none."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("astc-swarm")
    except PackageNotFoundError:
        return "unknown (not installed)"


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


def _positive_finite(text: str) -> float:
    v = _positive_float(text)
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return v


def _speeds(text: str) -> tuple[float, ...]:
    out = []
    for part in text.split(","):
        try:
            v = float(part)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {part.strip()!r} in {text!r}")
        if not 0 < v < float("inf"):
            raise argparse.ArgumentTypeError(f"must be positive: {part.strip()!r} in {text!r}")
        out.append(v)
    return tuple(out)


def _lease_ms(text: str) -> int:
    v = _nonneg_int(text)
    if v < 500:
        raise argparse.ArgumentTypeError(f"{text!r}: a lease under 500 ms drops sessions that "
                                         "are only busy (at least 500)")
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
    p.add_argument("--cell-size", type=_positive_finite, metavar="METRES",
                   help="the robot's coverage size D: resamples a ROS map; gives any map a "
                        "metric frame (its lower-left corner at --origin, default 0,0)")
    p.add_argument("--origin", type=_origin, metavar="X,Y",
                   help="metres of the grid's lower-left corner (with --cell-size; default 0,0)")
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
    p.add_argument("--lease-ms", type=_lease_ms, metavar="MS",
                   help="Zenoh lease of the agents' sessions: a robot silent this long is "
                        "taken for lost (default Zenoh's, 10000; at least 500)")
    p.add_argument("--key-file", type=Path, metavar="FILE",
                   help="the run's message key (hex); `run` creates it if missing.  Local agents "
                        "get a fresh key anyway; agents started by hand need this file")


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="astc-swarm", description="Multi-robot coverage planning with A-STC.")
    ap.add_argument("--version", action="version", version=f"astc-swarm {package_version()}")
    sub = ap.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="plan a coverage of a map")
    _add_map_args(run)
    run.add_argument("--in-process", action="store_true",
                     help="run every agent in this process (in-memory transport)")
    run.add_argument("--auctioneer", choices=("round-robin", "min-cost"), default="round-robin")
    run.add_argument("--max-iter", type=_nonneg_int, metavar="N",
                     help="auction budget (default 0.375 x reachable free cells)")
    run.add_argument("--out", type=Path, metavar="DIR",
                     help="write plan.json and plan.png here (without it nothing is written)")
    run.add_argument("--quiet", action="store_true", help="print nothing but errors")
    run.add_argument("--paper", action="store_true",
                     help="the paper's A-STC alone, without the improvement phase")
    run.add_argument("--animate", action="store_true",
                     help="also write plan.gif into --out: the robots covering the map step by "
                          "step")
    run.add_argument("--auctions", choices=("concurrent", "sequential"),
                     help="concurrent: auctions in rounds, many at once (the default with "
                          "the improvement phase); sequential: one at a time, as the paper (the "
                          "default with --paper; a fleet under 18 robots plans its travel "
                          "model both ways by default, and keeps the better plan)")
                     # (coordinator.plan.TRAVEL_ROUNDS_MIN: tested)
    run.add_argument("--travel", choices=("auto", "never", "always"), default="auto",
                     help="may robots walk to areas away from their starts? auto (default): the "
                          "best plan of both models when travel may pay (a fleet under 18 "
                          "robots: whenever there is travel); --paper implies never")
    run.add_argument("--speeds", type=_speeds, metavar="V0,V1,...",
                     help="each robot's speed in cells per second, one per robot (a mixed "
                          "fleet: costs, bids and the mission time are times, so a fast robot "
                          "takes more area)")
    run.add_argument("--return", dest="return_home", action="store_true",
                     help="every robot walks back to its start after its tour (timed, "
                          "collision-free); the makespan counts the way home")
    run.add_argument("--ros2", action="store_true",
                     help="publish /map and every /robot_<i>/plan on the ROS 2 graph over the "
                          "run's Zenoh session, as rmw_zenoh does, and keep them there (transient "
                          "local) until Ctrl-C or --ros2-hold")
    run.add_argument("--ros-domain", type=_nonneg_int, metavar="N",
                     help="the ROS 2 domain id for --ros2 (default 0)")
    run.add_argument("--ros2-hold", type=_positive_float, metavar="SECONDS",
                     help="with --ros2: stop publishing after this long (default: at Ctrl-C)")
    run.add_argument("--execute", action="store_true",
                     help="then drive the plan: each agent moves its (simulated) robot along "
                          "its path, a robot that fails is replaced by the others; writes "
                          "timeline.csv as it goes, coverage.png and plan.json's execution "
                          "(needs --out; with --animate, mission.gif)")
    run.add_argument("--speed", type=_positive_finite, metavar="CELLS_PER_S",
                     help="every robot's speed, planned and on the mission (default 1 cell "
                          "per second)")
    run.add_argument("--stuck-after", type=_positive_float, metavar="SECONDS",
                     help="on the mission, a robot this late for its next cell is taken as "
                          "stuck and replaced (default 5)")
    run.add_argument("--handover", choices=("auction", "coordinator"),
                     help="on the mission, a lost robot's work goes to the survivors by a "
                          "re-auction: the nearest bid their travel costs to it from their own "
                          "processes (auction, the default); or the coordinator prices it "
                          "itself, weighing 24 survivors where the auction calls 8 (plans "
                          "that may differ a little)")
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
    ag.add_argument("--lease-ms", type=_lease_ms, metavar="MS")
    ag.add_argument("--key-file", type=Path, metavar="FILE",
                    help="the run's message key, as given to the coordinator")

    sub.add_parser("maps", help="list the built-in maps")

    chk = sub.add_parser("check", help="check a plan.json from its paths alone")
    chk.add_argument("plan", type=Path)
    chk.add_argument("--quiet", action="store_true")

    bench = sub.add_parser("bench", help="reproduce the paper's experiments and plan the real "
                                         "maps: report.md, report.csv and PNG plots")
    bench.add_argument("--out", type=Path, default=Path("out/bench"), metavar="DIR",
                       help="where report.md, report.csv and the plots go (default out/bench; "
                            "docs/bench to refresh the docs)")
    bench.add_argument("--maps", type=Path, metavar="DIR",
                       help="the shared benchmark maps (default: $ASTC_BENCHMARKS, else "
                            "../shared/benchmarks beside the source tree)")
    bench.add_argument("--quick", action="store_true",
                       help="a small subset (about a minute on the 2-core development machine)")
    bench.add_argument("--transport", choices=("in-process", "zenoh"), default="in-process",
                       help="zenoh: also run the rows that fit the machine over Zenoh")
    bench.add_argument("--seeds", type=int, metavar="N",
                       help="seeds per Table 3 class (default 3; --quick: 1)")
    bench.add_argument("--jobs", type=int, metavar="N",
                       help="worker processes for the Fig. 7/8 sweeps (default 2; "
                            "the tables always run one at a time)")
    return ap
