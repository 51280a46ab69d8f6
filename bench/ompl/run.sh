#!/usr/bin/env bash
# Compare pgvl's RRT-Connect (`pgvl plan`) with OMPL 1.5's RRTConnect on the same problems.
#
#   bench/ompl/run.sh [PROBLEMS.json]
#
# Environment: PGVL (default target/release/pgvl), COUNT (200) and SEED (0) for a generated
# problem set, REPEATS (5), TIME_LIMIT (5 s per problem), OUT (target/ompl-bench).
# Installs nothing: needs libompl-dev, nlohmann-json3-dev, g++ and python3 (stdlib only).
set -euo pipefail

cd "$(dirname "$0")/../.."
PGVL=${PGVL:-target/release/pgvl}
COUNT=${COUNT:-200}
SEED=${SEED:-0}
REPEATS=${REPEATS:-5}
TIME_LIMIT=${TIME_LIMIT:-5}
OUT=${OUT:-target/ompl-bench}
SRC=bench/ompl/rrt_connect_ompl.cpp
BIN=$OUT/rrt_connect_ompl

missing=()
dpkg-query -W -f='${Status}' libompl-dev 2>/dev/null | grep -q "ok installed" || missing+=(libompl-dev)
[ -f /usr/include/nlohmann/json.hpp ] || missing+=(nlohmann-json3-dev)
command -v g++ >/dev/null || missing+=(g++)
command -v python3 >/dev/null || missing+=(python3)
if [ ${#missing[@]} -gt 0 ]; then
    echo "missing: ${missing[*]}; install with:" >&2
    echo "  apt-get install -y --no-install-recommends ${missing[*]}" >&2
    exit 1
fi
if [ ! -x "$PGVL" ]; then
    echo "no pgvl binary at $PGVL (cargo build --release -p pgvl, or set PGVL)" >&2
    exit 1
fi
echo "OMPL package: libompl-dev $(dpkg-query -W -f='${Version}' libompl-dev)" >&2

mkdir -p "$OUT"
# Debian bookworm's ompl.pc is unusable (-L_link_dirs-NOTFOUND, and it names libboost_*.so dev
# links that libompl-dev does not pull in), so the paths are spelled out. libompl.so brings its own
# Boost libraries; the program links none directly.
if [ ! -x "$BIN" ] || [ "$SRC" -nt "$BIN" ]; then
    echo "building $BIN" >&2
    g++ -O2 -std=c++17 -I/usr/include/ompl-1.5 -I/usr/include/eigen3 "$SRC" -o "$BIN" -lompl
fi

if [ $# -ge 1 ]; then
    PROBLEMS=$1
else
    PROBLEMS=$OUT/problems-n$COUNT-s$SEED.json
    [ -f "$PROBLEMS" ] || "$PGVL" problems --out "$PROBLEMS" --count "$COUNT" --seed "$SEED" --quiet
fi
echo "problems: $PROBLEMS; $REPEATS repeats; time limit $TIME_LIMIT s" >&2

# Interleave the planners within each repeat so that machine load hits them alike.
for r in $(seq 0 $((REPEATS - 1))); do
    "$PGVL" --threads 1 plan --problems "$PROBLEMS" --out "$OUT/pgvl-raw-$r.jsonl" \
        --seed "$r" --time-limit "$TIME_LIMIT" --checker scalar --force --quiet
    "$BIN" --problems "$PROBLEMS" --out "$OUT/ompl-raw-$r.jsonl" --seed $((r + 1)) --time-limit "$TIME_LIMIT"
    "$PGVL" --threads 1 plan --problems "$PROBLEMS" --out "$OUT/pgvlb-raw-$r.jsonl" \
        --seed "$r" --time-limit "$TIME_LIMIT" --checker batched --force --quiet
    "$PGVL" --threads 1 plan --problems "$PROBLEMS" --out "$OUT/pgvlc-raw-$r.jsonl" \
        --seed "$r" --time-limit "$TIME_LIMIT" --checker certified --force --quiet
    "$PGVL" --threads 1 plan --problems "$PROBLEMS" --out "$OUT/pgvl-shortcut-$r.jsonl" \
        --seed "$r" --time-limit "$TIME_LIMIT" --checker scalar --shortcut --force --quiet
    "$PGVL" --threads 1 plan --problems "$PROBLEMS" --out "$OUT/pgvlb-shortcut-$r.jsonl" \
        --seed "$r" --time-limit "$TIME_LIMIT" --checker batched --shortcut --force --quiet
    "$PGVL" --threads 1 plan --problems "$PROBLEMS" --out "$OUT/pgvlc-shortcut-$r.jsonl" \
        --seed "$r" --time-limit "$TIME_LIMIT" --checker certified --shortcut --force --quiet
    "$PGVL" --threads 1 plan --problems "$PROBLEMS" --out "$OUT/pgvlc-shortest-$r.jsonl" \
        --seed "$r" --time-limit "$TIME_LIMIT" --checker certified --shortest --force --quiet
    "$BIN" --problems "$PROBLEMS" --out "$OUT/ompl-shortcut-$r.jsonl" --seed $((r + 1)) \
        --time-limit "$TIME_LIMIT" --shortcut
    # Not OMPL's defaults: pgvl's linear-scan nearest neighbour and in-order motion checks.
    "$BIN" --problems "$PROBLEMS" --out "$OUT/omplpg-raw-$r.jsonl" --seed $((r + 1)) \
        --time-limit "$TIME_LIMIT" --nn linear --motion-check linear
done

# Every path, ours and OMPL's, re-checked with the C++ copy of the geometry.
for f in "$OUT"/{pgvl,pgvlb,pgvlc,ompl}-{raw,shortcut}-*.jsonl "$OUT"/pgvlc-shortest-*.jsonl "$OUT"/omplpg-raw-*.jsonl; do
    "$BIN" --problems "$PROBLEMS" --check "$f" | tee "${f%.jsonl}.check" >&2 || true
done

python3 - "$OUT" "$REPEATS" <<'EOF'
import json, statistics, sys

out, repeats = sys.argv[1], int(sys.argv[2])

def pct(xs, p):
    xs = sorted(xs)
    k = (len(xs) - 1) * p / 100
    lo, hi = int(k), min(int(k) + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)

rows = {}
for name, label in [("pgvl-raw", "pgvl RRT-Connect, scalar checker"),
                    ("pgvlb-raw", "pgvl RRT-Connect, batched checker"),
                    ("pgvlc-raw", "pgvl RRT-Connect, certified checker"), ("ompl-raw", "OMPL RRTConnect"),
                    ("pgvl-shortcut", "pgvl RRT-Connect + shortcut, scalar"),
                    ("pgvlb-shortcut", "pgvl RRT-Connect + shortcut, batched"),
                    ("pgvlc-shortcut", "pgvl RRT-Connect + shortcut, certified"),
                    ("pgvlc-shortest", "pgvl --shortest (8 runs + 2 lattices, certified)"),
                    ("ompl-shortcut", "OMPL RRTConnect + shortcutPath/reduceVertices"),
                    ("omplpg-raw", "OMPL RRTConnect, linear NN + in-order motion check")]:
    runs = []
    for r in range(repeats):
        res = [json.loads(l) for l in open(f"{out}/{name}-{r}.jsonl") if l.strip()]
        t = [x["time_ms"] for x in res]
        lens = [x["path_length"] for x in res if x["solved"]]
        check = open(f"{out}/{name}-{r}.check").read()
        valid = int(check.split(" paths valid")[0].split()[-1])
        runs.append(dict(n=len(res), solved=sum(x["solved"] for x in res), valid=valid, med=statistics.median(t), mean=statistics.mean(t),
                         p90=pct(t, 90), max=max(t), len=statistics.mean(lens) if lens else float("nan")))
    med = lambda k: statistics.median(run[k] for run in runs)
    rows[name] = dict(label=label, runs=runs, med=med("med"), mean=med("mean"), p90=med("p90"), max=med("max"),
                      len=statistics.mean(run["len"] for run in runs),
                      solved="/".join(sorted({f"{run['solved']}" for run in runs})) + f"/{runs[0]['n']}",
                      valid="/".join(str(run["valid"]) for run in runs),
                      spread=(min(run["med"] for run in runs), max(run["med"] for run in runs)))

print(f"\nmedian over {repeats} repeats of each run's median / p90 / max / mean; mean path length over solved "
      "problems, averaged over repeats; range = lowest and highest per-run median; paths valid = solved "
      "paths that pass pgvl's motion check at the set's resolution, per repeat; per repeat = our run's "
      "median / the same repeat's OMPL median, each repeat (the median of them in bold)\n")
print("| planner | solved/N | paths valid | median time_ms | range of medians | p90 | max | mean time_ms | mean path length | our median / OMPL median | per repeat |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for name in ["pgvl-raw", "pgvlb-raw", "pgvlc-raw", "ompl-raw", "pgvl-shortcut", "pgvlb-shortcut", "pgvlc-shortcut",
             "pgvlc-shortest", "ompl-shortcut", "omplpg-raw"]:
    row = rows[name]
    other = ("ompl-" + name.split("-", 1)[1]).replace("shortest", "shortcut") if name.startswith("pgvl") else None
    ratio = f"{row['med'] / rows[other]['med']:.2f}" if other else ""
    per_repeat = ""
    if other:
        r = [a["med"] / b["med"] for a, b in zip(row["runs"], rows[other]["runs"])]
        per_repeat = " ".join(f"{x:.3f}" for x in r) + f" (**{statistics.median(r):.3f}**)"
    print(f"| {row['label']} | {row['solved']} | {row['valid']} | {row['med']:.3f} | {row['spread'][0]:.3f}-{row['spread'][1]:.3f} "
          f"| {row['p90']:.3f} | {row['max']:.2f} | {row['mean']:.3f} | {row['len']:.3f} | {ratio} | {per_repeat} |")
EOF
