"""Running rows: plan one row in one mode (in process or over Zenoh), check
it and turn it into a CSV record; progress lines."""
from __future__ import annotations

import sys
import time

from coordinator.plan import RunConfig
from stc.entries import walking_bound
from stc.grid import GridMap
from stc.metrics import reachable_cells

from .bounds import mega_bound, start_bound, target
from .paper import check_paper_lb
from .rows import MODE_CONFIG, MODES, Row, load, resolve

# Zenoh runs only the rows that fit this 2-core machine.
ZENOH_MAX_ROBOTS = 20
ZENOH_MAX_SIDE = 64

CSV_COLUMNS = (
    "section", "id", "group", "map", "rows", "cols", "free_cells", "reachable_cells",
    "pockets", "pocket_cells", "robots", "starts", "auctioneer", "mode", "transport",
    "lower_bound", "mega_bound", "start_bound", "target", "makespan", "ratio", "coverage_rate",
    "repeated_coverage", "bias_ratio", "auctions", "messages", "runtime_s", "wall_s",
    "check_ok", "changed_by_improve", "same_as_in_process", "error",
    "paper_lower_bound", "paper_makespan", "paper_rc", "paper_runtime_s",
    # issue 15: E (the longest walk from the nearest start to a free cell),
    # LB + E, makespan / (LB + E), and the model of the plan (start | travel)
    "walking_bound", "lb_plus_e", "ratio_lb_e", "model",
)


def _config(row: Row, mode: str, transport: str) -> RunConfig:
    return RunConfig(auctioneer=row.auctioneer, seed=row.start_seed, transport=transport,
                     **MODE_CONFIG[mode])


def plan_row(row: Row, mode: str, transport: str = "in-process"):
    """Plan one row as the bench does; returns (PlanResult, wall seconds)."""
    gm, starts, _ = resolve(row)
    cfg = _config(row, mode, transport)
    t0 = time.perf_counter()
    if transport == "in-process":
        from coordinator.planner import plan_in_process

        res = plan_in_process(gm, starts, cfg)
    else:
        import asyncio

        from coordinator.swarm import SwarmOptions, plan_over_zenoh

        res = asyncio.run(plan_over_zenoh(gm, starts, cfg, SwarmOptions()))
    return res, time.perf_counter() - t0


def _paths(plan: dict) -> list:
    return [r["path"] for r in plan["robots"]]


def run_row(row: Row, mode: str, transport: str = "in-process") -> tuple[dict, dict | None]:
    """Plan and check one row; returns (CSV record, plan or None on error)."""
    from stc.checker import check_plan

    try:
        gm, starts, starts_desc = resolve(row)
    except Exception as e:  # e.g. a map file that is not there: reported, not fatal
        rec = {c: "" for c in CSV_COLUMNS}
        rec.update(section=row.section, id=row.id, group=row.group, map=row.name,
                   robots=row.robots, mode=mode, transport=transport, check_ok=False,
                   error=f"{type(e).__name__}: {e}"[:300])
        return rec, None
    reach = reachable_cells(gm.free, starts)
    lb = float(reach.sum()) / len(starts)
    check_paper_lb(row, lb)
    e = walking_bound(gm.free, starts)
    mb = mega_bound(gm.free, starts)
    sb = start_bound(gm, starts).makespan if row.section == "table2" else ""
    rec = {c: "" for c in CSV_COLUMNS}
    rec.update(section=row.section, id=row.id, group=row.group, map=row.name, rows=gm.rows,
               cols=gm.cols, free_cells=int(gm.free.sum()), reachable_cells=int(reach.sum()),
               robots=len(starts), starts=starts_desc, auctioneer=row.auctioneer, mode=mode,
               transport=transport, lower_bound=round(lb, 6), mega_bound=mb, start_bound=sb,
               target=target(lb, mb),
               paper_lower_bound=row.paper.get("lower_bound", ""),
               paper_makespan=row.paper.get("makespan", ""),
               paper_rc=row.paper.get("repeated_coverage", ""),
               paper_runtime_s=row.paper.get("runtime_s", ""),
               walking_bound=e, lb_plus_e=round(lb + e, 6))
    try:
        res, wall = plan_row(row, mode, transport)
    except Exception as e:  # a failed row is reported, the bench goes on
        rec.update(check_ok=False, error=f"{type(e).__name__}: {e}"[:300])
        return rec, None
    m = res.plan["metrics"]
    chk = check_plan(res.plan)
    messages = m["messages"] if transport != "in-process" else res.stats.get("sent", 0)
    rec.update(pockets=len(res.pockets), pocket_cells=int(sum(res.pockets)),
               makespan=m["makespan"], ratio=round(m["makespan"] / lb, 6),
               coverage_rate=m["coverage_rate"], repeated_coverage=m["repeated_coverage"],
               bias_ratio=m["bias_ratio"], auctions=m["auctions"], messages=messages,
               runtime_s=m["runtime_s"], wall_s=round(wall, 4), check_ok=chk.ok,
               error="; ".join(chk.problems)[:300],
               ratio_lb_e=round(m["makespan"] / (lb + e), 6),
               model=res.plan["config"].get("model", "start"))
    if abs(m["lower_bound"] - lb) > 1e-4:
        rec["error"] = (rec["error"] + f"; plan LB {m['lower_bound']} != {lb:.6f}").strip("; ")
        rec["check_ok"] = False
    if m["makespan"] < e:  # some robot walks to the cell farthest from every start
        rec["error"] = (rec["error"] + f"; makespan under E = {e}").strip("; ")
        rec["check_ok"] = False
    # (the start bound holds for areas that hold their starts: not for travel)
    if sb != "" and m["makespan"] < sb and rec["model"] == "start":  # the bound or the plan is wrong
        rec["error"] = (rec["error"] + f"; makespan under the start bound {sb}").strip("; ")
        rec["check_ok"] = False
    return rec, res.plan


