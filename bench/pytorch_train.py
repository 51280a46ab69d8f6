"""The peer a PyTorch user would write: training throughput of pgvl's three networks.

    python3 bench/pytorch_train.py --data DIR [--threads 1] [--steps 100] [--warmup 10]

DIR is a dataset folder made by `pgvl generate grid` (plan, auto and demo safetensors).
For each network (policy, autoencoder, visuomotor) this runs W warm-up Adam steps, then
times S steps and prints one JSON line:

    {"model": "policy", "threads": 1, "samples_per_s": ..., "framework": "pytorch", "batch": 256}

samples_per_s = timed steps x batch size / wall seconds. Compare with pgvl's own training
benchmark run in the same session at the same thread count.
Not part of the program: a benchmark peer only, never a dependency of pgvl.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from safetensors.numpy import load_file
from torch import nn
from torch.nn import functional as F

SEED = 0
LR = 1e-3
EPS = 1e-8


def policy_mlp():
    """[B, 4] normalised (x, y) -> [B, 6] logits, two 3-way groups."""
    return nn.Sequential(
        nn.Linear(4, 128), nn.ReLU(),
        nn.Linear(128, 128), nn.ReLU(),
        nn.Linear(128, 6),
    )


def encoder():
    """[B, 1, 32, 32] image -> [B, 32] latent z."""
    return nn.Sequential(
        nn.Conv2d(1, 8, 3, stride=2, padding=1), nn.ReLU(),
        nn.Conv2d(8, 16, 3, stride=2, padding=1), nn.ReLU(),
        nn.Conv2d(16, 32, 3, stride=2, padding=1), nn.ReLU(),
        nn.Flatten(),
        nn.Linear(512, 32),
    )


def decoder():
    """[B, 32] latent z -> [B, 1, 32, 32] reconstruction (no output activation)."""
    return nn.Sequential(
        nn.Linear(32, 512), nn.ReLU(),
        nn.Unflatten(1, (32, 4, 4)),
        nn.ConvTranspose2d(32, 16, 4, stride=2, padding=1), nn.ReLU(),
        nn.ConvTranspose2d(16, 8, 4, stride=2, padding=1), nn.ReLU(),
        nn.ConvTranspose2d(8, 1, 4, stride=2, padding=1),
    )


class Autoencoder(nn.Module):
    def __init__(self):
        super().__init__()
        self.encoder = encoder()
        self.decoder = decoder()

    def forward(self, image):
        return self.decoder(self.encoder(image))


class Visuomotor(nn.Module):
    """End to end: image -> z -> y_hat; concat(normalised x, y_hat) -> policy logits."""

    def __init__(self):
        super().__init__()
        self.encoder = encoder()
        self.latent_map = nn.Sequential(
            nn.Linear(32, 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 2)
        )
        self.policy = policy_mlp()

    def forward(self, x, image):
        y_hat = self.latent_map(self.encoder(image))
        return self.policy(torch.cat([x, y_hat], dim=1))


def action_loss(logits, cls):
    """Sum of the two groups' batch-mean cross entropies; cls is [B, 2] in {0, 1, 2}."""
    return F.cross_entropy(logits[:, 0:3], cls[:, 0]) + F.cross_entropy(logits[:, 3:6], cls[:, 1])


def normalise(a):
    """Per-column standardisation by the dataset's own mean and std."""
    a = a.astype(np.float32)
    return (a - a.mean(axis=0)) / a.std(axis=0)


def images(a):
    """[N, 32, 32] uint8 -> [N, 1, 32, 32] float32 in [0, 1]."""
    return torch.from_numpy(a.astype(np.float32) / 255.0).unsqueeze(1).contiguous()


def classes(u):
    """[N, 2] actions in {-1, 0, 1} -> [N, 2] class indices in {0, 1, 2}."""
    return torch.from_numpy(np.rint(u).astype(np.int64) + 1)


def batches(n, batch):
    """Endless index batches: sequential slices of one fixed random permutation."""
    perm = torch.from_numpy(np.random.default_rng(SEED).permutation(n))
    start = 0
    while True:
        if start + batch > n:
            start = 0
        yield perm[start:start + batch]
        start += batch


def throughput(model, loss_fn, tensors, batch, warmup, steps):
    """Adam steps over batches of `tensors`; returns timed samples per second."""
    opt = torch.optim.Adam(model.parameters(), lr=LR, eps=EPS)
    index = batches(len(tensors[0]), batch)

    def step():
        idx = next(index)
        loss = loss_fn(model, *(t[idx] for t in tensors))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    for _ in range(warmup):
        step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return steps * batch / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True,
                    help="folder made by `pgvl generate grid`")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--steps", type=int, default=100, help="timed optimizer steps per model")
    ap.add_argument("--warmup", type=int, default=10, help="untimed steps before timing")
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(1)
    torch.manual_seed(SEED)

    plan = load_file(str(args.data / "plan.safetensors"))
    auto = load_file(str(args.data / "auto.safetensors"))
    demo = load_file(str(args.data / "demo.safetensors"))

    runs = [
        ("policy", policy_mlp(), 256,
         lambda m, xy, c: action_loss(m(xy), c),
         (torch.from_numpy(normalise(np.concatenate([plan["x"], plan["y"]], axis=1))),
          classes(plan["u"]))),
        ("autoencoder", Autoencoder(), 128,
         lambda m, img: F.mse_loss(m(img), img),
         (images(auto["image"]),)),
        ("visuomotor", Visuomotor(), 128,
         lambda m, x, img, c: action_loss(m(x, img), c),
         (torch.from_numpy(normalise(demo["x"])), images(demo["image"]), classes(demo["u"]))),
    ]
    for name, model, batch, loss_fn, tensors in runs:
        rate = throughput(model, loss_fn, tensors, batch, args.warmup, args.steps)
        print(json.dumps({"model": name, "threads": args.threads,
                          "samples_per_s": round(rate, 1), "framework": "pytorch",
                          "batch": batch}), flush=True)


if __name__ == "__main__":
    main()
