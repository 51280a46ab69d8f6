#!/usr/bin/env bash
# Training throughput of pgvl against PyTorch on the same networks and data, both worlds, one and
# two threads, the two frameworks alternated ROUNDS times (this machine's speed drifts); prints
# the median samples/s of each, their ratio, pgvl's two-thread gain (the median and range over the
# rounds of each round's two-thread rate over its one-thread rate), pgvl's GFLOP/s and its share
# of the nominal peak.
#
#   cargo build --release && pip install torch && ROUNDS=3 bench/train_compare.sh
#
# PGVL (default target/release/pgvl) names the binary, STEPS the timed steps per network.
set -euo pipefail
cd "$(dirname "$0")/.."
PGVL=${PGVL:-target/release/pgvl}
ROUNDS=${ROUNDS:-3}
STEPS=${STEPS:-100}
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

"$PGVL" -q generate grid --out "$dir/grid" --set splits.plan.episodes=2000 \
    --set splits.demo.episodes=500 --set splits.auto.images=5000 --set splits.test.episodes=10
"$PGVL" -q generate reacher --out "$dir/reacher" --set splits.plan.episodes=300 \
    --set splits.demo.episodes=200 --set splits.auto.images=3000 --set splits.test.episodes=10
for ((r = 1; r <= ROUNDS; r++)); do
    for world in grid reacher; do
        for t in 1 2; do
            "$PGVL" --threads "$t" bench train --data "$dir/$world" --steps "$STEPS" >>"$dir/lines.jsonl"
            python3 bench/pytorch_train.py --data "$dir/$world" --threads "$t" --steps "$STEPS" >>"$dir/lines.jsonl"
        done
    done
    echo "round $r of $ROUNDS done" >&2
done

python3 - "$dir/lines.jsonl" <<'PY'
import json, statistics, sys
from collections import defaultdict
rates, extra = defaultdict(list), {}
for line in open(sys.argv[1]):
    d = json.loads(line)
    fw = "pgvl" if d["framework"].startswith("pgvl") else "pytorch"
    key = (d["world"], d["image"], d["model"], d["threads"])
    rates[key + (fw,)].append(d["samples_per_s"])
    if fw == "pgvl":
        extra[key] = (d["flop_per_sample"], d.get("peak_gflops"))
print("| world | network | threads | pgvl samples/s | PyTorch samples/s | pgvl / PyTorch | pgvl 2 threads / 1 | pgvl GFLOP/s | share of peak |")
print("|---|---|---|---|---|---|---|---|---|")
med = lambda key, fw: statistics.median(rates[key + (fw,)])
for key in sorted(extra):
    world, side, model, t = key
    p, q = med(key, "pgvl"), med(key, "pytorch")
    one = (world, side, model, 1)
    scaling = ""
    if t == 2 and one in extra:
        # Each round's two-thread rate over the same round's one-thread rate (the two runs are
        # adjacent, so the machine's drift between rounds cancels), then their median and range.
        per_round = [b / a for a, b in zip(rates[one + ("pgvl",)], rates[key + ("pgvl",)])]
        scaling = f"{statistics.median(per_round):.2f}× ({min(per_round):.2f}-{max(per_round):.2f})"
    flop, peak = extra[key]
    g = p * flop / 1e9
    share = f"{100 * g / peak:.0f} %" if peak else "-"
    print(f"| {world} {side}×{side} | {model} | {t} | {p:,.0f} | {q:,.0f} | {p / q:.2f}× | {scaling} | {g:.1f} | {share} |")
PY
