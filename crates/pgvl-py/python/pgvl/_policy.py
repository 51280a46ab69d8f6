"""Trained policies: `Policy.load(checkpoint).act(observation)`."""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from typing import Any, Union

import numpy as np

from . import _args, _pgvl
from ._envs import move_index


class Policy:
    """A policy checkpoint written by `pgvl train` or `pgvl reproduce` (π_mp, a visuomotor
    variant or a baseline), with the same network and action rule as `pgvl eval`.

    `Policy(checkpoint)` and `Policy.load(checkpoint)` open and validate the checkpoint folder.
    """

    def __init__(self, checkpoint: Union[str, "os.PathLike[str]", _pgvl.Policy]) -> None:
        if isinstance(checkpoint, _pgvl.Policy):
            core = checkpoint
        else:
            core = _pgvl.Policy(_args.path(checkpoint, "checkpoint"))
        self._core = core
        dx, du, dy, h, w = core.dims
        self.state_dim, self.action_dim, self.env_dim = dx, du, dy
        self.image_shape = (h, w)
        self.discrete = core.discrete
        self.method = core.method
        self.world = core.world
        self.needs_images = core.needs_images

    @classmethod
    def load(cls, checkpoint: Union[str, "os.PathLike[str]"]) -> "Policy":
        """Opens and validates the checkpoint folder."""
        return cls(_pgvl.Policy(_args.path(checkpoint, "checkpoint")))

    @property
    def world_config(self) -> dict[str, Any]:
        """The world's parameters from the training data."""
        return json.loads(self._core.world_config)

    def __repr__(self) -> str:
        return f"Policy(method={self.method!r}, world={self.world!r})"

    def _rows(self, observation: Mapping[str, Any], key: str, single: bool, rows: int, ndim: int) -> np.ndarray:
        """`observation[key]` as finite float32 rows `[rows, -1]`: one observation has `ndim`
        dimensions, a batch one more, led by the batch size."""
        a = _args.finite(observation[key], f"observation['{key}']")
        want = ndim if single else ndim + 1
        if a.ndim != want or (not single and a.shape[0] != rows):
            lead = "" if single else f"{rows}, "
            raise ValueError(
                f"observation['{key}']: shape {a.shape}, expected {want} dimensions ({lead}...) like observation['x']"
            )
        return a.reshape(rows, -1)

    def _images(self, image: Any, single: bool, rows: int) -> bytes:
        """The images as `rows * H * W` bytes: `uint8`, or numbers that are whole and within
        0-255 (a float image must be finite)."""
        h, w = self.image_shape
        name = "observation['image']"
        a = np.asarray(image)
        if a.dtype != np.uint8:
            f = _args.finite(a, name).astype(np.float64) if a.dtype.kind == "f" else _args.numbers_of(a, name)
            bad = (f < 0) | (f > 255) | (f != np.round(f))
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise ValueError(f"{name}: {f.flat[i]}{_args.at(f, i)}, expected whole values 0-255 (a uint8 image)")
            a = f.astype(np.uint8)
        lead = () if single else (rows,)
        if a.shape not in ((*lead, h, w), (*lead, h, w, 1)):
            raise ValueError(f"{name}: shape {a.shape}, expected {(*lead, h, w, 1)} or {(*lead, h, w)}")
        return np.ascontiguousarray(a).tobytes()

    def act(self, observation: Mapping[str, Any]) -> Any:
        """The action for one observation of a `pgvl` environment, or for a batch (a leading
        dimension on every entry, as a vector environment gives them).

        Reads `x` and either `y` or `goal` (and `obstacles`) and, for an image policy, `image`.
        Returns an action of the environment's action space: a move index on the grid, joint
        steps on the arm (an array of them for a batch). A value that is not finite raises
        `ValueError` naming the entry and its index; a wrong shape `ValueError`, what is not
        numbers `TypeError`.
        """
        if not isinstance(observation, Mapping):
            raise TypeError(
                f"observation: expected a dict of arrays (x, goal or y, ...), got {type(observation).__name__}"
            )
        for key in ("x",) if "y" in observation else ("x", "goal"):
            if key not in observation:
                raise ValueError(f"observation: no `{key}` (expected x, and y or goal/obstacles)")
        x = _args.finite(observation["x"], "observation['x']")
        if x.ndim not in (1, 2) or x.shape[-1] != self.state_dim:
            raise ValueError(
                f"observation['x']: shape {x.shape}, expected ({self.state_dim},) or (batch, {self.state_dim})"
            )
        single = x.ndim == 1
        x = np.ascontiguousarray(x.reshape(-1, self.state_dim))
        rows = x.shape[0]
        if "y" in observation:
            y = self._rows(observation, "y", single, rows, 1)
        else:
            parts = [self._rows(observation, "goal", single, rows, 1)]
            if "obstacles" in observation:
                parts.append(self._rows(observation, "obstacles", single, rows, 2))
            y = np.concatenate(parts, axis=1)
        if y.shape[1] != self.env_dim:
            what = "y" if "y" in observation else "goal and obstacles"
            raise ValueError(
                f"observation: {what} hold {y.shape[1]} values per observation, expected env_dim {self.env_dim}"
            )
        images = b""
        if self.needs_images:
            if "image" not in observation:
                raise ValueError(f"observation: the {self.method} policy reads `image`, which is missing")
            images = self._images(observation["image"], single, rows)
        u = np.frombuffer(
            self._core.act(x.tobytes(), np.ascontiguousarray(y).tobytes(), images, rows), dtype=np.float32
        ).reshape(rows, self.action_dim)
        if self.discrete:
            k = move_index(u)
            return int(k[0]) if single else k
        return u[0].copy() if single else u.copy()
