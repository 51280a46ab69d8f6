"""Steps per second of pgvl's vector environments from Python against pure numpy peers.

The peers are Gymnasium vector environments of the same worlds written in numpy, vectorised
over the sub-environments (what a Python user would write instead): the grid (32×32 image, the
robot and goal squares, moves clipped to the grid) and the reacher on the kinematic arm (64×64
image, three anti-aliased capsules and the goal disc drawn as distance fields, joint steps
clipped to `max_step` and the joint limits). Both sides return the same `Dict` observation with
the image, and autoreset at the goal.

    pip install ./crates/pgvl-py && python bench/python_envs.py [--envs 64] [--steps 2000] [--repeats 3]

Each repeat times pgvl and the peer back to back, alternating which goes first; the table gives
the median steps per second (sub-environment steps) and the median and range of the repeats'
ratios.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import time

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

import pgvl

MOVES = pgvl.GRID_MOVES.astype(np.int64)


class _NumpyVec(VectorEnv):
    """What both numpy peers share: seeded resets and next-step autoreset at the goal. A peer
    sets `num_envs` and `autoreset` and defines `_new(mask)` (new episodes), `_obs()` and
    `_done()` (which sub-environments are at their goals)."""

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}

    def reset(self, *, seed=None, options=None):
        self.rng = np.random.default_rng(seed)
        self._new(np.ones(self.num_envs, bool))
        self.autoreset[:] = False
        return self._obs(), {}

    def _finish_step(self):
        """Starts new episodes where the last step ended one; the step's results."""
        self._new(self.autoreset)
        done = self._done() & ~self.autoreset
        self.autoreset = done
        return self._obs(), done.astype(np.float64), done, np.zeros(self.num_envs, bool), {"success": done}


