#!/usr/bin/env bash
# Two-thread speed-up of a whole training stage, trained as `pgvl reproduce` trains it, for one or
# more pgvl binaries (for example the release builds of two commits). On the grid's paper-scale
# datasets (`pgvl generate grid`, with π_mp and the autoencoder trained one epoch each as the
# `--init` checkpoints: a step's work does not depend on the weights), each round trains the
# stage once per binary and thread count (1 and 2) and takes the median epoch's samples/s from
# its `metrics.jsonl`. The order of a round's runs rotates over four orders (one thread first or
# two, the binaries as given or reversed), since on this machine the later runs of a round are
# often the faster ones. Prints, per binary, the median one- and two-thread samples/s, the median
# and range of each round's two-thread rate over its one-thread rate and the rounds at 1.7× or
# more; with several binaries, also each one's rate over the first's in the same round.
#
#   cargo build --release && ROUNDS=14 bench/stage_scaling.sh target/release/pgvl [OTHER_PGVL...]
#
# STAGE picks the stage: e2e (`train visuomotor --variant e2e/y`, the default) or autoencoder;
# EPOCHS its epochs per run (default 3).
set -euo pipefail
cd "$(dirname "$0")/.."
ROUNDS=${ROUNDS:-14}
EPOCHS=${EPOCHS:-3}
STAGE=${STAGE:-e2e}
if [ "$#" -eq 0 ]; then
    set -- target/release/pgvl
fi
case "$STAGE" in
    e2e) stage=(train visuomotor --variant e2e/y --set "e2e.epochs=$EPOCHS") ;;
    autoencoder) stage=(train autoencoder --set "fit.epochs=$EPOCHS") ;;
    *) echo "STAGE must be e2e or autoencoder, not '$STAGE'" >&2; exit 2 ;;
esac
dir=$(mktemp -d)
trap 'rm -rf "$dir"' EXIT

"$1" -q generate grid --out "$dir/data" >/dev/null
"$1" -q train policy --data "$dir/data" --out "$dir/policy" --set fit.epochs=1 >/dev/null
"$1" -q train autoencoder --data "$dir/data" --out "$dir/ae" --set fit.epochs=1 >/dev/null
for ((r = 1; r <= ROUNDS; r++)); do
    threads=(1 2)
    bins=("$@")
    if (((r - 1) % 2 == 1)); then threads=(2 1); fi
    if (((r - 1) / 2 % 2 == 1)); then
        bins=()
        for ((i = $#; i >= 1; i--)); do bins+=("${!i}"); done
    fi
    for bin in "${bins[@]}"; do
        for t in "${threads[@]}"; do
            "$bin" -q --threads "$t" "${stage[@]}" --data "$dir/data" --out "$dir/run" --force \
                --init "$dir/policy" --init "$dir/ae" >/dev/null
            python3 - "$dir/run/metrics.jsonl" "$bin" "$r" "$t" >>"$dir/lines.jsonl" <<'PY'
import json, statistics, sys
rates = [json.loads(line)["samples_per_s"] for line in open(sys.argv[1])]
print(json.dumps({"binary": sys.argv[2], "round": int(sys.argv[3]), "threads": int(sys.argv[4]),
                  "samples_per_s": statistics.median(rates)}))
PY
        done
    done
    echo "round $r of $ROUNDS done" >&2
done

python3 - "$dir/lines.jsonl" <<'PY'
import json, statistics, sys
from collections import defaultdict
runs = defaultdict(dict)
for line in open(sys.argv[1]):
    d = json.loads(line)
    runs[(d["binary"], d["round"])][d["threads"]] = d["samples_per_s"]
binaries = list(dict.fromkeys(b for b, _ in runs))
print("| binary | 1 thread samples/s | 2 threads samples/s | 2 threads / 1, median (range) | rounds at 1.7× or more |")
print("|---|---|---|---|---|")
for binary in binaries:
    rounds = [v for (b, _), v in sorted(runs.items()) if b == binary]
    ratio = [r[2] / r[1] for r in rounds]
    print(f"| {binary} | {statistics.median(r[1] for r in rounds):,.0f} | "
          f"{statistics.median(r[2] for r in rounds):,.0f} | {statistics.median(ratio):.2f}× "
          f"({min(ratio):.2f}-{max(ratio):.2f}) | {sum(q >= 1.7 for q in ratio)} of {len(ratio)} |")
if len(binaries) > 1:
    print()
    print(f"| binary | threads | samples/s over {binaries[0]}'s in the same round, median (range) | faster in |")
    print("|---|---|---|---|")
    n_rounds = max(r for _, r in runs)
    for binary in binaries[1:]:
        for t in (1, 2):
            q = [runs[(binary, r)][t] / runs[(binaries[0], r)][t] for r in range(1, n_rounds + 1)]
            print(f"| {binary} | {t} | {statistics.median(q):.3f} ({min(q):.3f}-{max(q):.3f}) | "
                  f"{sum(x > 1 for x in q)} of {len(q)} rounds |")
PY
