"""Reads a `pgvl generate grid` output folder as a Python user would, with only numpy and
safetensors, and re-derives the images and the greedy planner's actions independently of the
Rust code.

    python3 tests/python/check_grid_dataset.py DIR

Run by the Rust test `python_interop` (crates/pgvl/tests/python_interop.rs).
"""

import json
import sys
from pathlib import Path

import numpy as np
from safetensors import safe_open
from safetensors.numpy import load_file

EPISODE_TENSORS = {
    "x": np.float32,
    "u": np.float32,
    "y": np.float32,
    "x_next": np.float32,
    "episode_index": np.int64,
    "frame_index": np.int64,
    "episode_offsets": np.int64,
}

results = {"passed": 0, "failed": 0}


def check(name, ok, detail=""):
    if ok:
        results["passed"] += 1
    else:
        results["failed"] += 1
        print(f"FAIL {name} {detail}")


def metadata(path):
    with safe_open(str(path), framework="np") as f:
        return f.metadata()


def render(robot, goal, size, square):
    """The paper's grid image: background 0, goal square 127, robot square 255 on top."""
    img = np.zeros((size, size), np.uint8)
    h = square // 2
    for (c, r), value in ((goal, 127), (robot, 255)):
        img[int(r) - h : int(r) + h + 1, int(c) - h : int(c) + h + 1] = value
    return img


def greedy(x, y):
    """Dominant axis first until |dx| = |dy|, then diagonal (paper Section III-A)."""
    d = y - x
    ax, ay = np.abs(d[:, 0]), np.abs(d[:, 1])
    s = np.sign(d)
    u = np.zeros_like(d)
    u[:, 0] = np.where(ax >= ay, s[:, 0], 0)
    u[:, 1] = np.where(ay >= ax, s[:, 1], 0)
    return u


def check_episode_split(folder, split, cfg, has_images, stay):
    path = folder / f"{split}.safetensors"
    t = load_file(str(path))
    meta = metadata(path)
    expected = dict(EPISODE_TENSORS)
    if has_images:
        expected["image"] = np.uint8
    check(f"{split}: tensor names", set(t) == set(expected), sorted(t))
    for name, dtype in expected.items():
        check(f"{split}: {name} dtype", t[name].dtype == dtype, t[name].dtype)
    check(f"{split}: metadata", meta["world"] == "grid" and meta["split"] == split and meta["format"] == "pgvl-dataset", meta)

    x, u, y, xn = t["x"], t["u"], t["y"], t["x_next"]
    n = x.shape[0]
    off = t["episode_offsets"]
    e = len(off) - 1
    check(f"{split}: shapes", x.shape == (n, 2) and u.shape == (n, 2) and y.shape == (n, 2) and xn.shape == (n, 2))
    check(f"{split}: episode count", e == int(meta["episodes"]) and n == int(meta["steps"]), (e, n, meta))
    check(f"{split}: offsets", off[0] == 0 and off[-1] == n and np.all(np.diff(off) >= 1))
    lengths = np.diff(off)
    ep = np.repeat(np.arange(e), lengths)
    check(f"{split}: episode_index", np.array_equal(t["episode_index"], ep))
    frame = np.arange(n) - np.repeat(off[:-1], lengths)
    check(f"{split}: frame_index", np.array_equal(t["frame_index"], frame))

    size, square, margin = cfg["size"], cfg["square"], cfg["margin"]
    lo, hi = margin, size - 1 - margin
    for name, v in (("x", x), ("y", y), ("x_next", xn)):
        check(f"{split}: {name} on valid integer cells", np.all(v == np.round(v)) and v.min() >= lo and v.max() <= hi)
    check(f"{split}: y constant within episodes", np.array_equal(y, np.repeat(y[off[:-1]], lengths, axis=0)))
    check(f"{split}: dynamics x_next = x + u", np.array_equal(xn, x + u))
    cont = np.ones(n, bool)
    cont[off[1:] - 1] = False
    check(f"{split}: x[t+1] = x_next[t]", np.array_equal(x[1:][cont[:-1]], xn[:-1][cont[:-1]]))
    check(f"{split}: every episode ends at its goal", np.array_equal(xn[off[1:] - 1], y[off[1:] - 1]))
    starts, goals = x[off[:-1]], y[off[:-1]]
    check(f"{split}: start differs from goal", np.all(np.any(starts != goals, axis=1)))
    cheb = np.max(np.abs(goals - starts), axis=1)
    check(f"{split}: lengths are Chebyshev distances + stay steps", np.array_equal(lengths, cheb + stay))
    check(f"{split}: metadata stay_steps", int(meta["stay_steps"]) == stay, meta.get("stay_steps"))
    check(f"{split}: actions are the greedy planner's", np.array_equal(u, greedy(x, y)), np.argwhere(u != greedy(x, y))[:5])

    if has_images:
        img = t["image"]
        check(f"{split}: image shape", img.shape == (n, size, size), img.shape)
        rng = np.random.default_rng(0)
        sample = rng.choice(n, size=min(n, 300), replace=False)
        bad = [k for k in sample if not np.array_equal(img[k], render(x[k], y[k], size, square))]
        check(f"{split}: images re-rendered from (x, y)", not bad, f"{len(bad)} of {len(sample)} differ, e.g. step {bad[:3]}")
    return starts, goals


def check_auto(folder, cfg, count):
    path = folder / "auto.safetensors"
    t = load_file(str(path))
    check("auto: only images", set(t) == {"image"}, sorted(t))
    img = t["image"]
    size, square = cfg["size"], cfg["square"]
    check("auto: shape and dtype", img.shape == (count, size, size) and img.dtype == np.uint8, (img.shape, img.dtype))
    check("auto: pixel values", set(np.unique(img).tolist()) <= {0, 127, 255})
    robot = img == 255
    check("auto: one robot square each", np.all(robot.sum(axis=(1, 2)) == square * square))
    rows, cols = robot.any(axis=2), robot.any(axis=1)
    check("auto: robot square is square", np.all(rows.sum(axis=1) == square) and np.all(cols.sum(axis=1) == square))
    check("auto: goal visible at most as a square", np.all((img == 127).sum(axis=(1, 2)) <= square * square))


def main():
    folder = Path(sys.argv[1])
    config = json.loads((folder / "config.json").read_text())
    cfg = config["grid"]
    check("metadata world_config matches config.json", json.loads(metadata(folder / "plan.safetensors")["world_config"]) == cfg)
    starts = []
    for split in ("plan", "demo", "test"):
        s, g = check_episode_split(folder, split, cfg, config["splits"][split]["images"], config["stay_steps"])
        starts.append((s, g))
    s, g = starts[0]
    lo, hi = cfg["margin"], cfg["size"] - 1 - cfg["margin"]
    if len(s) >= 1000:
        for name, v in (("start", s), ("goal", g)):
            cells = np.unique(v)
            check(f"plan: {name}s cover every valid coordinate", cells.tolist() == list(range(lo, hi + 1)), cells)
            check(f"plan: {name}s centred (uniform)", abs(v.mean() - (lo + hi) / 2) < 0.5, v.mean())
    check_auto(folder, cfg, config["splits"]["auto"]["images"])
    print(f"{results['passed']} passed, {results['failed']} failed")
    return 1 if results["failed"] else 0


if __name__ == "__main__":
    sys.exit(main())
