"""The peer a PyTorch user would write: training throughput of pgvl's three networks.

    python3 bench/pytorch_train.py --data DIR [--threads 1] [--steps 100] [--warmup 10]

DIR is a dataset folder made by `pgvl generate grid` or `pgvl generate reacher` (plan, auto and
demo safetensors). The networks follow the world as in `pgvl bench train`: pi_mp 128/128 with
a 3-way classification head per action component for the grid, 256/256 regressing the
normalised action for the reacher; the encoder 8/16/32 channels plus 32 per further halving down
to a 4 x 4 map (8/16/32/32 at 64 px); f_latent 256/256. For each network (policy, autoencoder,
visuomotor) this runs W warm-up Adam steps, then times S steps and prints one JSON line:

    {"world": "grid", "image": 32, "model": "policy", "threads": 1, "samples_per_s": ...,
     "framework": "pytorch", "batch": 256, "flop_per_sample": ..., "gflops": ...}

samples_per_s = timed steps x batch size / wall seconds; flop_per_sample counts, for every
convolution and linear layer, 2 x its forward multiply-adds for the forward pass, as many for the
weight gradient and, unless the layer reads the data itself, as many for the input gradient
(pgvl's `TrainFlops`). Compare with pgvl's own benchmark run just before or after it at the same
thread count (bench/train_compare.sh alternates them). Not part of the program: a benchmark peer only, never a dependency of pgvl.
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch
from safetensors import safe_open
from torch import nn
from torch.nn import functional as F

SEED = 0
LR = 1e-3
EPS = 1e-8


def load(path):
    """A safetensors file's tensors as numpy arrays, and its metadata."""
    with safe_open(str(path), framework="np") as f:
        return {k: f.get_tensor(k) for k in f.keys()}, f.metadata()


def channels_for(side):
    """8/16/32, then 32 per further halving, down to a 4 x 4 feature map."""
    chans = []
    while side > 4:
        chans.append([8, 16, 32][len(chans)] if len(chans) < 3 else 32)
        side //= 2
    return chans


class Flops:
    """pgvl's TrainFlops: 2 x forward MACs for the forward pass and the weight gradient, and
    for the input gradient unless the layer reads the data itself."""

    def __init__(self):
        self.total = 0

    def layer(self, macs, input_grad):
        self.total += 2 * macs * (3 if input_grad else 2)

    def mlp(self, sizes, input_grad):
        for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
            self.layer(a * b, input_grad or i > 0)

    def encoder(self, chans, side, latent):
        s, c_in = side, 1
        for i, c in enumerate(chans):
            s //= 2
            self.layer(s * s * c * c_in * 9, i > 0)
            c_in = c
        self.layer(c_in * s * s * latent, True)

    def decoder(self, chans, side, latent):
        s = side >> len(chans)
        c_in = chans[-1]
        self.layer(latent * c_in * s * s, True)
        for c in list(reversed(chans[:-1])) + [1]:
            self.layer(s * s * c_in * c * 16, True)
            s *= 2
            c_in = c


def mlp(sizes):
    layers = []
    for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


def encoder(chans, side, latent=32):
    """[B, 1, side, side] image -> [B, latent]: 3x3 stride-2 convolutions with ReLU, then linear."""
    layers, c_in = [], 1
    for c in chans:
        layers += [nn.Conv2d(c_in, c, 3, stride=2, padding=1), nn.ReLU()]
        c_in = c
    s = side >> len(chans)
    return nn.Sequential(*layers, nn.Flatten(), nn.Linear(c_in * s * s, latent))


def decoder(chans, side, latent=32):
    """[B, latent] -> [B, 1, side, side]: linear, then 4x4 stride-2 transposed convolutions."""
    s, c0 = side >> len(chans), chans[-1]
    layers = [nn.Linear(latent, c0 * s * s), nn.ReLU(), nn.Unflatten(1, (c0, s, s))]
    outs = list(reversed(chans[:-1])) + [1]
    c_in = c0
    for i, c in enumerate(outs):
        layers.append(nn.ConvTranspose2d(c_in, c, 4, stride=2, padding=1))
        if i < len(outs) - 1:
            layers.append(nn.ReLU())
        c_in = c
    return nn.Sequential(*layers)


class Autoencoder(nn.Module):
    def __init__(self, chans, side):
        super().__init__()
        self.encoder = encoder(chans, side)
        self.decoder = decoder(chans, side)

    def forward(self, image):
        return self.decoder(self.encoder(image))


