"""The terminal summary of a plan (a rich table).

Map names and paths come from the user (``random:64x64:0.1:mega:3`` holds
rich's ``:mega:`` emoji code, a file may be named ``[red].map``), so they go
to rich as ``Text``, which rich prints as it is: no markup, no emoji codes.
"""
from __future__ import annotations

from rich.console import Console
from rich.table import Table
from rich.text import Text


def summary_rows(plan: dict) -> list[tuple[str, str]]:
    m = plan["metrics"]
    robots = plan["robots"]
    alive = sum(1 for r in robots if r["alive"])
    free = sum(row.count(".") for row in plan["map"]["grid"])
    lb = m["lower_bound"]
    return [
        ("robots", str(alive) if alive == len(robots) else f"{alive} of {len(robots)} alive"),
        ("free cells", str(free)),
        ("lower bound (LB)", f"{lb:.2f}"),
        ("makespan", str(m["makespan"])),
        ("makespan / LB", f"{m['makespan'] / lb:.3f}" if lb else "-"),
        ("coverage rate Cr", f"{m['coverage_rate']:.3f}"),
        ("repeated coverage Rc", f"{m['repeated_coverage']:.3f}"),
        ("bias ratio Br", f"{m['bias_ratio']:.3f}"),
        ("auctions", str(m["auctions"])),
        ("messages", str(m["messages"])),
        ("time (s)", f"{m['runtime_s']:.3f}"),
        *_speed_rows(plan),
    ]


def _speed_rows(plan: dict) -> list[tuple[str, str]]:
    """A mixed fleet (issue 16): the speeds, the mission time and its ratio
    to the speed-weighted LB (reachable free cells / the live robots' total
    speed); nothing when every robot has speed 1."""
    robots = [r for r in plan["robots"] if r["alive"]]
    speeds = [float(r.get("speed", 1)) for r in robots]
    if all(v == 1 for v in speeds) or "mission_time_s" not in plan["metrics"]:
        return []
    m = plan["metrics"]
    counts: dict[float, int] = {}
    for v in speeds:
        counts[v] = counts.get(v, 0) + 1
    lb = m["lower_bound"] * len(robots) / sum(speeds)
    mt = m["mission_time_s"]
    return [
        ("speeds (cells/s)", ", ".join(f"{v:g} x{k}" for v, k in sorted(counts.items()))),
        ("speed-weighted LB (s)", f"{lb:.2f}"),
        ("mission time (s)", f"{mt:.2f}"),
        ("mission time / LB", f"{mt / lb:.3f}" if lb else "-"),
    ]


def summary_table(plan: dict) -> Table:
    mp, cfg = plan["map"], plan["config"]
    title = f"{mp['name']} {mp['rows']}x{mp['cols']}, {cfg['transport']}, {cfg['auctioneer']}"
    # wide enough for the title on one line (rich wraps it at the table's width)
    t = Table(title=Text(title), show_header=False, min_width=len(title) + 2)
    t.add_column("metric")
    t.add_column("value", justify="right")
    for k, v in summary_rows(plan):
        t.add_row(k, v)
    return t


def print_summary(plan: dict, pockets: list[int], console: Console | None = None,
                  recoveries: list | None = None) -> None:
    console = console or Console()
    console.print(summary_table(plan))
    dead = [r["id"] for r in plan["robots"] if not r["alive"]]
    if dead:
        why = "; ".join(w for _, w in recoveries or [])
        console.print(Text(f"note: robot{'s' if len(dead) > 1 else ''} "
                           f"{', '.join(map(str, dead))} dropped out{f' ({why})' if why else ''}; "
                           "the others covered its area"))
    if pockets:
        console.print(Text(f"note: {sum(pockets)} free cells in {len(pockets)} area(s) no robot "
                           f"can reach (largest {pockets[0]}); they are not part of the plan"))