class NumpyGridVec(_NumpyVec):
    """The paper's grid in numpy: x, goal in [margin, size-1-margin]², 5×5 squares."""

    def __init__(self, num_envs: int, size: int = 32, square: int = 5, margin: int = 2) -> None:
        self.num_envs, self.size, self.half, self.margin = num_envs, size, square // 2, margin
        inf = np.float32(np.inf)
        single = spaces.Dict(
            {
                "x": spaces.Box(-inf, inf, (2,), np.float32),
                "goal": spaces.Box(-inf, inf, (2,), np.float32),
                "image": spaces.Box(0, 255, (size, size, 1), np.uint8),
            }
        )
        self.single_observation_space, self.single_action_space = single, spaces.Discrete(9)
        self.observation_space = batch_space(single, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.rng = np.random.default_rng(0)
        self.robot = np.zeros((num_envs, 2), np.int64)
        self.goal = np.zeros((num_envs, 2), np.int64)
        self.autoreset = np.zeros(num_envs, bool)
        self.rows = np.arange(size)

    def _draw(self, cells: np.ndarray, value: int, image: np.ndarray) -> None:
        lo, hi = cells - self.half, cells + self.half
        c = (self.rows >= lo[:, 0:1]) & (self.rows <= hi[:, 0:1])  # [n, size] columns
        r = (self.rows >= lo[:, 1:2]) & (self.rows <= hi[:, 1:2])  # [n, size] rows
        image[r[:, :, None] & c[:, None, :]] = value

    def _obs(self):
        image = np.zeros((self.num_envs, self.size, self.size), np.uint8)
        self._draw(self.goal, 127, image)
        self._draw(self.robot, 255, image)
        return {"x": self.robot.astype(np.float32), "goal": self.goal.astype(np.float32), "image": image[..., None]}

    def _new(self, mask: np.ndarray) -> None:
        k = int(mask.sum())
        lo, hi = self.margin, self.size - 1 - self.margin
        self.robot[mask] = self.rng.integers(lo, hi + 1, (k, 2))
        goal = self.rng.integers(lo, hi + 1, (k, 2))
        same = np.all(goal == self.robot[mask], axis=1)
        goal[same, 0] = np.where(goal[same, 0] < hi, goal[same, 0] + 1, goal[same, 0] - 1)
        self.goal[mask] = goal

    def _done(self) -> np.ndarray:
        return np.all(self.robot == self.goal, axis=1)

    def step(self, actions):
        nxt = self.robot + MOVES[np.asarray(actions)]
        lo, hi = self.margin, self.size - 1 - self.margin
        ok = np.all((nxt >= lo) & (nxt <= hi), axis=1) & ~self.autoreset
        self.robot[ok] = nxt[ok]
        return self._finish_step()


class NumpyReacherVec(_NumpyVec):
    """The reacher on the kinematic arm in numpy, 64×64 images of anti-aliased capsules."""

    def __init__(self, num_envs: int, config: dict) -> None:
        r = config["reacher"]
        arm = r["arm"]
        self.num_envs = num_envs
        self.lengths = np.array(arm["link_lengths"])
        self.radius = arm["link_radius"]
        self.limits = np.array(arm["joint_limits"])
        self.max_step, self.tol, self.side = r["max_step"], r["goal_tolerance"], r["image_size"]
        extent = self.lengths.sum() + self.radius + 0.1
        self.scale = self.side / (2 * extent)
        centres = (np.arange(self.side) + 0.5) / self.scale - extent
        self.px, self.py = np.meshgrid(centres, -centres)  # plane coordinates of pixel centres
        j = len(self.lengths)
        inf = np.float32(np.inf)
        single = spaces.Dict(
            {
                "x": spaces.Box(-inf, inf, (j,), np.float32),
                "goal": spaces.Box(-inf, inf, (j,), np.float32),
                "image": spaces.Box(0, 255, (self.side, self.side, 1), np.uint8),
            }
        )
        m = np.float32(self.max_step)
        self.single_observation_space = single
        self.single_action_space = spaces.Box(-m, m, (j,), np.float32)
        self.observation_space = batch_space(single, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.q = np.zeros((num_envs, j))
        self.goal = np.zeros((num_envs, j))
        self.autoreset = np.zeros(num_envs, bool)
        self.rng = np.random.default_rng(0)

    def _points(self, q: np.ndarray) -> np.ndarray:
        """Joint positions `[n, links + 1, 2]`, the base first."""
        angles = np.cumsum(q, axis=1)
        steps = np.stack([np.cos(angles), np.sin(angles)], axis=2) * self.lengths[None, :, None]
        return np.concatenate([np.zeros((len(q), 1, 2)), np.cumsum(steps, axis=1)], axis=1)

    def _coverage(self, d: np.ndarray, r: float) -> np.ndarray:
        return np.clip((r - d) * self.scale + 0.5, 0.0, 1.0)

    def _obs(self):
        image = np.zeros((self.num_envs, self.side, self.side))
        tip = self._points(self.goal)[:, -1]
        d = np.hypot(self.px[None] - tip[:, 0, None, None], self.py[None] - tip[:, 1, None, None])
        a = self._coverage(d, 0.15)
        image = image * (1 - a) + 127 * a
        pts = self._points(self.q)
        dist = np.full(image.shape, np.inf)
        for k in range(len(self.lengths)):
            p0, p1 = pts[:, k, :, None, None], pts[:, k + 1, :, None, None]
            v = p1 - p0
            wx, wy = self.px[None] - p0[:, 0], self.py[None] - p0[:, 1]
            t = np.clip((wx * v[:, 0] + wy * v[:, 1]) / (v[:, 0] ** 2 + v[:, 1] ** 2), 0.0, 1.0)
            dist = np.minimum(dist, np.hypot(wx - t * v[:, 0], wy - t * v[:, 1]))
        a = self._coverage(dist, self.radius)
        image = image * (1 - a) + 255 * a
        return {
            "x": self.q.astype(np.float32),
            "goal": self.goal.astype(np.float32),
            "image": np.rint(image).astype(np.uint8)[..., None],
        }

    def _new(self, mask: np.ndarray) -> None:
        k = int(mask.sum())
        lo, hi = self.limits[:, 0], self.limits[:, 1]
        self.q[mask] = self.rng.uniform(lo, hi, (k, len(lo)))
        self.goal[mask] = self.rng.uniform(lo, hi, (k, len(lo)))

    def _done(self) -> np.ndarray:
        return np.linalg.norm(self.q - self.goal, axis=1) <= self.tol

    def step(self, actions):
        u = np.clip(np.asarray(actions, dtype=np.float64), -self.max_step, self.max_step)
        live = ~self.autoreset
        self.q[live] = np.clip(self.q[live] + u[live], self.limits[:, 0], self.limits[:, 1])
        return self._finish_step()


def rate(env, steps: int, seed: int) -> float:
    env.reset(seed=seed)
    env.action_space.seed(seed)
    actions = [env.action_space.sample() for _ in range(64)]
    t0 = time.perf_counter()
    for i in range(steps):
        env.step(actions[i % len(actions)])
    return env.num_envs * steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    rows = []
    for env_id, world in (("pgvl/Grid-v0", "grid"), ("pgvl/Reacher-v0", "reacher")):
        ours = gym.make_vec(env_id, num_envs=args.envs)
        peer = NumpyGridVec(args.envs) if world == "grid" else NumpyReacherVec(args.envs, ours.unwrapped.config)
        a, b = [], []
        for r in range(args.repeats):
            pair = [(ours, a), (peer, b)] if r % 2 == 0 else [(peer, b), (ours, a)]
            for env, out in pair:
                out.append(rate(env, args.steps, seed=r))
        ratios = sorted(x / y for x, y in zip(a, b))
        rows.append((world, statistics.median(a), statistics.median(b), statistics.median(ratios), ratios[0], ratios[-1]))
        print(f"{world}: pgvl {[round(v) for v in a]}  numpy {[round(v) for v in b]}", flush=True)
    print(f"\n{args.envs} sub-environments, {args.steps} steps, {args.repeats} repeats; {platform.processor() or platform.machine()}")
    print("| world | pgvl steps/s | numpy steps/s | ratio (median of pairs) | range |")
    print("|---|---:|---:|---:|---:|")
    for world, ra, rb, q, lo, hi in rows:
        print(f"| {world} | {ra:,.0f} | {rb:,.0f} | {q:.1f}× | {lo:.1f}-{hi:.1f}× |")


if __name__ == "__main__":
    main()
