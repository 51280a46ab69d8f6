"""Checks a `pgvl export lerobot` folder against the safetensors split it came from, with pyarrow
and numpy only: every column, dtype, shape, episode boundary and statistic, and `meta/info.json`
against LeRobot v3.0's schema (the fields of LeRobot's `DatasetInfo`, the feature entries, the
episode metadata columns its reader selects).

usage: check_lerobot_export.py EXPORT_DIR SPLIT.safetensors
"""

import io
import json
import struct
import sys
import zlib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from safetensors.numpy import load_file

passed = failed = 0


def check(name, ok, detail=""):
    global passed, failed
    if ok:
        passed += 1
    else:
        failed += 1
        print(f"FAIL {name} {detail}")


def png_grey(data):
    """Decodes an 8-bit greyscale, non-interlaced PNG with zlib alone (no PIL)."""
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, (w, h) = 8, b"", (0, 0)
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + length]
        if kind == b"IHDR":
            w, h, depth, colour = struct.unpack(">IIBB", body[:10])
            assert depth == 8 and colour == 0, (depth, colour)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw, out, prev = zlib.decompress(idat), np.zeros((h, w), np.uint8), np.zeros(w, np.int32)
    for r in range(h):
        f, line = raw[r * (w + 1)], np.frombuffer(raw[r * (w + 1) + 1 : (r + 1) * (w + 1)], np.uint8).astype(np.int32)
        cur = np.zeros(w, np.int32)
        for c in range(w):
            a = cur[c - 1] if c else 0
            b, cc = prev[c], prev[c - 1] if c else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa_, pb, pc = abs(b - cc), abs(a - cc), abs(a + b - 2 * cc)
                p = a if pa_ <= pb and pa_ <= pc else (b if pb <= pc else cc)
            cur[c] = (line[c] + p) & 0xFF
        out[r], prev = cur, cur
    return out


