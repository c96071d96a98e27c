"""Writing the bench's report: report.md, report.csv and the sweeps' CSVs."""
from __future__ import annotations

import csv
import io
import math
import os
import platform
import statistics
from collections import defaultdict
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .plots import write_plots
from .rows import DEFAULT, MODES, REAL_RANDOM_SEED, TABLE2_START_SEED
from .runner import CSV_COLUMNS, ZENOH_MAX_ROBOTS, ZENOH_MAX_SIDE
from .summary import (
    DOCKED_FACTOR,
    MAZE_MEDIAN,
    MAZE_WORST,
    above,
    by,
    fig7_stats,
    mean,
    ok_mark,
    runtime_side_by_side,
    table2_default,
    table3_summary,
    targets,
    travel_classes,
    travel_targets,
)
from .sweeps import FIG_START_SEED0

if TYPE_CHECKING:
    from .suite import Suite
    from .sweeps import Sweeps


def num(x, fmt="{:.3f}") -> str:
    if x == "" or x is None:
        return "-"
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return fmt.format(x)


def md_table(head: list[str], body: list[list[str]]) -> str:
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in body]
    return "\n".join(lines)


def write_csv(path: Path, records: list[dict], columns=None) -> None:
    columns = list(columns or (records[0].keys() if records else CSV_COLUMNS))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in records:
        w.writerow(r)
    path.write_text(buf.getvalue())


def machine_info() -> dict:
    info = {"nproc": os.cpu_count(), "python": platform.python_version(),
            "platform": platform.platform(), "cpu": platform.processor() or "?"}
    try:
        info["nproc"] = len(os.sched_getaffinity(0))
    except AttributeError:
        pass
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                info["cpu"] = line.split(":", 1)[1].strip()
                break
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                info["memory"] = f"{int(line.split()[1]) / 2**20:.1f} GiB"
                break
    except OSError:
        pass
    return info


COLUMN_NOTES = """\
- **LB** (lower bound, the paper's section 4): reachable free unit cells / robots, in time
  steps (one step = one cell at velocity D; the paper's "(s)"). *paper LB* is the paper's
  printed figure; ours must agree with it to its 4 printed digits (checked: the bench stops
  otherwise).
- **makespan**: the longest robot path, in cells (`len(path)`, the start cell included, as in
  the paper: 200 for 2 robots on a free 20x20). **ratio** = makespan / LB.
- **Rc** (repeated coverage, Eq. 17), **Cr** (coverage rate, Eq. 16: 1.000 = complete), **Br**
  (bias ratio of the estimated makespan, Eq. 15).
- **start bound** (Table 2): no plan whose robots own disjoint connected areas holding their
  starts (the paper's A-STC included) has a smaller makespan from these starts
  (`stc.bounds`): where one or two vertices cut a part of the map off, the part and the cut
  can only be covered by the robots starting in the part and the cut vertices' owners.
  Where it is above the paper's makespan, the paper's figure is out of reach on our map and
  starts.
- **mega bound** = 4 ceil(M / n), M = mega cells (2x2 blocks) holding a reachable free cell; on
  maps whose mega cells are wholly free or wholly blocked (Table 3) no STC plan does better.
  **target** = max(1.05 LB, mega bound) (issue 6); **pass** = every seed of the class is at or
  under its target.
- **runtime**: the planner's own time (`metrics.runtime_s`: graph, auction, improvement if on,
  paths), map loading and checking excluded; over Zenoh it is end to end, agent processes
  started included. **wall**: the bench's time around the planning call.
- **messages**: messages sent on the bus (in-process: the in-memory bus; Zenoh: puts of the
  coordinator and all agents).
- **check**: `stc.checker.check_plan` (complete, valid moves, no collisions, disjoint connected
  trees) passed and the plan's LB is ours.
- **modes**: *paper* = `RunConfig(improve=False)`, the paper's A-STC alone; *improved* =
  `RunConfig(improve=True)` (issue 6's improvement phase). *changed* = the improved plan's paths
  differ from the paper mode's.
- **pockets**: free areas no robot can reach (count and cells): reported, not covered, not failed.
- **default mode** (issue 15): `RunConfig(improve=True)`, the command line's default: the
  improvement phase, and robots may travel to areas away from their starts when that pays
  (`travel="auto"`: the better plan of the start and travel models; *model* says which).
  *paper* and *improved* keep every area holding its start (`travel="never"`), as before.
- **E** (issue 15): the longest walk, over reachable free cells, from the nearest start: some
  robot must walk there, so no plan's makespan is below E + 1 cells. **LB + E** is the yardstick
  of issue 15's targets (**ratio** there = makespan / (LB + E))."""


