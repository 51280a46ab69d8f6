"""Trained policies: `Policy.load(checkpoint).act(observation)`."""

from __future__ import annotations

import json
import os
from typing import Any, Union

import numpy as np

from . import _pgvl
from ._envs import move_index


class Policy:
    """A policy checkpoint written by `pgvl train` or `pgvl reproduce` (π_mp, a visuomotor
    variant or a baseline), with the same network and action rule as `pgvl eval`."""

    def __init__(self, core: Any) -> None:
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
        return cls(_pgvl.Policy(os.fspath(checkpoint)))

    @property
    def world_config(self) -> dict[str, Any]:
        """The world's parameters from the training data."""
        return json.loads(self._core.world_config)

    def __repr__(self) -> str:
        return f"Policy(method={self.method!r}, world={self.world!r})"

    def act(self, observation: dict[str, Any]) -> Any:
        """The action for one observation of a `pgvl` environment, or for a batch (a leading
        dimension on every entry, as a vector environment gives them).

        Reads `x` and either `y` or `goal` (and `obstacles`) and, for an image policy, `image`.
        Returns an action of the environment's action space: a move index on the grid, joint
        steps on the arm (an array of them for a batch).
        """
        x = np.asarray(observation["x"], dtype=np.float32)
        single = x.ndim == 1
        x = np.ascontiguousarray(x.reshape(-1, self.state_dim))
        rows = x.shape[0]
        if "y" in observation:
            y = np.asarray(observation["y"], dtype=np.float32).reshape(rows, -1)
        else:
            parts = [np.asarray(observation["goal"], dtype=np.float32).reshape(rows, -1)]
            if "obstacles" in observation:
                parts.append(np.asarray(observation["obstacles"], dtype=np.float32).reshape(rows, -1))
            y = np.concatenate(parts, axis=1)
        images = b""
        if self.needs_images:
            if "image" not in observation:
                raise ValueError(f"observation: the {self.method} policy reads `image`, which is missing")
            images = np.ascontiguousarray(observation["image"], dtype=np.uint8).tobytes()
        u = np.frombuffer(
            self._core.act(x.tobytes(), np.ascontiguousarray(y).tobytes(), images, rows), dtype=np.float32
        ).reshape(rows, self.action_dim)
        if self.discrete:
            k = move_index(u)
            return int(k[0]) if single else k
        return u[0].copy() if single else u.copy()
