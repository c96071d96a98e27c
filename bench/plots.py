"""The bench's PNG plots: Fig. 7, Fig. 8, makespan against robots, runtime
against map size and Table 3's ratios."""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from .paper import PAPER_TABLE3
from .rows import MODES
from .summary import mean, table3_summary

_MODE_STYLE = {"paper": {"color": "tab:blue", "marker": "o"},
               "improved": {"color": "tab:orange", "marker": "s"}}
_LINES = ("-", "--", ":", "-.")


def _figure(w: float, h: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(w, h), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _axes(w: float, h: float):
    """A figure of w x h inches with one set of axes."""
    fig = _figure(w, h)
    return fig, fig.add_subplot(1, 1, 1)


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(str(path), format="png")
    return path


def _short(spec: str) -> str:
    return spec.replace("random:", "")


def write_plots(out: Path, records: list[dict], fig7: list[dict], fig8: list[dict]) -> list[Path]:
    """The PNGs: Fig. 7, Fig. 8, makespan against robots, runtime against size,
    and Table 3's ratios; returns the files written."""
    files = []
    if fig7:
        files.append(_plot_fig7(out / "fig7_bias_ratio.png", fig7))
        files.append(_plot_makespan(out / "makespan_vs_robots.png", fig7))
    if fig8:
        files.append(_plot_fig8(out / "fig8_decision_orders.png", fig8))
    rt = [r for r in records if r["section"] in ("table3", "real") and r["transport"] == "in-process"
          and r["runtime_s"] != ""]
    if rt:
        files.append(_plot_runtime(out / "runtime_vs_size.png", rt))
    t3 = table3_summary(records)
    if t3:
        files.append(_plot_table3(out / "table3_ratio.png", t3))
    tr = [r for r in records if r["section"] == "travel" and r["transport"] == "in-process"
          and r["makespan"] != ""]
    if tr:
        files.append(_plot_travel(out / "travel_ratio.png", tr))
    return files


def _plot_travel(path: Path, recs: list[dict]) -> Path:
    """Issue 15's instances: makespan / (LB + E), by model, with the targets."""
    from .summary import DOCKED_FACTOR, MAZE_MEDIAN, MAZE_WORST

    fig, ax = _axes(max(7.0, 0.28 * len(recs) + 2), 4.5)
    x = np.arange(len(recs))
    colour = {"travel": "tab:green", "start": "tab:orange"}
    for model, c in colour.items():
        idx = [i for i, r in enumerate(recs) if r["model"] == model]
        if idx:
            ax.bar(x[idx], [recs[i]["ratio_lb_e"] for i in idx], 0.7, color=c, alpha=0.75,
                   label=f"{model} model chosen")
    for i, r in enumerate(recs):   # each class's target over its instances
        tgt = DOCKED_FACTOR if r["group"] == "docked" else MAZE_WORST
        ax.plot([i - 0.4, i + 0.4], [tgt, tgt], color="red", linewidth=1.2,
                label="target (docked: every instance; mazes: worst)" if i == 0 else None)
    if any(r["group"] != "docked" for r in recs):
        ax.axhline(MAZE_MEDIAN, color="red", linewidth=0.6, linestyle=":",
                   label=f"mazes: median target {MAZE_MEDIAN}")
    ax.axhline(1.0, color="black", linewidth=0.6)
    ax.set_xticks(x)
    ax.set_xticklabels([r["id"] for r in recs], rotation=70, ha="right", fontsize=6)
    ax.set_ylabel("makespan / (LB + E)")
    ax.set_ylim(0, max(1.3, max(r["ratio_lb_e"] for r in recs) * 1.05))
    ax.set_title("Issue 15: the default mode against LB + E")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, loc="lower right")
    return _save(fig, path)


def _by_map_mode(points: list[dict]):
    """{(map, mode): {robots: [points]}}, and the maps in order of appearance."""
    acc = defaultdict(lambda: defaultdict(list))
    for r in points:
        acc[(r["map"], r["mode"])][r["robots"]].append(r)
    return acc, list(dict.fromkeys(r["map"] for r in points))


def _plot_fig7(path: Path, fig7: list[dict]) -> Path:
    fig, ax = _axes(7, 4.5)
    acc, maps = _by_map_mode(fig7)
    for (m, mode), per in acc.items():
        ns = sorted(per)
        ys = [mean(x["bias_ratio"] for x in per[n]) for n in ns]
        ax.plot(ns, ys, linestyle=_LINES[maps.index(m) % 4], label=f"{_short(m)} ({mode})",
                **_MODE_STYLE[mode])
    ax.axhline(0.08, color="grey", linewidth=0.8, linestyle="--")
    ax.text(1, 0.081, "paper: Br < 0.08", color="grey", fontsize=8, va="bottom")
    ax.set_xlabel("robots")
    ax.set_ylabel("mean bias ratio Br (Eq. 15)")
    ax.set_title("Fig. 7: bias ratio against the number of robots")
    ax.set_xticks(sorted({r["robots"] for r in fig7}))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def _plot_makespan(path: Path, fig7: list[dict]) -> Path:
    fig, ax = _axes(7, 4.5)
    acc, maps = _by_map_mode(fig7)
    lb_drawn: set[str] = set()
    for (m, mode), per in acc.items():
        ns = sorted(per)
        ax.plot(ns, [mean(x["makespan"] for x in per[n]) for n in ns],
                linestyle=_LINES[maps.index(m) % 4], label=f"{_short(m)} ({mode})",
                **_MODE_STYLE[mode])
        if m not in lb_drawn:
            lb_drawn.add(m)
            ax.plot(ns, [mean(x["lower_bound"] for x in per[n]) for n in ns], color="black",
                    linewidth=0.8, linestyle=_LINES[maps.index(m) % 4],
                    label=f"{_short(m)} LB")
    ax.set_yscale("log")
    ax.set_xlabel("robots")
    ax.set_ylabel("makespan (cells), log scale")
    ax.set_title("Makespan against the number of robots (40x40)")
    ax.set_xticks(sorted({r["robots"] for r in fig7}))
    ax.grid(alpha=0.3, which="both")
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles))
    ax.legend(uniq.values(), uniq.keys(), fontsize=8)
    return _save(fig, path)