def zenoh_fits(row: Row, gm: GridMap | None = None) -> bool:
    gm = gm or load(row.map_spec, row.cell_size)
    n = row.robots or len(resolve(row)[1])
    return n <= ZENOH_MAX_ROBOTS and max(gm.rows, gm.cols) <= ZENOH_MAX_SIDE


class Progress:
    """Progress lines on stderr."""

    def __init__(self, enabled: bool = True, stream=None):
        self.enabled = enabled
        self.stream = stream or sys.stderr
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        if self.enabled:
            el = time.perf_counter() - self.t0
            print(f"[bench {int(el // 60)}:{el % 60:04.1f}] {msg}", file=self.stream, flush=True)


def run_rows(rows: list[Row], modes=MODES, transport: str = "in-process",
             progress: Progress | None = None) -> list[dict]:
    """Plan every row in every mode in process, and over Zenoh too when
    ``transport == "zenoh"`` (for the rows that fit); returns the CSV records."""
    progress = progress or Progress(False)
    records = []
    total = len(rows)
    for k, row in enumerate(rows, start=1):
        plans = {}
        for mode in modes:
            rec, plan = run_row(row, mode)
            plans[mode] = plan
            records.append(rec)
            progress(_row_line(k, total, rec))
        if "paper" in plans and "improved" in plans:
            imp = next(r for r in reversed(records) if r["mode"] == "improved")
            if plans["paper"] is not None and plans["improved"] is not None:
                imp["changed_by_improve"] = _paths(plans["paper"]) != _paths(plans["improved"])
        if transport == "zenoh" and plans.get(modes[0]) is not None and zenoh_fits(row):
            for mode in modes:
                rec, plan = run_row(row, mode, "zenoh")
                if plan is not None and plans.get(mode) is not None:
                    rec["same_as_in_process"] = _paths(plan) == _paths(plans[mode])
                records.append(rec)
                progress(_row_line(k, total, rec))
    return records


def _row_line(k: int, total: int, rec: dict) -> str:
    head = f"{rec['section']} {k}/{total} {rec['id']} {rec['mode']} {rec['transport']}:"
    if rec["makespan"] == "":
        return f"{head} FAILED {rec['error']}"
    ok = "ok" if rec["check_ok"] else f"CHECK FAILED {rec['error']}"
    lbe = (f", {rec['ratio_lb_e']:.3f} (LB + E), {rec['model']} model"
           if rec["section"] == "travel" else "")
    return (f"{head} makespan {rec['makespan']} ({rec['ratio']:.3f} LB{lbe}), "
            f"{rec['wall_s']:.2f} s, {ok}")