def loadavg() -> float | None:
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def write_report(out: Path, records: list[dict], fig7: list[dict], fig8: list[dict], *,
                 command: str, wall_s: float, transport: str, suite: Suite,
                 load: tuple[float | None, float | None] = (None, None),
                 starts: list[dict] = ()) -> list[Path]:
    out = Path(out)
    files = []
    write_csv(out / "report.csv", records, CSV_COLUMNS)
    files.append(out / "report.csv")
    if starts:
        write_csv(out / "table2_starts.csv", starts)
        files.append(out / "table2_starts.csv")
    if fig7:
        write_csv(out / "fig7.csv", fig7)
        files.append(out / "fig7.csv")
    if fig8:
        write_csv(out / "fig8.csv", fig8)
        files.append(out / "fig8.csv")
    pngs = write_plots(out, records, fig7, fig8)
    files += pngs

    mi = machine_info()
    t3 = table3_summary(records)
    md = ["# astc-swarm bench report", "",
          f"Made by: `{command}`", "",
          f"- date: {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}",
          f"- machine: {mi['nproc']} CPUs ({mi['cpu']}), {mi.get('memory', '?')}, {mi['platform']}",
          f"- python {mi['python']}, numpy {np.__version__}",
          "- transport: in-process" + (" and Zenoh (rows with <= 20 robots on <= 64x64)"
                                       if transport == "zenoh" else ""),
          f"- bench wall time: {wall_s:.1f} s; 1-minute load average {num(load[0], '{:.1f}')} "
          f"at the start, {num(load[1], '{:.1f}')} at the end (runtimes are wall-clock times "
          "on a shared machine: a load above the CPU count inflates them)", ""]
    bad = [r for r in records if r["check_ok"] is not True]
    md += ["**All plans complete and valid.**" if not bad else
           f"**{len(bad)} plan(s) FAILED**: " + "; ".join(f"{r['id']} {r['mode']} {r['transport']}: "
                                                         f"{r['error']}" for r in bad[:10]), ""]
    imp = [r for r in records if r["mode"] == "improved" and r["transport"] == "in-process"]
    if imp:
        changed = sum(r["changed_by_improve"] is True for r in imp)
        md += [f"Improvement phase: `improve=True` changed the plan of {changed} of {len(imp)} rows"
               + (" (it has not landed yet, or it finds nothing to improve: both modes are equal)."
                  if changed == 0 else "."), ""]
    md += ["## Columns", "", COLUMN_NOTES, ""]

    measured = targets(records, t3)
    if measured:
        md += ["## Issue 6 targets (improved mode)", "",
               md_table(["target", "measured", ""], [list(t) for t in measured]), ""]
    measured15 = travel_targets(records, starts, suite.table2)
    if measured15:
        md += ["## Issue 15 targets (default mode)", "",
               "Measured in the default mode (travel when it pays); the figures are in the "
               "section *Travel* below.", "",
               md_table(["target", "measured", ""], [list(t) for t in measured15]), ""]

    t2 = by(records, section="table2", transport="in-process")
    if t2:
        md += ["## Table 2: the paper's environments", "",
               "Built-in maps with the paper's free-cell counts; the robot with the minimum "
               "estimated cost is auctioneer (as in the paper). Starts: the map's default starts "
               f"for its default robot count, otherwise `random_starts(map, n, seed={TABLE2_START_SEED})`.",
               ""]
        body = []
        for row in suite.table2:
            p = next((r for r in t2 if r["id"] == row.id and r["mode"] == "paper"), None)
            i = next((r for r in t2 if r["id"] == row.id and r["mode"] == "improved"), None)
            if p is None and i is None:
                continue
            a = p or i
            body.append([a["map"], a["id"].split("/")[0], a["robots"], a["starts"],
                         num(a["paper_lower_bound"], "{:.4g}"), num(a["lower_bound"], "{:.2f}"),
                         num(a["start_bound"], "{}"), num(a["paper_makespan"], "{:.0f}"), num(a["paper_rc"], "{:.4f}"),
                         *_mode_cells(p, t2_cols=True), *_mode_cells(i, t2_cols=True),
                         "yes" if i and i["changed_by_improve"] is True else ""])
        md += [md_table(["environment", "map", "robots", "starts", "paper LB", "LB",
                          "start bound", "paper makespan", "paper Rc",
                          "paper-mode makespan", "ratio", "Rc", "Br", "runtime s", "msgs",
                          "improved makespan", "ratio", "Rc", "Br", "runtime s", "msgs",
                          "changed"], body), ""]
        md += [_t2_summary(t2), ""]
        if starts:
            md += _t2_starts_section(starts, suite)

    if t3:
        md += ["## Table 3: random maps with mega-cell obstacles", "",
               "Maps `random:ROWSxCOLS:BLOCKED:mega:SEED` (whole 2x2 blocks, free space connected), "
               "starts `random_starts(map, n, SEED)`, seeds 0..S-1; each robot is auctioneer in "
               "turn (as in the paper). Means over the seeds; *worst* = the seed with the "
               "highest ratio.", ""]
        body = []
        groups = list(dict.fromkeys(s["group"] for s in t3))
        for g in groups:
            p = next((s for s in t3 if s["group"] == g and s["mode"] == "paper"), None)
            i = next((s for s in t3 if s["group"] == g and s["mode"] == "improved"), None)
            a = p or i
            body.append([a["map"], a["robots"], a["seeds"], num(a["paper_lower_bound"], "{:.4g}"),
                         num(a["lower_bound"], "{:.2f}"), a["mega_bound"], num(a["target"], "{:.1f}"),
                         num(a["paper_makespan"], "{:.0f}"), num(a["paper_runtime_s"], "{:.3f}"),
                         *_t3_cells(p), *_t3_cells(i)])
        md += [md_table(["class", "robots", "seeds", "paper LB", "LB", "mega bound", "target",
                          "paper makespan", "paper runtime s",
                          "paper-mode makespan", "mean ratio", "worst ratio", "runtime s", "pass",
                          "improved makespan", "mean ratio", "worst ratio", "runtime s", "pass"],
                         body), ""]
        for mode in MODES:
            ss = [s for s in t3 if s["mode"] == mode]
            if ss:
                md.append(f"- {mode} mode: mean ratio to LB {mean(s['mean_ratio'] for s in ss):.3f}, "
                          f"worst {max(s['worst_ratio'] for s in ss):.3f}; "
                          f"{sum(s['pass'] for s in ss)}/{len(ss)} classes at or under target; "
                          f"mean makespan / paper's {mean(s['makespan'] / s['paper_makespan'] for s in ss):.3f}")
        md.append("")

    real = by(records, section="real", transport="in-process")
    if real:
        md += ["## Real maps (`../shared/benchmarks`)", "",
               "Each MovingAI map with its `.starts`; `indoor_real.yaml` resampled to 0.5 m "
               f"cells with `random_starts(map, 8, seed={REAL_RANDOM_SEED})`. Round-robin "
               "auctioneer.", ""]
        body = []
        for row in suite.real:
            for mode in MODES:
                r = next((x for x in real if x["id"] == row.id and x["mode"] == mode), None)
                if r is None:
                    continue
                body.append([r["map"], f"{r['rows']}x{r['cols']}", r["free_cells"],
                             r["reachable_cells"], f"{num(r['pockets'], '{}')} / {num(r['pocket_cells'], '{}')}",
                             r["robots"], mode, num(r["lower_bound"], "{:.2f}"), r["mega_bound"],
                             num(r["makespan"], "{}"), num(r["ratio"]), num(r["repeated_coverage"], "{:.4f}"),
                             num(r["coverage_rate"]), num(r["runtime_s"], "{:.3f}"),
                             "ok" if r["check_ok"] is True else f"FAIL: {r['error']}"])
        md += [md_table(["map", "size", "free cells", "reachable", "pockets / cells", "robots",
                          "mode", "LB", "mega bound", "makespan", "ratio", "Rc", "Cr", "runtime s",
                          "check"], body), ""]

    md += _travel_sections(records, starts, suite, pngs)

    z = [r for r in records if r["transport"] == "zenoh"]
    if z:
        md += ["## Over Zenoh", "",
               "One agent process per robot over Zenoh (embedded router on loopback); only rows "
               f"with <= {ZENOH_MAX_ROBOTS} robots on maps <= {ZENOH_MAX_SIDE}x{ZENOH_MAX_SIDE}. "
               "*same* = the paths equal the in-process plan's.", ""]
        body = []
        for r in z:
            ip = next((x for x in records if x["id"] == r["id"] and x["mode"] == r["mode"]
                       and x["transport"] == "in-process"), None)
            body.append([r["id"], r["robots"], r["mode"], num(r["makespan"], "{}"),
                         num(r["messages"], "{}"), num(ip["messages"] if ip else "", "{}"),
                         num(r["wall_s"], "{:.2f}"), num(ip["wall_s"] if ip else "", "{:.3f}"),
                         "yes" if r["same_as_in_process"] is True else "NO",
                         "ok" if r["check_ok"] is True else f"FAIL: {r['error']}"])
        md += [md_table(["row", "robots", "mode", "makespan", "Zenoh msgs", "in-process msgs",
                          "Zenoh wall s", "in-process wall s", "same", "check"], body), ""]
        zw = [r["wall_s"] for r in z if r["wall_s"] != ""]
        if zw:
            md += [f"Zenoh wall time: total {sum(zw):.1f} s over {len(zw)} runs, "
                   f"max {max(zw):.2f} s.", ""]

    sw = suite.sweeps
    if fig7:
        md += ["## Fig. 7: bias ratio against robots", "",
               f"40x40 maps with unit-cell obstacles (mega cells partially blocked): "
               f"{', '.join('`' + m + '`' for m in sw.fig7_maps)}; {sw.fig7_start_sets} start sets "
               f"per robot count (`random_starts(map, n, {FIG_START_SEED0}+k)`), round-robin "
               "auctioneer. The paper: Br below 0.08 and about flat.", "",
               "![Fig. 7](fig7_bias_ratio.png)", ""]
        md += [_fig7_table(fig7, sw), ""]
        md += ["![makespan against robots](makespan_vs_robots.png)", "",
               "Makespan against robots: the Fig. 7 runs (mean over maps and start sets) with "
               "their mean LB.", ""]
    if fig8:
        md += ["## Fig. 8: makespan over random decision orders", "",
               f"Round-robin auctioneer with the robots' ids permuted (the starts list permuted): "
               f"the sequential order 0..n-1 plus {sw.fig8_orders} random permutations per robot "
               f"count; starts `random_starts(map, n, {FIG_START_SEED0})`. Maps: "
               f"{', '.join('`' + m + '`' for m in sw.fig8_maps)}.", "",
               "![Fig. 8](fig8_decision_orders.png)", "", _fig8_table(fig8), ""]
    if any(p.name == "runtime_vs_size.png" for p in pngs):
        md += ["## Runtime against map size", "",
               "In-process planner runtime against reachable free cells (Table 3 seeds and the real "
               "maps), both modes; the paper's Table 3 running times (C++, Xeon E5 @2.6 GHz) for "
               "reference.", "", "![runtime against size](runtime_vs_size.png)", ""]
    md += ["## Files", "",
           "- `report.csv`: one line per row, mode and transport (the columns above, plus "
           "`auctions`, `wall_s`, `error`).",
           "- `fig7.csv`, `fig8.csv`, `table2_starts.csv`: every sweep run (map, robots, mode, "
           "start seed or order, makespan, LB, Br, Rc, runtime, model).",
           "- `travel_ratio.png`: issue 15's instances, makespan / (LB + E) by model chosen.", ""]
    (out / "report.md").write_text("\n".join(md))
    files.insert(0, out / "report.md")
    return files