def _plot_fig8(path: Path, fig8: list[dict]) -> Path:
    """Small multiples: one panel per (map, robot count), each with its own
    makespan scale, so that a spread of a few cells shows."""
    maps = list(dict.fromkeys(r["map"] for r in fig8))
    ns = sorted({r["robots"] for r in fig8})
    modes = [m for m in MODES if any(r["mode"] == m for r in fig8)]
    fig = _figure(1.9 * len(ns) + 1, 2.6 * len(maps) + 0.8)
    for i, m in enumerate(maps):
        for j, n in enumerate(ns):
            ax = fig.add_subplot(len(maps), len(ns), i * len(ns) + j + 1)
            data, seq = [], []
            for mode in modes:
                rs = [r for r in fig8 if r["map"] == m and r["robots"] == n and r["mode"] == mode]
                data.append([r["makespan"] for r in rs])
                seq.append(next((r["makespan"] for r in rs if r["sequential"]), float("nan")))
            if not any(data):
                ax.set_visible(False)
                continue
            bp = ax.boxplot(data, positions=range(len(modes)), widths=0.6, patch_artist=True,
                            flierprops={"markersize": 2})
            for b, mode in zip(bp["boxes"], modes):
                b.set_facecolor(_MODE_STYLE[mode]["color"])
                b.set_alpha(0.5)
            ax.scatter(range(len(modes)), seq, marker="*", s=70, color="black", zorder=3)
            ax.set_xticks(range(len(modes)))
            ax.set_xticklabels(modes, fontsize=7)
            ax.tick_params(axis="y", labelsize=7)
            ax.set_title(f"{n} robots", fontsize=8)
            ax.grid(alpha=0.3, axis="y")
            if j == 0:
                ax.set_ylabel(f"({chr(97 + i)}) {_short(m)}\nmakespan (cells)", fontsize=8)
    fig.suptitle("Fig. 8: makespan over random decision orders (box: all orders; "
                 "star: the sequential order)", fontsize=10)
    return _save(fig, path)


def _plot_runtime(path: Path, recs: list[dict]) -> Path:
    fig, ax = _axes(7, 4.5)
    for mode in MODES:
        for sec, mk in (("table3", None), ("real", "^")):
            rs = [r for r in recs if r["mode"] == mode and r["section"] == sec]
            if rs:
                st = dict(_MODE_STYLE[mode])
                if mk:
                    st["marker"] = mk
                ax.scatter([r["reachable_cells"] for r in rs], [r["runtime_s"] for r in rs],
                           s=18, alpha=0.7, label=f"{'Table 3' if sec == 'table3' else 'real maps'} ({mode})",
                           **st)
    px = [r * c - k for _, _, r, c, k, *_ in PAPER_TABLE3]
    py = [row[7] for row in PAPER_TABLE3]
    ax.scatter(px, py, marker="x", color="grey", s=20, label="paper Table 3 (C++)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("reachable free cells")
    ax.set_ylabel("planner runtime (s), in-process")
    ax.set_title("Runtime against map size")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    return _save(fig, path)


def _plot_table3(path: Path, t3: list[dict]) -> Path:
    groups = list(dict.fromkeys(s["group"] for s in t3))
    fig, ax = _axes(max(6.0, 0.6 * len(groups) + 2), 4.5)
    x = np.arange(len(groups))
    modes = [m for m in MODES if any(s["mode"] == m for s in t3)]
    width = 0.8 / (len(modes) + 1)
    paper = []
    for g in groups:
        s = next(s for s in t3 if s["group"] == g)
        paper.append(s["paper_makespan"] / s["lower_bound"])
    ax.bar(x - width * len(modes) / 2, paper, width, color="grey", alpha=0.6, label="paper A-STC")
    for j, mode in enumerate(modes):
        ss = [next((s for s in t3 if s["group"] == g and s["mode"] == mode), None) for g in groups]
        xs = x - width * len(modes) / 2 + (j + 1) * width
        ax.bar(xs, [s["mean_ratio"] if s else 0 for s in ss], width,
               color=_MODE_STYLE[mode]["color"], alpha=0.7, label=f"{mode} (mean)")
        ax.scatter(xs, [s["worst_ratio"] if s else np.nan for s in ss], marker="v", color="black",
                   s=14, zorder=3, label="worst seed" if j == 0 else None)
    tgt = []
    for g in groups:
        s = next(s for s in t3 if s["group"] == g)
        tgt.append(s["target"] / s["lower_bound"])
    ax.scatter(x, tgt, marker="_", s=300, color="red", zorder=4, label="target / LB")
    ax.axhline(1.0, color="black", linewidth=0.6)
    ax.set_xticks(x)
    ax.set_xticklabels(groups, rotation=60, ha="right", fontsize=7)
    ax.set_ylabel("makespan / LB")
    ax.set_ylim(0.95, max(max(paper), max(s["worst_ratio"] for s in t3)) * 1.05)
    ax.set_title("Table 3: makespan / LB per class")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7)
    return _save(fig, path)
