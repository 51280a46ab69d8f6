"""Per set: problems solved, and the median and 95th percentile of the planning time, of several
planners' result files on MotionBenchMaker's problems (pgvl-panda's `mbm_plan`, this folder's
`rrt_connect_panda`, or bench/vamp/mbm_vamp.py), each file `LABEL=PATH`; several files with one
label are runs of one planner (a problem's time the median of its runs). Ratios are to the
first label's, over the problems both solved.

    python3 bench/ompl-panda/compare.py pgvl=a.json pgvl=b.json OMPL=c.json OMPL=d.json
"""

import json
import statistics
import sys

import numpy as np


def quantile(v, p):
    v = sorted(v)
    return v[min(len(v), max(1, int(np.ceil(p * len(v))))) - 1]


def main():
    runs = {}
    for arg in sys.argv[1:]:
        label, path = arg.split("=", 1)
        runs.setdefault(label, []).append(json.load(open(path))["sets"])
    labels = list(runs)
    times = {}
    for label, files in runs.items():
        t = {}
        for sets in files:
            for name, rows in sets.items():
                for r in rows:
                    t.setdefault(name, {}).setdefault(r["id"], []).append(r["plan_ns"] / 1e3 if r.get("solved") else None)
        times[label] = t
    base = labels[0]
    head = "| set | " + " | ".join(f"{l}: solved, median, p95 (µs)" for l in labels) + " | " + \
        " | ".join(f"{l} / {base} median, p95" for l in labels[1:]) + " |"
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    for name in sorted(times[base]):
        cells, per = [], {}
        for l in labels:
            solved = {i: statistics.median(v) for i, v in times[l].get(name, {}).items() if all(x is not None for x in v)}
            per[l] = solved
            vals = list(solved.values())
            cells.append(f"{len(vals)}, {quantile(vals, 0.5):.0f}, {quantile(vals, 0.95):.0f}")
        for l in labels[1:]:
            both = sorted(set(per[l]) & set(per[base]))
            a = [per[l][i] for i in both]
            b = [per[base][i] for i in both]
            cells.append(f"{quantile(a, 0.5) / quantile(b, 0.5):.1f}×, {quantile(a, 0.95) / quantile(b, 0.95):.1f}×")
        print(f"| {name} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
