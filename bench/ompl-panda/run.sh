#!/usr/bin/env bash
# OMPL's RRTConnect with pgvl's Panda checker against pgvl's RRT-Connect (and VAMP, where
# bench/vamp has built it), on MotionBenchMaker's problems, alternated, each run on one CPU.
#
#   bench/ompl-panda/run.sh MBM.json [ROUNDS]      # MBM.json from scripts/mbm_to_json.py
#
# Needs libompl-dev and nlohmann-json3-dev (Debian), g++, python3 with numpy; VAMP's Python at
# $VAMP_PYTHON (default /tmp/vamp-venv/bin/python) is used when it exists. Writes into $OUT
# (default target/ompl-panda) and prints bench/ompl-panda/compare.py's table.
set -euo pipefail
cd "$(dirname "$0")/../.."
mbm=${1:?usage: run.sh MBM.json [ROUNDS]}
rounds=${2:-2}
out=${OUT:-target/ompl-panda}
vamp=${VAMP_PYTHON:-/tmp/vamp-venv/bin/python}
mkdir -p "$out"
for h in /usr/include/ompl-1.5 /usr/include/nlohmann/json.hpp; do
  [[ -e $h ]] || { echo "missing $h: apt-get install -y --no-install-recommends libompl-dev nlohmann-json3-dev" >&2; exit 2; }
done
cargo build --release -p pgvl-panda-capi -p pgvl-panda --examples
g++ -O2 -std=c++17 -I/usr/include/ompl-1.5 -I/usr/include/eigen3 bench/ompl-panda/rrt_connect_panda.cpp \
  -o "$out/rrt_connect_panda" -lompl -L target/release -lpgvl_panda_capi -Wl,-rpath,"$(pwd)/target/release"
args=()
for r in $(seq 1 "$rounds"); do
  taskset -c 1 target/release/examples/mbm_plan "$mbm" "$out/pgvl_$r.json" > /dev/null
  taskset -c 1 "$out/rrt_connect_panda" "$mbm" "$out/ompl_discrete_$r.json" discrete > /dev/null
  taskset -c 1 "$out/rrt_connect_panda" "$mbm" "$out/ompl_pgvl_$r.json" pgvl > /dev/null
  args+=("pgvl=$out/pgvl_$r.json" "OMPL=$out/ompl_discrete_$r.json" "OMPL + pgvl motions=$out/ompl_pgvl_$r.json")
  if [[ -x $vamp ]]; then
    "$vamp" bench/vamp/mbm_vamp.py --cpu 1 --out "$out/vamp_$r.json" > /dev/null 2>&1
    args+=("VAMP=$out/vamp_$r.json")
  fi
done
python3 bench/ompl-panda/compare.py "${args[@]}"