def _travel_sections(records: list[dict], starts: list[dict], suite: Suite,
                     pngs: list[Path]) -> list[str]:
    """Issue 15's section: its instances in the default mode, Table 2 and
    Table 3 in the default mode, and the runtime side by side."""
    md: list[str] = []
    tr = by(records, section="travel", mode=DEFAULT, transport="in-process")
    if tr:
        md += ["## Travel (issue 15): docked fleets and mazes, default mode", "",
               "Docked starts: `stc.maps.docked_starts` (the robots on the free cells nearest one "
               "dock cell, one per mega cell; the dock is the map's top-left free cell, the "
               "warehouse's the middle of its dock room): every built-in map with its default "
               "robot count, `benchmarks/maps/warehouse.map` and every real map with its "
               "`.starts` robot count (`indoor_real.yaml` at 0.5 m: 8). Mazes: "
               "`random:64x64:0.31:mega:S` with 20 robots and `random:100x100:0.31:mega:S` with "
               "60, starts `random_starts(map, n, S)`. Round-robin auctioneer. Targets: docked "
               f"<= {DOCKED_FACTOR} (LB + E) on every instance; mazes, per class, median <= "
               f"{MAZE_MEDIAN} and worst <= {MAZE_WORST} (LB + E).", ""]
        body = []
        for r in tr:
            tgt = DOCKED_FACTOR if r["group"] == "docked" else MAZE_WORST
            body.append([r["id"], r["map"], r["robots"], r["starts"],
                         num(r["lower_bound"], "{:.2f}"), num(r["walking_bound"], "{}"),
                         num(r["lb_plus_e"], "{:.2f}"),
                         num(r["makespan"], "{}"), num(r["ratio_lb_e"]),
                         ("" if r["ratio_lb_e"] == "" else
                          "yes" if r["ratio_lb_e"] <= tgt + 1e-9 else "NO"),
                         r["model"] or "-", num(r["ratio"]), num(r["runtime_s"], "{:.3f}"),
                         "ok" if r["check_ok"] is True else f"FAIL: {r['error']}"])
        md += [md_table(["instance", "map", "robots", "starts", "LB", "E", "LB + E", "makespan",
                          "ratio to LB + E", f"within {DOCKED_FACTOR} / {MAZE_WORST}", "model",
                          "makespan / LB", "runtime s", "check"], body), ""]
        cls = travel_classes(records)
        md += [md_table(["class", "instances", "within", "median ratio", "worst ratio",
                          "worst instance", "travel chosen", "runtime s (sum)", "target"],
                        [[c["group"], c["instances"], c["within"], f"{c['median']:.3f}",
                          f"{c['worst']:.3f}", c["worst_id"], f"{c['travel']}/{c['instances']}",
                          f"{c['runtime_s']:.1f}", ok_mark(c["pass"])] for c in cls]), ""]
        if any(p.name == "travel_ratio.png" for p in pngs):
            md += ["![ratio to LB + E](travel_ratio.png)", ""]
    t2 = table2_default(records, starts, suite.table2)
    if t2:
        md += ["### Table 2 in the default mode", "",
               "Rows with the map's default starts: one plan; rows with random starts: the plans "
               "from start seeds 0..S-1 (the sweep above, min-cost auctioneer), their median and "
               "worst. Target: median no worse than the paper's makespan.", "",
               md_table(["row", "paper makespan", "starts", "plans", "best", "median", "worst",
                          "at or under the paper", "improved median", "travel chosen", "median ok"],
                        [[r["id"], num(r["paper"], "{:.0f}"), r["starts"], r["runs"], r["best"],
                          f"{r['median']:g}", r["worst"], f"{r['at_or_under']}/{r['runs']}",
                          num(r["improved_median"], "{:g}"), f"{r['travel']}/{r['runs']}",
                          ok_mark(r["pass"])] for r in t2]), ""]
    t3 = table3_summary(records, (DEFAULT,))
    if t3:
        imp = {s["group"]: s for s in table3_summary(records) if s["mode"] == "improved"}
        md += ["### Table 3 in the default mode", "",
               "The same maps, starts and seeds as Table 3 above; *improved* is its improved "
               "mode (no travel).", "",
               md_table(["class", "robots", "seeds", "target", "improved makespan", "default makespan",
                          "worst ratio", "travel chosen", "runtime s", "pass"],
                        [[s["map"], s["robots"], s["seeds"], f"{s['target']:.1f}",
                          num(imp[s["group"]]["makespan"] if s["group"] in imp else "", "{:.1f}"),
                          f"{s['makespan']:.1f}", f"{s['worst_ratio']:.3f}",
                          f"{s['travel']}/{s['seeds']}", f"{s['runtime_s']:.3f}",
                          ok_mark(s["pass"])] for s in t3]), ""]
    rt = runtime_side_by_side(records)
    if rt:
        md += ["### Runtime, side by side", "",
               f"`{rt['group']}` (Table 3's seeds 0..{rt['seeds'] - 1}), in-process planner "
               "runtime summed over the seeds; each seed's three modes ran one after another. "
               "See the load average at the top: on a shared machine the seconds move from run "
               "to run, their ratios less.", "",
               md_table(["mode", "runtime s (sum)", "default / mode"],
                        [[m, f"{rt[m]:.3f}", f"{rt[DEFAULT] / rt[m]:.2f}x"]
                         for m in (*MODES, DEFAULT) if rt.get(m)]), ""]
    return md


