"""How the Panda's rollouts touch the scene: a policy, or driving straight at the goal.

    python scripts/panda_contacts.py DATA [CHECKPOINT]

DATA is a `pgvl generate panda` folder (its `test.safetensors` is read) and CHECKPOINT a π_mp
checkpoint from `pgvl train policy` on the Panda; without it the action is `clip(goal - x, ±0.1)`,
the arm driven straight at its goal with no planner. Every test trajectory is rolled out from its
first state for the fixed horizon (the longest test trajectory + 10 steps, as `pgvl eval`'s
horizon rollout) through the `pgvl` Python package (`pgvl/Panda-v0`, `pgvl.Policy`). The world
reports a contact on every step whose motion touches an obstacle or the arm itself and lets the
arm go on, so a rollout can reach its goal through an obstacle.

Printed: the share of rollouts that end within the goal tolerance (0.05 rad), that touch anything,
that do both without a contact (success without collision), and, over the rollouts that touch,
how many of their steps do (a graze touches on one or two steps; a path through an obstacle on
many). Needs the `pgvl` wheel, gymnasium and safetensors (docs/python.md, "Install").
"""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
from safetensors.numpy import load_file

import pgvl


def main() -> None:
    if len(sys.argv) not in (2, 3):
        sys.exit(__doc__)
    data = Path(sys.argv[1])
    path = data / "test.safetensors" if data.is_dir() else data
    if not path.is_file():
        sys.exit(f"{path}: expected a Panda dataset folder holding test.safetensors")
    t = load_file(str(path))
    offsets, x, y, x_next = t["episode_offsets"], t["x"], t["y"], t["x_next"]
    lengths = np.diff(offsets)
    horizon = int(lengths.max()) + 10
    env = gym.make("pgvl/Panda-v0").unwrapped
    policy = pgvl.Policy.load(sys.argv[2]) if len(sys.argv) == 3 else None
    success, touched, steps_touching = [], [], []
    for e in range(len(lengths)):
        env.reset(seed=0)
        env.set_state(x[offsets[e]], y[offsets[e]])
        obs = env._observation()
        contacts = 0
        for _ in range(horizon):
            if policy is None:
                u = np.clip(obs["goal"] - obs["x"], -0.1, 0.1)
            else:
                u = policy.act(obs)
            obs, _, _, _, info = env.step(u)
            contacts += bool(info["collided"])
        end = x_next[offsets[e + 1] - 1]
        success.append(float(np.linalg.norm(obs["x"] - end)) <= env.success_threshold)
        touched.append(contacts > 0)
        if contacts:
            steps_touching.append(contacts)
    s, c = np.array(success), np.array(touched)
    what = sys.argv[2] if policy is not None else "straight at the goal"
    print(f"{what}: {len(s)} rollouts of {horizon} steps")
    print(f"  success {100 * s.mean():.1f} %, collided {100 * c.mean():.1f} %, success without collision {100 * (s & ~c).mean():.1f} %")
    if steps_touching:
        q = np.quantile(steps_touching, [0.25, 0.5, 0.75, 0.9])
        print(
            f"  steps touching, over the {len(steps_touching)} rollouts that touch: quartiles {q[0]:.0f} / {q[1]:.0f} / {q[2]:.0f},"
            f" 90th percentile {q[3]:.0f}; {sum(n <= 2 for n in steps_touching)} touch on one or two steps"
        )


if __name__ == "__main__":
    main()
