"""Aggregates of the records: Table 3 per class, issue 6's targets measured,
Fig. 7 per robot count."""
from __future__ import annotations

import statistics
from collections import defaultdict

from .paper import digits4_unit
from .rows import DEFAULT, MODES

# Issue 15's targets, in the default mode: docked fleets within 1.1 (LB + E)
# on every instance; mazes, per class, median within 1.1 and worst within 1.2
# (LB + E); Table 2's median over the start seeds no worse than the paper's
# makespan; on 100x100 / 60 robots / 1612 blocked, the default at most 2x
# the improved mode (today's default before travel), run side by side.
DOCKED_FACTOR, MAZE_MEDIAN, MAZE_WORST = 1.1, 1.1, 1.2
RUNTIME_FACTOR, RUNTIME_CLASS = 2.0, "100x100/60r/1612b"


def mean(xs) -> float:
    xs = [x for x in xs if x != "" and x is not None]
    return statistics.fmean(xs) if xs else float("nan")


def by(records, **eq) -> list[dict]:
    return [r for r in records if all(r[k] == v for k, v in eq.items())]


def ok_mark(ok: bool) -> str:
    return "pass" if ok else "FAIL"


def above(bound, makespan) -> bool:
    return bound != "" and makespan != "" and bound > makespan


def table3_summary(records: list[dict], modes=MODES) -> list[dict]:
    """One dict per Table 3 class and mode (in-process runs)."""
    out = []
    groups = list(dict.fromkeys(r["group"] for r in records if r["section"] == "table3"))
    for g in groups:
        for mode in modes:
            rs = [r for r in by(records, section="table3", group=g, mode=mode,
                                 transport="in-process") if r["makespan"] != ""]
            if not rs:
                continue
            out.append({
                "group": g, "mode": mode, "map": rs[0]["map"], "robots": rs[0]["robots"],
                "seeds": len(rs), "lower_bound": mean(r["lower_bound"] for r in rs),
                "paper_lower_bound": rs[0]["paper_lower_bound"],
                "paper_makespan": rs[0]["paper_makespan"],
                "paper_runtime_s": rs[0]["paper_runtime_s"],
                "makespan": mean(r["makespan"] for r in rs),
                "worst_makespan": max(r["makespan"] for r in rs),
                "mean_ratio": mean(r["ratio"] for r in rs),
                "worst_ratio": max(r["ratio"] for r in rs),
                "mega_bound": max(r["mega_bound"] for r in rs),
                "target": mean(r["target"] for r in rs),
                "pass": all(r["makespan"] <= r["target"] + 1e-9 for r in rs),
                "rc": mean(r["repeated_coverage"] for r in rs),
                "br": mean(r["bias_ratio"] for r in rs),
                "runtime_s": mean(r["runtime_s"] for r in rs),
                "messages": mean(r["messages"] for r in rs),
                "check_ok": all(r["check_ok"] is True for r in rs),
                "travel": sum(r.get("model") == "travel" for r in rs),
            })
    return out


