"""The sweeps: Fig. 7 (Br against robots), Fig. 8 (makespan over random
decision orders) and Table 2's random-start rows from many start seeds,
optionally on worker processes."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordinator.plan import RunConfig

from .bounds import start_bound
from .rows import MODE_CONFIG, MODES, Row, load
from .runner import Progress

FIG_START_SEED0 = 100     # Fig. 7 start sets use seeds 100, 101, ...
FIG8_PERM_SEED = 8        # seed of Fig. 8's permutations (+ robot count)


@dataclass(frozen=True)
class Sweeps:
    fig7_maps: tuple[str, ...] = ("random:40x40:0.1:unit:1", "random:40x40:0.2:unit:2")
    fig7_robots: tuple[int, ...] = tuple(range(1, 11))
    fig7_start_sets: int = 10
    fig8_maps: tuple[str, ...] = ("random:40x40:0.1:unit:1", "random:40x40:0.2:unit:2")
    fig8_robots: tuple[int, ...] = (2, 6, 10)
    fig8_orders: int = 200
    # Table 2's rows with random starts, planned again from start seeds 0..S-1:
    # the paper does not give its starts, so one seed alone says little.
    table2_start_seeds: int = 20


QUICK_SWEEPS = Sweeps(fig7_maps=("random:40x40:0.1:unit:1",), fig7_start_sets=2,
                      fig8_maps=("random:40x40:0.1:unit:1",), fig8_robots=(2, 6, 10),
                      fig8_orders=20, table2_start_seeds=3)


def fig8_orders(n: int, orders: int) -> list[tuple[int, ...]]:
    """The sequential order (robot ids 0..n-1) then ``orders`` random ones."""
    rng = np.random.default_rng(FIG8_PERM_SEED * 1000 + n)
    return [tuple(range(n))] + [tuple(int(x) for x in rng.permutation(n)) for _ in range(orders)]


def _sweep_task(task: tuple) -> list[dict]:
    """One chunk of a sweep (run in a worker process when --jobs > 1)."""
    from coordinator.planner import plan_in_process
    from stc.maps import random_starts

    kind, spec, n, mode, items, auctioneer = task
    gm = load(spec, None)
    out = []
    for item in items:
        if kind in ("fig7", "starts"):
            starts = random_starts(gm, n, item)
        else:
            k, order = item
            base = random_starts(gm, n, FIG_START_SEED0)
            starts = [base[i] for i in order]
        res = plan_in_process(gm, starts, RunConfig(auctioneer=auctioneer, **MODE_CONFIG[mode]))
        m = res.plan["metrics"]
        rec = {"map": spec, "robots": n, "mode": mode, "makespan": m["makespan"],
               "lower_bound": m["lower_bound"], "bias_ratio": m["bias_ratio"],
               "repeated_coverage": m["repeated_coverage"],
               "coverage_rate": m["coverage_rate"], "runtime_s": m["runtime_s"],
               "model": res.plan["config"]["model"]}
        if kind in ("fig7", "starts"):
            rec["start_seed"] = item
            if kind == "starts":
                rec["start_bound"] = start_bound(gm, starts).makespan
        else:
            rec["order"] = " ".join(map(str, order))
            rec["sequential"] = k == 0  # the first is the sequential order 0..n-1
        out.append(rec)
    return out


def run_sweeps(sw: Sweeps, modes=MODES, jobs: int = 1, progress: Progress | None = None,
               table2: list[Row] = (), start_modes=None
               ) -> tuple[list[dict], list[dict], list[dict]]:
    """Fig. 7, Fig. 8 and the Table 2 start seeds (rows of ``table2`` with
    random starts, in ``start_modes``, default ``modes``), each a list of
    records."""
    progress = progress or Progress(False)
    tasks = []
    for spec in sw.fig7_maps:
        for n in sw.fig7_robots:
            for mode in modes:
                seeds = [FIG_START_SEED0 + s for s in range(sw.fig7_start_sets)]
                tasks.append(("fig7", spec, n, mode, seeds, "round-robin"))
    for spec in sw.fig8_maps:
        for n in sw.fig8_robots:
            orders = list(enumerate(fig8_orders(n, sw.fig8_orders)))
            for mode in modes:
                for i in range(0, len(orders), 25):
                    tasks.append(("fig8", spec, n, mode, orders[i:i + 25], "round-robin"))
    for row in table2:
        if row.starts == "random":
            for mode in (start_modes or modes):
                seeds = list(range(sw.table2_start_seeds))
                for i in range(0, len(seeds), 10):
                    tasks.append(("starts", row.map_spec, row.robots, mode, seeds[i:i + 10],
                                  row.auctioneer))
    results: list[list[dict]] = [None] * len(tasks)  # type: ignore[list-item]
    runs = sum(len(t[4]) for t in tasks)
    progress(f"sweeps: {runs} plans (Fig. 7, Fig. 8, Table 2 start seeds) on {jobs} worker(s)")
    done = 0
    if jobs > 1 and len(tasks) > 1:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=jobs, mp_context=mp.get_context("spawn")) as ex:
            futs = {ex.submit(_sweep_task, t): i for i, t in enumerate(tasks)}
            for f in as_completed(futs):
                results[futs[f]] = f.result()
                done += 1
                if done % max(1, len(tasks) // 10) == 0 or done == len(tasks):
                    progress(f"sweeps: {done}/{len(tasks)} chunks")
    else:
        for i, t in enumerate(tasks):
            results[i] = _sweep_task(t)
            done += 1
            if done % max(1, len(tasks) // 10) == 0 or done == len(tasks):
                progress(f"sweeps: {done}/{len(tasks)} chunks")
    out: dict[str, list[dict]] = {"fig7": [], "fig8": [], "starts": []}
    for t, res in zip(tasks, results):
        out[t[0]].extend(res)
    return out["fig7"], out["fig8"], out["starts"]
