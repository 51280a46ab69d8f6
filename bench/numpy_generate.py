"""The peer a Python user would write: paper-scale grid datasets generated with vectorised numpy
and saved with safetensors, the same splits and sizes as `pgvl generate grid`'s defaults.

    python3 bench/numpy_generate.py [--repeats 3] [--dir /tmp]

Prints the median wall time; compare with `pgvl bench generate` run just before or after it.
Not part of the program: a benchmark peer only.
"""

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from safetensors.numpy import save_file

SIZE, SQUARE, LO, HI = 32, 5, 2, 29


def render(robot, goal):
    """[N, 2] robot and goal cells -> [N, SIZE, SIZE] uint8 images."""
    idx = np.arange(SIZE)
    h = SQUARE // 2

    def mask(c):
        rows = np.abs(idx[None, :] - c[:, 1:2]) <= h
        cols = np.abs(idx[None, :] - c[:, 0:1]) <= h
        return rows[:, :, None] & cols[:, None, :]

    img = np.zeros((len(robot), SIZE, SIZE), np.uint8)
    img[mask(goal)] = 127
    img[mask(robot)] = 255
    return img


def episodes(rng, count, images):
    goal = rng.integers(LO, HI + 1, size=(count, 2))
    start = rng.integers(LO, HI + 1, size=(count, 2))
    same = np.all(start == goal, axis=1)
    while same.any():
        start[same] = rng.integers(LO, HI + 1, size=(same.sum(), 2))
        same = np.all(start == goal, axis=1)
    lengths = np.max(np.abs(goal - start), axis=1)
    xs, us, ids, frames = [], [], [], []
    at = start.copy()
    for t in range(lengths.max()):
        live = lengths > t
        d = goal[live] - at[live]
        ax, ay = np.abs(d[:, 0]), np.abs(d[:, 1])
        u = np.stack([np.where(ax >= ay, np.sign(d[:, 0]), 0), np.where(ay >= ax, np.sign(d[:, 1]), 0)], 1)
        xs.append(at[live].copy())
        us.append(u)
        ids.append(np.nonzero(live)[0])
        frames.append(np.full(live.sum(), t))
        at[live] += u
    order = np.lexsort((np.concatenate(frames), np.concatenate(ids)))
    x = np.concatenate(xs)[order].astype(np.float32)
    u = np.concatenate(us)[order].astype(np.float32)
    ep = np.concatenate(ids)[order].astype(np.int64)
    tensors = {
        "x": x,
        "u": u,
        "y": goal[ep].astype(np.float32),
        "x_next": x + u,
        "episode_index": ep,
        "frame_index": np.concatenate(frames)[order].astype(np.int64),
        "episode_offsets": np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64),
    }
    if images:
        tensors["image"] = render(x.astype(np.int64), goal[ep])
    return tensors


def generate(folder):
    rng = np.random.default_rng(0)
    save_file(episodes(rng, 10_000, False), str(folder / "plan.safetensors"))
    save_file(episodes(rng, 10_000, True), str(folder / "demo.safetensors"))
    scenes = rng.integers(LO, HI + 1, size=(2, 20_000, 2))
    save_file({"image": render(scenes[0], scenes[1])}, str(folder / "auto.safetensors"))
    save_file(episodes(rng, 500, True), str(folder / "test.safetensors"))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--dir", default=None)
    args = p.parse_args()
    times = []
    for r in range(args.repeats):
        with tempfile.TemporaryDirectory(dir=args.dir) as d:
            t0 = time.perf_counter()
            generate(Path(d))
            times.append(time.perf_counter() - t0)
            print(f"| {r + 1} | {times[-1]:.3f} |")
    print(f"numpy + safetensors median total wall time: {statistics.median(times):.3f} s over {args.repeats} runs")


if __name__ == "__main__":
    main()
