"""The peer a Python user would write: the reacher's MJCF stepped by MuJoCo's own Python bindings.

    python3 bench/mujoco_python.py [--episodes 1000] [--steps 50] [--substeps 5] [--nstep]

Needs the bindings of the MuJoCo release pgvl-mujoco links: `pip install mujoco==3.17.0`.
Runs the same command sequence as `cargo run --release -p pgvl-mujoco --features mujoco --example
bench_steps` on one thread: episode e starts at rest at q0[j] = 0.5 sin(0.7 e + j) and commands
target[j] = clip(q0[j] + 0.9 sin(0.05 (k + 1)(j + 1) + 0.1 e)) at control step k, clipped to the joint
limits. Prints one line of key=value pairs: physics and control steps per CPU-second and a checksum
(the sum of every episode's final angles) that must equal the Rust example's.
With --nstep, one mj_step call advances all substeps (MuJoCo's `nstep` argument).
Not part of the program: a benchmark peer only.
"""

import argparse
import math
import sys
import time
from pathlib import Path

try:
    import mujoco
except ImportError:
    sys.exit("mujoco_python.py: the MuJoCo Python bindings are missing: pip install mujoco==3.17.0")

MJCF = Path(__file__).resolve().parent.parent / "assets" / "reacher3.xml"
LIMITS = (3.14159265, 2.5, 2.5)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--substeps", type=int, default=5)
    parser.add_argument("--nstep", action="store_true", help="one mj_step(m, d, nstep) per control step")
    args = parser.parse_args()
    if mujoco.__version__ != "3.17.0":
        print(f"warning: mujoco {mujoco.__version__} is not the 3.17.0 pgvl-mujoco links", file=sys.stderr)

    model = mujoco.MjModel.from_xml_path(str(MJCF))
    data = mujoco.MjData(model)
    step, substeps = mujoco.mj_step, args.substeps

    wall, cpu = time.perf_counter(), time.process_time()
    checksum = 0.0
    for e in range(args.episodes):
        q0 = [0.5 * math.sin(0.7 * e + j) for j in range(3)]
        mujoco.mj_resetData(model, data)
        data.qpos[:] = q0
        data.ctrl[:] = q0
        mujoco.mj_forward(model, data)
        for k in range(args.steps):
            target = [
                min(max(q0[j] + 0.9 * math.sin(0.05 * (k + 1.0) * (j + 1.0) + 0.1 * e), -LIMITS[j]), LIMITS[j])
                for j in range(3)
            ]
            data.ctrl[:] = target
            if args.nstep:
                step(model, data, substeps)
            else:
                for _ in range(substeps):
                    step(model, data)
        checksum += float(sum(data.qpos))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    control = args.episodes * args.steps
    physics = control * substeps
    name = "python-nstep" if args.nstep else "python"
    print(
        f"{name} episodes={args.episodes} control_steps={control} physics_steps={physics} "
        f"wall_s={wall:.3f} cpu_s={cpu:.3f} physics_steps_per_s={physics / cpu:.0f} "
        f"control_steps_per_s={control / cpu:.0f} checksum={checksum!r}"
    )


if __name__ == "__main__":
    main()