class Visuomotor(nn.Module):
    """End to end: image -> z -> y_hat; concat(normalised x, y_hat) -> policy outputs."""

    def __init__(self, chans, side, dy, policy_sizes):
        super().__init__()
        self.encoder = encoder(chans, side)
        self.latent_map = mlp([32, 256, 256, dy])
        self.policy = mlp(policy_sizes)

    def forward(self, x, image):
        y_hat = self.latent_map(self.encoder(image))
        return self.policy(torch.cat([x, y_hat], dim=1))


def class_loss(logits, cls):
    """Sum over action components of the batch-mean 3-way cross entropy; cls is [B, du]."""
    return sum(F.cross_entropy(logits[:, 3 * j:3 * j + 3], cls[:, j]) for j in range(cls.shape[1]))


def normalise(a):
    """Per-column standardisation by the dataset's own mean and std."""
    a = a.astype(np.float32)
    return (a - a.mean(axis=0)) / np.maximum(a.std(axis=0), 1e-6)


def images(a):
    """[N, H, W] uint8 -> [N, 1, H, W] float32 in [0, 1]."""
    return torch.from_numpy(a.astype(np.float32) / 255.0).unsqueeze(1).contiguous()


def classes(u):
    """[N, du] actions in {-1, 0, 1} -> [N, du] class indices in {0, 1, 2}."""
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
                    help="folder made by `pgvl generate grid` or `pgvl generate reacher`")
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    ap.add_argument("--steps", type=int, default=100, help="timed optimizer steps per model")
    ap.add_argument("--warmup", type=int, default=10, help="untimed steps before timing")
    args = ap.parse_args()

    torch.set_num_threads(args.threads)
    torch.set_num_interop_threads(1)
    torch.set_flush_denormal(True)
    torch.manual_seed(SEED)

    plan, meta = load(args.data / "plan.safetensors")
    auto, _ = load(args.data / "auto.safetensors")
    demo, _ = load(args.data / "demo.safetensors")
    world = meta.get("world", "grid")
    discrete = world == "grid"
    side = auto["image"].shape[-1]
    chans = channels_for(side)
    dx, dy, du = plan["x"].shape[1], plan["y"].shape[1], plan["u"].shape[1]
    hidden = [128, 128] if discrete else [256, 256]
    policy_sizes = [dx + dy] + hidden + [3 * du if discrete else du]

    if discrete:
        def act_loss(out, u):
            return class_loss(out, u)

        plan_u, demo_u = classes(plan["u"]), classes(demo["u"])
    else:
        def act_loss(out, u):
            return F.mse_loss(out, u)

        plan_u, demo_u = torch.from_numpy(normalise(plan["u"])), torch.from_numpy(normalise(demo["u"]))

    f_policy = Flops()
    f_policy.mlp(policy_sizes, False)
    f_auto = Flops()
    f_auto.encoder(chans, side, 32)
    f_auto.decoder(chans, side, 32)
    f_vis = Flops()
    f_vis.encoder(chans, side, 32)
    f_vis.mlp([32, 256, 256, dy], True)
    f_vis.mlp(policy_sizes, True)

    runs = [
        ("policy", mlp(policy_sizes), 256, f_policy,
         lambda m, xy, u: act_loss(m(xy), u),
         (torch.from_numpy(normalise(np.concatenate([plan["x"], plan["y"]], axis=1))), plan_u)),
        ("autoencoder", Autoencoder(chans, side), 128, f_auto,
         lambda m, img: F.mse_loss(m(img), img),
         (images(auto["image"]),)),
        ("visuomotor", Visuomotor(chans, side, dy, policy_sizes), 128, f_vis,
         lambda m, x, img, u: act_loss(m(x, img), u),
         (torch.from_numpy(normalise(demo["x"])), images(demo["image"]), demo_u)),
    ]
    for name, model, batch, flops, loss_fn, tensors in runs:
        rate = throughput(model, loss_fn, tensors, batch, args.warmup, args.steps)
        print(json.dumps({"world": world, "image": int(side), "model": name,
                          "threads": args.threads, "samples_per_s": round(rate, 1),
                          "framework": "pytorch", "batch": batch,
                          "flop_per_sample": flops.total,
                          "gflops": round(rate * flops.total / 1e9, 2)}), flush=True)


if __name__ == "__main__":
    main()