def _mode_cells(r: dict | None, t2_cols: bool = False) -> list[str]:
    if r is None or r["makespan"] == "":
        return ["-"] * 6 if t2_cols else ["-"] * 5
    mk = str(r["makespan"]) + ("" if r["check_ok"] is True else " (check FAILED)")
    return [mk, num(r["ratio"]), num(r["repeated_coverage"], "{:.4f}"), num(r["bias_ratio"]),
            num(r["runtime_s"], "{:.3f}"), num(r["messages"], "{}")]


def _t3_cells(s: dict | None) -> list[str]:
    if s is None:
        return ["-"] * 5
    return [f"{s['makespan']:.1f}" + ("" if s["check_ok"] else " (check FAILED)"),
            f"{s['mean_ratio']:.3f}", f"{s['worst_ratio']:.3f}", f"{s['runtime_s']:.3f}",
            ok_mark(s["pass"])]


def _t2_starts_section(starts: list[dict], suite: Suite) -> list[str]:
    n_seeds = suite.sweeps.table2_start_seeds
    body = []
    for row in suite.table2:
        paper = row.paper.get("makespan")
        for mode in MODES:
            got = [r for r in starts if (r["map"], r["robots"], r["mode"]) ==
                   (row.map_spec, row.robots, mode)]
            if not got:
                continue
            mk = sorted(r["makespan"] for r in got)
            seed0 = next((r["makespan"] for r in got if r["start_seed"] == TABLE2_START_SEED), "")
            beyond = sum(above(r.get("start_bound", ""), paper) for r in got)
            body.append([row.id, mode, num(paper, "{:.0f}"), f"{sum(m <= paper for m in mk)}/{len(mk)}",
                         f"{beyond}/{len(mk)}",
                         str(mk[0]), num(statistics.median(mk), "{:g}"), str(mk[-1]),
                         num(seed0, "{}"),
                         num(mean([r["repeated_coverage"] for r in got]), "{:.4f}"),
                         num(row.paper.get("repeated_coverage"), "{:.4f}")])
    if not body:
        return []
    return ["### Table 2 rows with random starts: start seeds 0.." f"{n_seeds - 1}", "",
            "The paper does not give its starts. The rows above with random starts are planned "
            f"again from `random_starts(map, n, seed)` for {n_seeds} seeds (min-cost auctioneer): "
            "how often each mode is at or under the paper's makespan, and the spread. *Out of "
            "reach*: seeds whose start bound is above the paper's makespan (no plan with disjoint "
            "connected areas reaches it from those starts).", "",
            md_table(["row", "mode", "paper makespan", "seeds at or under it", "out of reach", "min", "median",
                       "max", f"seed {TABLE2_START_SEED} (above)", "mean Rc", "paper Rc"], body), ""]


