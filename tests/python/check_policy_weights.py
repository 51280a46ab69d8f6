"""Loads a pgvl π_mp checkpoint with only numpy and safetensors, runs the network's forward pass
written in numpy, and checks it against the actions (and head outputs) the Rust policy gave.

    python3 tests/python/check_policy_weights.py CHECKPOINT_DIR SAMPLES.safetensors

SAMPLES holds `x` [B, dx], `y` [B, dy], the Rust outputs `outputs` [B, k] and actions `u` [B, du].
Every head is read, and the obstacle-set encoder (`policy.obstacles`) where the checkpoint has one.
Run by the Rust test `python_policy` (crates/pgvl/tests/python_policy.rs).
"""

import json
import sys
from pathlib import Path

import numpy as np
from safetensors.numpy import load_file


def main():
    ckpt, samples = Path(sys.argv[1]), load_file(sys.argv[2])
    config = json.loads((ckpt / "config.json").read_text())
    norm = json.loads((ckpt / "normalization.json").read_text())
    w = load_file(str(ckpt / "weights.safetensors"))

    def z(v, s):
        return (v - np.asarray(s["mean"], np.float32)) / np.asarray(s["std"], np.float32)

    h = np.concatenate([z(samples["x"], norm["x"]), z(samples["y"], norm["y"])], axis=1).astype(np.float32)
    obstacles = config["architecture"]["policy"].get("obstacles", {}).get("hidden", [])
    if obstacles:
        # The obstacle-set encoder: each slot of y beside [x, goal] through one shared MLP with
        # a ReLU after every layer, then the element-wise maximum over the slots.
        dims = config["dims"]
        goal, width = dims["slots"]["goal_dim"], dims["slots"]["slot_width"]
        c = dims["dx"] + goal
        ctx, slots = h[:, :c], h[:, c:].reshape(len(h), -1, width)
        f = slots
        if config["architecture"]["policy"]["obstacles"]["context"]:
            f = np.concatenate([np.repeat(ctx[:, None, :], slots.shape[1], axis=1), slots], axis=2)
        for i in range(len(obstacles)):
            f = np.maximum(f @ w[f"obstacles.layers.{i}.weight"].T + w[f"obstacles.layers.{i}.bias"], 0.0)
        h = np.concatenate([ctx, f.max(axis=1)], axis=1).astype(np.float32)
    n_layers = len([k for k in w if k.startswith("layers.") and k.endswith(".weight")])
    for i in range(n_layers):
        # PyTorch's nn.Linear layout: weight [out, in], y = x W^T + b.
        h = h @ w[f"layers.{i}.weight"].T + w[f"layers.{i}.bias"]
        if i < n_layers - 1:
            h = np.maximum(h, 0.0)
    head = config["architecture"]["policy"]["head"]
    du = config["dims"]["du"]
    u_std, u_mean = np.asarray(norm["u"]["std"], np.float32), np.asarray(norm["u"]["mean"], np.float32)
    if head == "classification":
        u = np.argmax(h.reshape(len(h), du, 3), axis=2).astype(np.float32) - 1.0
    elif head == "joint":
        # One softmax over the 3^du moves, the first component most significant.
        i = np.argmax(h, axis=1)
        u = np.stack([(i // 3 ** (du - 1 - d)) % 3 for d in range(du)], axis=1).astype(np.float32) - 1.0
    elif head == "mixture":
        # K logits, then K means of du values, then K pre-softplus deviations: act on the mean
        # of the most likely component.
        k = config["architecture"]["policy"]["modes"]
        best = np.argmax(h[:, :k], axis=1)
        means = h[:, k : k + k * du].reshape(len(h), k, du)
        u = means[np.arange(len(h)), best] * u_std + u_mean
    else:
        u = h * u_std + u_mean

    failed = 0
    err = float(np.max(np.abs(h - samples["outputs"])))
    if err > 1e-4:
        failed += 1
        print(f"FAIL head outputs differ by up to {err}")
    if head in ("classification", "joint"):
        same = np.array_equal(u, samples["u"])
    else:
        same = np.allclose(u, samples["u"], atol=1e-4)
    if not same:
        failed += 1
        print(f"FAIL actions differ in {int(np.sum(np.any(u != samples['u'], axis=1)))} of {len(u)} rows")
    print(f"{2 - failed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
