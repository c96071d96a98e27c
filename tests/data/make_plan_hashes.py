import hashlib, json, sys
from stc.maps import load_map, random_starts
from coordinator.planner import plan_in_process
from coordinator.plan import RunConfig

CASES = [("office", None, None), ("living-room", None, None), ("bar-maze", None, None),
         ("circular-maze", 8, 0), ("random:40x40:0.2:mega:3", 10, 1),
         ("random:64x64:0.31:mega:2", 20, 2), ("free", [(0, 0), (0, 1), (1, 1)], None)]
out = {}
for spec, n, seed in CASES:
    gm = load_map(spec)
    if n is None:
        starts = list(gm.default_starts)
    elif isinstance(n, list):
        starts = n
    else:
        starts = random_starts(gm, n, seed)
    for mode in ("paper", "improved"):
        res = plan_in_process(gm, starts, RunConfig(improve=mode == "improved"))
        paths = [r["path"] for r in res.plan["robots"]]
        h = hashlib.sha256(json.dumps(paths).encode()).hexdigest()[:16]
        key = f"{spec}|{json.dumps(starts)}|{mode}"
        out[key] = {"sha256_16": h, "makespan": res.plan["metrics"]["makespan"]}
        print(key[:60], mode, h, res.plan["metrics"]["makespan"])
json.dump({"commit": sys.argv[1], "plans": out}, open("tests/data/plan_hashes.json", "w"), indent=1)