def _t2_summary(t2: list[dict]) -> str:
    lines = []
    for mode in MODES:
        rs = [r for r in t2 if r["mode"] == mode and r["makespan"] != ""]
        if not rs:
            continue
        le = sum(r["makespan"] <= r["paper_makespan"] for r in rs)
        lines.append(f"- {mode} mode: mean ratio to LB {mean(r['ratio'] for r in rs):.3f} "
                     f"(paper's A-STC {mean(r['paper_makespan'] / r['paper_lower_bound'] for r in rs):.3f}); "
                     f"mean makespan / paper's {mean(r['makespan'] / r['paper_makespan'] for r in rs):.3f}; "
                     f"makespan <= paper's on {le}/{len(rs)} rows; "
                     f"mean Rc {mean(r['repeated_coverage'] for r in rs):.4f} "
                     f"(paper's {mean(r['paper_rc'] for r in rs):.4f}); "
                     f"mean Br {mean(r['bias_ratio'] for r in rs):.3f}")
    return "\n".join(lines)


def _fig7_table(fig7: list[dict], sw: Sweeps) -> str:
    st = fig7_stats(fig7)
    robots = sorted({k[1] for k in st})
    head = ["robots"]
    for mode in MODES:
        if any(k[0] == mode for k in st):
            head += [f"{mode}: mean Br", "max Br", "mean makespan / LB", "mean Rc"]
    body = []
    for n in robots:
        row = [str(n)]
        for mode in MODES:
            s = st.get((mode, n))
            if s is not None:
                row += [f"{s['br_mean']:.4f}", f"{s['br_max']:.4f}",
                        f"{s['makespan'] / s['lb']:.3f}", f"{s['rc']:.4f}"]
        body.append(row)
    return md_table(head, body)


def _fig8_table(fig8: list[dict]) -> str:
    acc = defaultdict(list)
    seq = {}
    for r in fig8:
        acc[(r["map"], r["robots"], r["mode"])].append(r["makespan"])
        if r["sequential"]:
            seq[(r["map"], r["robots"], r["mode"])] = r["makespan"]
    body = []
    for (m, n, mode), v in sorted(acc.items(), key=lambda kv: (kv[0][0], kv[0][1], MODES.index(kv[0][2]))):
        body.append([f"`{m}`", n, mode, len(v), seq.get((m, n, mode), "-"), min(v),
                     f"{statistics.median(v):.0f}", max(v), f"{statistics.fmean(v):.1f}",
                     f"{statistics.pstdev(v):.1f}", f"{(max(v) - min(v)) / statistics.fmean(v):.3f}"])
    return md_table(["map", "robots", "mode", "orders", "sequential", "min", "median", "max",
                      "mean", "std", "(max-min)/mean"], body)