def targets(records: list[dict], t3: list[dict]) -> list[tuple[str, str, str]]:
    """Issue 6's 'done when' items, measured: (item, figure, pass/FAIL)."""
    out = []
    imp3 = [s for s in t3 if s["mode"] == "improved"]
    if imp3:
        n_ok = sum(s["pass"] for s in imp3)
        out.append(("Table 3: every class (all seeds) makespan <= max(1.05 LB, mega bound)",
                    f"{n_ok}/{len(imp3)} classes", ok_mark(n_ok == len(imp3))))
    # the improved mode's Table 2 rows, by id
    t2 = {r["id"]: r for r in by(records, section="table2", transport="in-process", mode="improved")
          if r["makespan"] != ""}
    ids = list(t2)
    if ids:
        worse = [i for i, r in t2.items() if r["makespan"] > r["paper_makespan"]
                 or r["repeated_coverage"] > r["paper_rc"] + 0.5 * digits4_unit(max(r["paper_rc"], 1e-3))]
        mk = mean(r["makespan"] / r["paper_makespan"] for r in t2.values())
        rc_ours = mean(r["repeated_coverage"] for r in t2.values())
        rc_paper = mean(r["paper_rc"] for r in t2.values())
        beyond = [f"{i} ({t2[i]['start_bound']} > {t2[i]['paper_makespan']:.0f})"
                  for i in worse if above(t2[i]["start_bound"], t2[i]["paper_makespan"])]
        out.append(("Table 2: makespan and Rc no worse than the paper's A-STC on every row",
                    f"{len(ids) - len(worse)}/{len(ids)} rows" + (f" (worse: {', '.join(worse)})" if worse else "")
                    + (f"; start bound above the paper's makespan, so out of reach for any plan with "
                       f"disjoint connected areas from these starts: {', '.join(beyond)}" if beyond else ""),
                    ok_mark(not worse)))
        out.append(("Table 2: better on average (mean makespan / paper's < 1, mean Rc < paper's)",
                    f"makespan {mk:.3f}x paper's, Rc {rc_ours:.4f} vs {rc_paper:.4f}",
                    ok_mark(mk < 1 and rc_ours < rc_paper)))
    for sec in ("table2", "table3", "real"):
        p = sum(r["runtime_s"] for r in by(records, section=sec, mode="paper", transport="in-process")
                if r["runtime_s"] != "")
        i = sum(r["runtime_s"] for r in by(records, section=sec, mode="improved", transport="in-process")
                if r["runtime_s"] != "")
        if p > 0 and i > 0:
            out.append((f"runtime {sec}: improved <= 2x paper-only (total over the section)",
                        f"{i:.2f} s vs {p:.2f} s ({i / p:.2f}x)", ok_mark(i <= 2 * p)))
    big = [s for s in imp3 if s["group"] == "100x100/60r/1612b"]
    if big:
        out.append(("100x100 / 60 robots / 1612 blocked: improved runtime < paper's 3.956 s",
                    f"{big[0]['runtime_s']:.3f} s (mean of {big[0]['seeds']})",
                    ok_mark(big[0]["runtime_s"] < 3.956)))
    z = [r for r in records if r["transport"] == "zenoh" and r["mode"] == "improved"]
    if z:
        same = sum(r["same_as_in_process"] is True for r in z)
        out.append(("over Zenoh the improved plan equals the in-process one",
                    f"{same}/{len(z)} rows", ok_mark(same == len(z))))
    return out


def fig7_stats(fig7: list[dict]) -> dict[tuple[str, int], dict]:
    """Per (mode, robots): mean and max Br, mean makespan and LB (over maps and starts)."""
    acc = defaultdict(list)
    for r in fig7:
        acc[(r["mode"], r["robots"])].append(r)
    return {k: {"br_mean": mean(x["bias_ratio"] for x in v),
                "br_max": max(x["bias_ratio"] for x in v),
                "makespan": mean(x["makespan"] for x in v),
                "lb": mean(x["lower_bound"] for x in v),
                "rc": mean(x["repeated_coverage"] for x in v), "runs": len(v)}
            for k, v in sorted(acc.items())}


# -- issue 15: the default mode ----------------------------------------------------

def travel_classes(records: list[dict]) -> list[dict]:
    """Issue 15's instances per class (docked, each maze class): how many,
    within target, median and worst ratio to LB + E, models chosen."""
    out = []
    rs_all = [r for r in by(records, section="travel", mode=DEFAULT, transport="in-process")
              if r["makespan"] != ""]
    for g in dict.fromkeys(r["group"] for r in rs_all):
        rs = [r for r in rs_all if r["group"] == g]
        ratios = [r["ratio_lb_e"] for r in rs]
        worst = max(rs, key=lambda r: r["ratio_lb_e"])
        docked = g == "docked"
        within = sum(x <= (DOCKED_FACTOR if docked else MAZE_WORST) + 1e-9 for x in ratios)
        med = statistics.median(ratios)
        ok = (within == len(rs)) if docked else (med <= MAZE_MEDIAN + 1e-9
                                                 and worst["ratio_lb_e"] <= MAZE_WORST + 1e-9)
        out.append({"group": g, "instances": len(rs), "within": within, "median": med,
                    "worst": worst["ratio_lb_e"], "worst_id": worst["id"],
                    "travel": sum(r["model"] == "travel" for r in rs),
                    "runtime_s": sum(r["runtime_s"] for r in rs),
                    "check_ok": all(r["check_ok"] is True for r in rs), "pass": ok})
    return out