def main(root, source):
    root, src = Path(root), load_file(source)
    x, u, y, offsets = src["x"], src["u"], src["y"], src["episode_offsets"]
    n, episodes = x.shape[0], len(offsets) - 1
    info = json.loads((root / "meta/info.json").read_text())

    # meta/info.json: LeRobot's DatasetInfo fields and v3.0 paths.
    for key in ["codebase_version", "fps", "features", "total_episodes", "total_frames", "total_tasks",
                "chunks_size", "data_files_size_in_mb", "video_files_size_in_mb", "data_path", "video_path",
                "robot_type", "splits"]:
        check(f"info.{key} present", key in info)
    check("codebase_version", info["codebase_version"] == "v3.0", info["codebase_version"])
    check("total_episodes", info["total_episodes"] == episodes)
    check("total_frames", info["total_frames"] == n)
    check("splits", info["splits"] == {"train": f"0:{episodes}"}, info["splits"])
    check("data_path", info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet")
    check("fps positive int", isinstance(info["fps"], int) and info["fps"] > 0)
    feats = info["features"]
    for key, ft in feats.items():
        check(f"feature {key} entry", set(ft) >= {"dtype", "shape", "names"} and isinstance(ft["shape"], list), ft)
    expect = {"observation.state": x.shape[1], "observation.environment_state": y.shape[1], "action": u.shape[1]}
    for key, d in expect.items():
        check(f"feature {key}", feats[key]["dtype"] == "float32" and feats[key]["shape"] == [d], feats[key])
    for key in ["frame_index", "episode_index", "index", "task_index"]:
        check(f"feature {key}", feats[key] == {"dtype": "int64", "shape": [1], "names": None}, feats[key])
    check("feature timestamp", feats["timestamp"]["dtype"] == "float32")

    # data: every column against the source.
    data = pq.read_table(root / "data/chunk-000/file-000.parquet")
    check("data columns = features", sorted(data.column_names) == sorted(feats), data.column_names)
    check("frames", data.num_rows == n, data.num_rows)
    for key, ref in [("observation.state", x), ("observation.environment_state", y), ("action", u)]:
        col = data.column(key)
        check(f"{key} type", col.type == pa.list_(pa.float32(), ref.shape[1]), col.type)
        got = np.asarray(col.combine_chunks().flatten(), dtype=np.float32).reshape(ref.shape)
        check(f"{key} values", np.array_equal(got, ref))
    ep = np.repeat(np.arange(episodes), np.diff(offsets))
    fr = np.concatenate([np.arange(l) for l in np.diff(offsets)]) if episodes else np.zeros(0)
    check("episode_index", np.array_equal(data.column("episode_index").to_numpy(), ep))
    check("episode_index = source", np.array_equal(ep, src["episode_index"]))
    check("frame_index", np.array_equal(data.column("frame_index").to_numpy(), src["frame_index"]))
    check("frame_index per episode", np.array_equal(fr, src["frame_index"]))
    check("index", np.array_equal(data.column("index").to_numpy(), np.arange(n)))
    check("task_index", np.all(data.column("task_index").to_numpy() == 0))
    ts = data.column("timestamp").to_numpy()
    check("timestamp", data.column("timestamp").type == pa.float32() and np.allclose(ts, fr / info["fps"]))
    if "image" in src:
        img = src["image"]
        check("feature image", feats["observation.image"]["dtype"] == "image"
              and feats["observation.image"]["shape"] == [img.shape[1], img.shape[2], 1], feats["observation.image"])
        col = data.column("observation.image").combine_chunks()
        check("image struct", col.type == pa.struct([("bytes", pa.binary()), ("path", pa.string())]), col.type)
        blobs = col.field("bytes").to_pylist()
        step = max(1, n // 25)
        for k in list(range(0, n, step)) + [n - 1]:
            check(f"image {k}", np.array_equal(png_grey(blobs[k]), img[k]))
    else:
        check("no image feature", "observation.image" not in feats)

    # meta/episodes: one row per episode, boundaries and per-episode statistics.
    eps = pq.read_table(root / "meta/episodes/chunk-000/file-000.parquet").to_pydict()
    for key in ["episode_index", "tasks", "length", "data/chunk_index", "data/file_index", "dataset_from_index",
                "dataset_to_index", "meta/episodes/chunk_index", "meta/episodes/file_index"]:
        check(f"episodes.{key}", key in eps and len(eps[key]) == episodes)
    check("episode rows", eps["dataset_from_index"] == list(offsets[:-1]) and eps["dataset_to_index"] == list(offsets[1:]))
    check("episode lengths", eps["length"] == list(np.diff(offsets)))
    check("episode tasks", all(t == eps["tasks"][0] and len(t) == 1 for t in eps["tasks"]))
    for e in range(0, episodes, max(1, episodes // 10)):
        rows = slice(offsets[e], offsets[e + 1])
        for key, ref in [("observation.state", x), ("action", u)]:
            check(f"episode {e} {key} mean", np.allclose(eps[f"stats/{key}/mean"][e], ref[rows].astype(np.float64).mean(0)))
            check(f"episode {e} {key} max", np.allclose(eps[f"stats/{key}/max"][e], ref[rows].max(0)))

    # meta/tasks.parquet: pandas' layout, the task as the index.
    tasks = pq.read_table(root / "meta/tasks.parquet")
    pandas_meta = json.loads(tasks.schema.metadata[b"pandas"])
    check("tasks index", pandas_meta["index_columns"] == ["task"], pandas_meta)
    check("tasks rows", tasks.column("task").to_pylist() == eps["tasks"][0] and tasks.column("task_index").to_pylist() == [0])

    # meta/stats.json: every feature, numpy's statistics.
    stats = json.loads((root / "meta/stats.json").read_text())
    check("stats keys", sorted(stats) == sorted(feats), sorted(stats))
    for key, ref in [("observation.state", x), ("observation.environment_state", y), ("action", u)]:
        s, ref = stats[key], ref.astype(np.float64)  # exact statistics, as the export computes them
        check(f"stats {key} names", set(s) == {"min", "max", "mean", "std", "count", "q01", "q10", "q50", "q90", "q99"}, set(s))
        check(f"stats {key} mean/std", np.allclose(s["mean"], ref.mean(0), atol=1e-6) and np.allclose(s["std"], ref.std(0), atol=1e-6))
        check(f"stats {key} quantiles", np.allclose(s["q10"], np.quantile(ref, 0.1, axis=0), atol=1e-6))
        check(f"stats {key} count", s["count"] == [n])
    if "image" in src:
        s = stats["observation.image"]
        check("image stats shape", np.asarray(s["mean"]).shape == (1, 1, 1), np.asarray(s["mean"]).shape)
        check("image stats count", s["count"] == [n], s["count"])
        check("image stats q50", np.allclose(np.asarray(s["q50"]).ravel(), [np.quantile(src["image"] / 255.0, 0.5)], atol=1e-9))
        check("image stats mean", np.allclose(np.asarray(s["mean"]).ravel(), [src["image"].mean() / 255.0], atol=1e-9))
    print(f"{passed} passed, {failed} failed")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main(*sys.argv[1:3])
