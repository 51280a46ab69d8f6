#!/usr/bin/env bash
# Steps the reacher's MJCF with the same commands through pgvl-mujoco (Rust, mujoco-rs) and through
# MuJoCo's Python bindings, one thread each, and prints physics and control steps per CPU-second.
#
#   bench/mujoco_compare.sh [EPISODES [STEPS [SUBSTEPS]]]      (defaults 1000 50 5)
#
# Needs `cargo setup-mujoco` (for Rust) and `pip install mujoco==3.17.0` (for Python; set PYTHON
# to use another interpreter). The checksums must agree: both run the same physics.
set -euo pipefail
cd "$(dirname "$0")/.."
episodes=${1:-1000} steps=${2:-50} substeps=${3:-5}
python=${PYTHON:-python3}

if ! "$python" -c "import mujoco" 2>/dev/null; then
    echo "mujoco_compare.sh: $python lacks MuJoCo's bindings: pip install mujoco==3.17.0" >&2
    exit 1
fi
cargo build --quiet --release -p pgvl-mujoco --features mujoco --example bench_steps
target_dir=${CARGO_TARGET_DIR:-target}

rust=$("$target_dir/release/examples/bench_steps" "$episodes" "$steps" "$substeps")
py=$("$python" bench/mujoco_python.py --episodes "$episodes" --steps "$steps" --substeps "$substeps")
py_nstep=$("$python" bench/mujoco_python.py --episodes "$episodes" --steps "$steps" --substeps "$substeps" --nstep)

field() { tr ' ' '\n' <<<"$1" | sed -n "s/^$2=//p"; }
rust_rate=$(field "$rust" physics_steps_per_s)
printf '%d episodes x %d control steps x %d physics steps, one thread, rates per CPU-second\n' \
    "$episodes" "$steps" "$substeps"
printf '%-14s %16s %16s %10s  %s\n' runner physics_steps/s control_steps/s rust/this checksum
for line in "$rust" "$py" "$py_nstep"; do
    rate=$(field "$line" physics_steps_per_s)
    printf '%-14s %16s %16s %10s  %s\n' "${line%% *}" "$rate" "$(field "$line" control_steps_per_s)" \
        "$(awk -v a="$rust_rate" -v b="$rate" 'BEGIN { printf "%.2f", a / b }')" "$(field "$line" checksum)"
done
if [[ $(field "$rust" checksum) != $(field "$py" checksum) || $(field "$py" checksum) != $(field "$py_nstep" checksum) ]]; then
    echo "warning: the checksums differ: the runs did not compute the same trajectories" >&2
fi