def table2_default(records: list[dict], starts: list[dict], table2) -> list[dict]:
    """Table 2 in the default mode, row by row: the plan from the default
    starts, or the median and worst over the start seeds (random-start rows),
    against the paper's makespan; the improved mode's median beside it."""
    out = []
    for row in table2:
        paper = row.paper.get("makespan")
        if row.starts == "random":
            got = {m: sorted(r["makespan"] for r in starts if (r["map"], r["robots"], r["mode"])
                             == (row.map_spec, row.robots, m)) for m in (DEFAULT, "improved")}
            travel = sum(r.get("model") == "travel" for r in starts
                         if (r["map"], r["robots"], r["mode"]) == (row.map_spec, row.robots, DEFAULT))
            how = f"start seeds 0..{len(got[DEFAULT]) - 1}" if got[DEFAULT] else ""
        else:
            recs = {m: [r for r in by(records, section="table2", id=row.id, mode=m,
                                      transport="in-process") if r["makespan"] != ""]
                    for m in (DEFAULT, "improved")}
            got = {m: [r["makespan"] for r in v] for m, v in recs.items()}
            travel = sum(r["model"] == "travel" for r in recs[DEFAULT])
            how = "default starts"
        mk = got[DEFAULT]
        if not mk:
            continue
        med = statistics.median(mk)
        imp = got["improved"]
        out.append({"id": row.id, "paper": paper, "starts": how, "runs": len(mk),
                    "median": med, "worst": max(mk), "best": min(mk),
                    "at_or_under": sum(m <= paper for m in mk),
                    "improved_median": statistics.median(imp) if imp else "",
                    "travel": travel, "pass": med <= paper})
    return out


def runtime_side_by_side(records: list[dict], group: str = RUNTIME_CLASS) -> dict | None:
    """Planner runtime summed over a Table 3 class's seeds in each mode (the
    three modes of a seed run one after another, so side by side)."""
    tot = {}
    for mode in (*MODES, DEFAULT):
        rs = [r for r in by(records, section="table3", group=group, mode=mode,
                            transport="in-process") if r["runtime_s"] != ""]
        if rs:
            tot[mode] = (sum(r["runtime_s"] for r in rs), len(rs))
    if DEFAULT not in tot or "improved" not in tot:
        return None
    return {"group": group, "seeds": tot[DEFAULT][1], **{m: v[0] for m, v in tot.items()}}


def travel_targets(records: list[dict], starts: list[dict], table2) -> list[tuple[str, str, str]]:
    """Issue 15's 'done when' items the bench measures: (item, figure, pass/FAIL)."""
    out = []
    for c in travel_classes(records):
        if c["group"] == "docked":
            out.append((f"docked starts: makespan <= {DOCKED_FACTOR} (LB + E) on every instance",
                        f"{c['within']}/{c['instances']} instances; worst {c['worst']:.3f} "
                        f"({c['worst_id']}); median {c['median']:.3f}", ok_mark(c["pass"])))
        else:
            out.append((f"{c['group']}: median <= {MAZE_MEDIAN}, worst <= {MAZE_WORST} (LB + E)",
                        f"{c['instances']} seeds: median {c['median']:.3f}, worst "
                        f"{c['worst']:.3f} ({c['worst_id']})", ok_mark(c["pass"])))
    t3 = table3_summary(records, (DEFAULT,))
    if t3:
        n_ok = sum(s["pass"] for s in t3)
        out.append(("Table 3 in the default mode: every class (all seeds) within max(1.05 LB, "
                    "mega bound)", f"{n_ok}/{len(t3)} classes; travel chosen on "
                    f"{sum(s['travel'] for s in t3)} of {sum(s['seeds'] for s in t3)} plans",
                    ok_mark(n_ok == len(t3))))
    t2 = table2_default(records, starts, table2)
    if t2:
        worse = [f"{r['id']} ({r['median']:g} > {r['paper']:.0f})" for r in t2 if not r["pass"]]
        out.append(("Table 2 in the default mode: median over the start seeds no worse than the "
                    "paper's makespan", f"{len(t2) - len(worse)}/{len(t2)} rows"
                    + (f" (worse: {', '.join(worse)})" if worse else ""), ok_mark(not worse)))
    rt = runtime_target(records)
    if rt:
        out.append(rt)
    return out


def runtime_target(records: list[dict]) -> tuple[str, str, str] | None:
    """The runtime item of ``travel_targets`` (None: not measured)."""
    rt = runtime_side_by_side(records)
    if not rt:
        return None
    d, i = rt[DEFAULT], rt["improved"]
    extra = f"; paper mode {rt['paper']:.2f} s ({d / rt['paper']:.2f}x)" if rt.get("paper") else ""
    return (f"runtime {rt['group']}: default <= {RUNTIME_FACTOR:g}x the improved mode "
            "(today's default without travel), side by side",
            f"{d:.2f} s vs {i:.2f} s over {rt['seeds']} seeds ({d / i:.2f}x){extra}",
            ok_mark(d <= RUNTIME_FACTOR * i))
