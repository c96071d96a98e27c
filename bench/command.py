"""``astc-swarm bench``: the command's arguments turned into a run."""
from __future__ import annotations

import os
import sys

from outputs.files import check_out_dir
from stc.errors import InputError

from .paper import BenchError
from .rows import DEFAULT, MODES, QUICK_REAL, benchmarks_dir
from .runner import Progress
from .suite import default_suite, run_bench


def command_line(args) -> str:
    parts = ["astc-swarm", "bench", "--out", str(args.out)]
    if getattr(args, "maps", None) is not None:
        parts += ["--maps", str(args.maps)]
    if args.quick:
        parts.append("--quick")
    if args.transport != "in-process":
        parts += ["--transport", args.transport]
    if args.seeds is not None:
        parts += ["--seeds", str(args.seeds)]
    if getattr(args, "jobs", None) is not None:
        parts += ["--jobs", str(args.jobs)]
    return " ".join(parts)


def main_from_args(args) -> int:
    """Run the bench for parsed ``astc-swarm bench`` arguments; bad input
    raises InputError (one line, exit code 2) before anything runs."""
    if args.seeds is not None and args.seeds < 1:
        raise InputError("--seeds: need at least 1")
    jobs = args.jobs if getattr(args, "jobs", None) is not None else min(2, os.cpu_count() or 1)
    if jobs < 1:
        raise InputError("--jobs: need at least 1")
    maps = benchmarks_dir(getattr(args, "maps", None), QUICK_REAL if args.quick else None)
    check_out_dir(args.out)
    progress = Progress(True)
    suite = default_suite(maps, args.quick, args.seeds)
    plans = sum(len(suite.modes_of(r)) for r in suite.rows)
    progress(f"{len(suite.rows)} rows ({len(suite.travel)} of issue 15's in the default mode), "
             f"{plans} plans in the modes {', '.join(MODES + (DEFAULT,))}"
             + (" (+ Zenoh where they fit)" if args.transport == "zenoh" else "")
             + f", then the sweeps; maps from {maps}; writing to {args.out}")
    try:
        res = run_bench(args.out, suite, transport=args.transport, jobs=jobs,
                        command=command_line(args), progress=progress)
    except BenchError as e:
        print(f"astc-swarm: bench: {e}", file=sys.stderr)
        return 1
    progress(f"done in {res.wall_s:.1f} s" + ("" if res.ok else ": some plans FAILED (see report.md)"))
    return 0 if res.ok else 1
