#!/usr/bin/env bash
# Two-thread speed-up of one network's training for one or more pgvl binaries (builds that have
# `bench train --model`, for example those of two commits), alternated ROUNDS times because this machine's speed drifts. Each round
# runs, for every binary, `bench train` on one thread and then on two; prints, per binary, the
# median one- and two-thread samples/s and the median and range of each round's two-thread rate
# over the same round's one-thread rate, for both rates `bench train` reports (`samples_per_s`,
# over the steps' total time, and `samples_per_s_median`, over the median step's); with several
# binaries, also each one's rate over the first's in the same round, per thread count.
#
#   cargo build --release && ROUNDS=12 bench/thread_scaling.sh target/release/pgvl [OTHER_PGVL...]
#
# MODEL picks the network (visuomotor, autoencoder or policy; default visuomotor), WORLD the
# dataset (grid or reacher; default grid), STEPS the timed steps per run (default 500). With
# ALTERNATE=N each round runs every binary once, as `bench train --alternate N` (one training run
# whose one- and two-thread pools take turns of N steps, so the drift falls on both alike)
# instead of one run per thread count; the binaries must have that flag. LINES=FILE keeps the
# runs' JSON lines (with "binary" and "round" added) in FILE.
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${ROUNDS:-12}
STEPS=${STEPS:-500}
MODEL=${MODEL:-visuomotor}
WORLD=${WORLD:-grid}
ALTERNATE=${ALTERNATE:-}
LINES=${LINES:-}
if [ "$#" -eq 0 ]; then
    set -- target/release/pgvl
fi
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

if [ "$WORLD" = grid ]; then
    "$1" -q generate grid --out "$dir/data" --set splits.plan.episodes=2000 \
        --set splits.demo.episodes=500 --set splits.auto.images=5000 --set splits.test.episodes=10
else
    "$1" -q generate reacher --out "$dir/data" --set splits.plan.episodes=300 \
        --set splits.demo.episodes=200 --set splits.auto.images=3000 --set splits.test.episodes=10
fi
for ((r = 1; r <= ROUNDS; r++)); do
    for bin in "$@"; do
        if [ -n "$ALTERNATE" ]; then
            "$bin" bench train --data "$dir/data" --steps "$STEPS" --model "$MODEL" \
                --alternate "$ALTERNATE" |
                sed "s|^{|{\"binary\":\"$bin\",\"round\":$r,|" >>"$dir/lines.jsonl"
        else
            for t in 1 2; do
                "$bin" --threads "$t" bench train --data "$dir/data" --steps "$STEPS" --model "$MODEL" |
                    sed "s|^{|{\"binary\":\"$bin\",\"round\":$r,|" >>"$dir/lines.jsonl"
            done
        fi
    done
    echo "round $r of $ROUNDS done" >&2
done
if [ -n "$LINES" ]; then
    cp "$dir/lines.jsonl" "$LINES"
fi

python3 - "$dir/lines.jsonl" <<'PY'
import json, statistics, sys
from collections import defaultdict
runs = defaultdict(dict)
for line in open(sys.argv[1]):
    d = json.loads(line)
    runs[(d["binary"], d["round"])][d["threads"]] = d
print("| binary | rate | 1 thread samples/s | 2 threads samples/s | 2 threads / 1, median (range) |")
print("|---|---|---|---|---|")
for binary in dict.fromkeys(b for b, _ in runs):
    rounds = [v for (b, _), v in sorted(runs.items()) if b == binary]
    for key in ("samples_per_s", "samples_per_s_median"):
        one = [r[1][key] for r in rounds]
        two = [r[2][key] for r in rounds]
        ratio = [b / a for a, b in zip(one, two)]
        print(f"| {binary} | {key} | {statistics.median(one):,.0f} | {statistics.median(two):,.0f} | "
              f"{statistics.median(ratio):.2f}× ({min(ratio):.2f}-{max(ratio):.2f}) |")
binaries = list(dict.fromkeys(b for b, _ in runs))
if len(binaries) > 1:
    print()
    print(f"| binary | threads | samples/s over {binaries[0]}'s in the same round, median (range) | faster in |")
    print("|---|---|---|---|")
    n_rounds = max(r for _, r in runs)
    for binary in binaries[1:]:
        for t in (1, 2):
            q = [runs[(binary, r)][t]["samples_per_s"] / runs[(binaries[0], r)][t]["samples_per_s"]
                 for r in range(1, n_rounds + 1)]
            print(f"| {binary} | {t} | {statistics.median(q):.3f} ({min(q):.3f}-{max(q):.3f}) | "
                  f"{sum(x > 1 for x in q)} of {len(q)} rounds |")
PY
