"""Compares pgvl's planner with VAMP's on MotionBenchMaker's problems, from result files of
pgvl-panda's `mbm_plan` example and of bench/vamp/mbm_vamp.py (several of each, from runs
alternated on one CPU): per set, the problems each solved (in every run), and the median and 95th
percentile of the planning time and of planning plus simplification, over the problems both
solved (each problem's time the median over the runs), with the pgvl/VAMP ratios; and the
median joint-space length of the simplified paths.

    python3 bench/vamp/compare.py --pgvl P1.json P2.json ... --vamp V1.json V2.json ...
"""

import argparse
import json
import statistics

import numpy as np

SETS = ["bookshelf_small", "bookshelf_tall", "bookshelf_thin", "box", "cage", "table_pick", "table_under_pick"]


def load(paths, kind):
    """{set: {id: [(plan_ns, simplify_ns, length) per run, None where unsolved]}}."""
    out = {}
    for path in paths:
        data = json.load(open(path))
        for name, rows in data["sets"].items():
            for r in rows:
                if kind == "vamp":
                    ok = bool(r.get("solved")) and r.get("simplify_ns") is not None
                    length = r.get("simplified_cost")
                else:
                    ok = bool(r.get("solved"))
                    length = r.get("length")
                value = (r["plan_ns"], r["simplify_ns"], length) if ok else None
                out.setdefault(name, {}).setdefault(r["id"], []).append(value)
    return out


def quantile(v, p):
    """The `p` quantile by the nearest rank."""
    v = sorted(v)
    rank = min(len(v), max(1, int(np.ceil(p * len(v)))))
    return v[rank - 1]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--pgvl", nargs="+", required=True)
    ap.add_argument("--vamp", nargs="+", required=True)
    args = ap.parse_args()
    ours, theirs = load(args.pgvl, "pgvl"), load(args.vamp, "vamp")
    head = ("| set | solved pgvl / VAMP | plan median pgvl / VAMP (µs) | ratio | plan p95 pgvl / VAMP (µs) | ratio "
            "| plan + simplify median pgvl / VAMP (µs) | ratio | plan + simplify p95 (µs) | ratio "
            "| simplified length median pgvl / VAMP (rad) |")
    print(head)
    print("|" + "---|" * (head.count("|") - 1))
    totals = {"p": [], "v": [], "ps": [], "vs": [], "lo": [], "lt": []}
    for name in SETS:
        o, t = ours.get(name, {}), theirs.get(name, {})
        solved_o = [i for i, runs in o.items() if all(runs)]
        solved_t = [i for i, runs in t.items() if all(runs)]
        both = sorted(set(solved_o) & set(solved_t))

        def med(runs, k):
            return statistics.median(r[k] for r in runs)

        p = [med(o[i], 0) / 1e3 for i in both]
        v = [med(t[i], 0) / 1e3 for i in both]
        ps = [(med(o[i], 0) + med(o[i], 1)) / 1e3 for i in both]
        vs = [(med(t[i], 0) + med(t[i], 1)) / 1e3 for i in both]
        totals["lo"] += [med(o[i], 2) for i in both]
        totals["lt"] += [med(t[i], 2) for i in both]
        lo = statistics.median(med(o[i], 2) for i in both)
        lt = statistics.median(med(t[i], 2) for i in both)
        for k, x in zip(("p", "v", "ps", "vs"), (p, v, ps, vs)):
            totals[k] += x
        row = [name, f"{len(solved_o)} / {len(solved_t)}"]
        for a, b in ((p, v), (ps, vs)):
            for q in (0.5, 0.95):
                qa, qb = quantile(a, q), quantile(b, q)
                row += [f"{qa:.0f} / {qb:.0f}", f"{qa / qb:.1f}×"]
        row.append(f"{lo:.2f} / {lt:.2f}")
        print("| " + " | ".join(row) + " |")
    row = ["all", f"{sum(len([i for i, r in ours.get(n, {}).items() if all(r)]) for n in SETS)} / "
                  f"{sum(len([i for i, r in theirs.get(n, {}).items() if all(r)]) for n in SETS)}"]
    for a, b in ((totals["p"], totals["v"]), (totals["ps"], totals["vs"])):
        for q in (0.5, 0.95):
            qa, qb = quantile(a, q), quantile(b, q)
            row += [f"{qa:.0f} / {qb:.0f}", f"{qa / qb:.1f}×"]
    row.append(f"{statistics.median(totals['lo']):.2f} / {statistics.median(totals['lt']):.2f}")
    print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
