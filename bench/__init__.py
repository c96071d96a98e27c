"""``astc-swarm bench``: the paper's experiments (section 4) and the real maps.

It writes ``report.md``, ``report.csv`` (one line per planned row, mode and
transport), ``fig7.csv`` / ``fig8.csv`` / ``table2_starts.csv`` (the sweep
points) and PNG plots:

* Table 2: the paper's 15 environment instances on our built-in maps (the
  paper's A-STC makespan, Rc and LB beside ours; our LB must equal the
  paper's, which is checked);
* Table 3: the paper's 16 random-map classes, several seeds each (mega-cell
  obstacles, free space connected, random starts), with the paper's makespan
  and running time, the ratio to LB and issue 6's target
  ``max(1.05 LB, 4 ceil(free mega cells / robots))``;
* the real maps of the shared benchmarks (``--maps DIR``, else
  $ASTC_BENCHMARKS, else ``../shared/benchmarks`` beside the checkout):
  MovingAI maps with their starts, the ROS map resampled to 0.5 m with
  random starts;
* Fig. 7 (Br against robots), Fig. 8 (makespan over random decision orders),
  makespan against robots and runtime against map size.

Every row runs in two modes, ``paper`` and ``improved`` (``rows.MODES``).

The modules: ``paper`` (the paper's figures), ``rows`` (what a row is, the
suite's rows, resolving a row's map and starts), ``bounds`` (LB, the
mega-cell bound and target, the start bound), ``runner`` (planning rows),
``sweeps`` (Figs. 7 and 8, Table 2's start seeds), ``suite`` (a whole run),
``summary`` (aggregates), ``report`` (report.md and the CSVs), ``plots``
(the PNGs) and ``command`` (the command's arguments).  ``runner.run_rows``
plans a given list of rows and ``suite.run_bench`` a whole ``Suite``, so a
test can run a tiny one.
"""
