"""Datasets and planning: `generate`, `load`, `plan`, `problems`."""

from __future__ import annotations

import json
import os
from collections.abc import Iterator, Mapping
from typing import Any, Union

import numpy as np

from . import _args, _pgvl
from ._envs import keywords_json

PathLike = Union[str, "os.PathLike[str]"]


class Dataset(Mapping[str, np.ndarray]):
    """One safetensors file of pgvl (a dataset split or a checkpoint's weights): its tensors as
    numpy arrays by name, and its metadata (`world`, `world_config`, `split`, `episodes`, ...).

    An episode split holds `x`, `u`, `y`, `x_next` (`[steps, dim]`), `episode_index` and
    `episode_offsets` (`[episodes + 1]`) and, where the split has images, `image` (`[steps, H, W]`).
    """

    def __init__(self, path: str, metadata: dict[str, str], arrays: dict[str, np.ndarray]) -> None:
        self.path = path
        self.metadata = metadata
        self._arrays = arrays

    def __getitem__(self, name: str) -> np.ndarray:
        return self._arrays[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._arrays)

    def __len__(self) -> int:
        return len(self._arrays)

    def __repr__(self) -> str:
        shapes = ", ".join(f"{k}: {v.dtype}{list(v.shape)}" for k, v in self._arrays.items())
        return f"Dataset({self.path!r}, {shapes})"

    @property
    def num_episodes(self) -> int:
        """The number of episodes (0 for a file without `episode_offsets`)."""
        offsets = self._arrays.get("episode_offsets")
        return 0 if offsets is None else len(offsets) - 1

    def episode(self, i: int) -> dict[str, np.ndarray]:
        """The rows of episode `i` of every per-step tensor (views, not copies)."""
        i = _args.integer(i, "i")
        if not 0 <= i < self.num_episodes:
            raise IndexError(f"episode {i}: the split has {self.num_episodes} episodes")
        offsets = self._arrays["episode_offsets"]
        a, b = int(offsets[i]), int(offsets[i + 1])
        rows = int(offsets[-1])
        return {k: v[a:b] for k, v in self._arrays.items() if v.ndim >= 1 and len(v) == rows and k != "episode_offsets"}


def _read(path: str) -> Dataset:
    metadata, tensors = _pgvl.load(path)
    arrays = {
        name: np.frombuffer(data, dtype=np.dtype(dtype)).reshape(shape) for name, dtype, shape, data in tensors
    }
    return Dataset(path, dict(metadata), arrays)


def load(path: PathLike) -> Dataset | dict[str, Dataset]:
    """Reads pgvl's files with the validating readers of the `pgvl` program.

    A `.safetensors` file gives one `Dataset`; a folder (the output of `pgvl generate` or
    `generate`) gives `{split: Dataset}` for each of its split files (`plan`, `demo`, `auto`,
    `test`); its config is `load_config(folder)`. An episode split is checked as `pgvl train`
    and `pgvl eval` check it (finite `x`, `u`, `y`; `episode_offsets` rising from 0 to the step
    count; columns and images that fit the world of its metadata), the `auto` split's images
    likewise; a bad file raises `ValueError` naming it.
    """
    path = _args.path(path, "path")
    if os.path.isdir(path):
        try:
            names = os.listdir(path)
        except OSError as e:
            raise ValueError(f"path {path}: cannot list the folder ({e.strerror})") from None
        files = sorted(f for f in names if f.endswith(".safetensors"))
        if not files:
            raise ValueError(f"path {path}: no .safetensors files in the folder (expected a folder of pgvl generate)")
        return {f[: -len(".safetensors")]: _read(os.path.join(path, f)) for f in files}
    return _read(path)


def load_config(folder: PathLike) -> dict[str, Any]:
    """The `config.json` of a run's folder (datasets, checkpoints, reproduce runs)."""
    folder = _args.path(folder, "folder")
    path = os.path.join(folder, "config.json")
    try:
        with open(path, encoding="utf-8") as f:
            config = json.load(f)
    except OSError as e:
        raise ValueError(f"folder {folder}: cannot read its config.json ({e.strerror})") from None
    except (ValueError, UnicodeDecodeError) as e:
        raise ValueError(f"folder {folder}: its config.json is not JSON ({e})") from None
    if not isinstance(config, dict):
        raise ValueError(f"folder {folder}: its config.json holds {type(config).__name__}, expected an object")
    return config


def generate(world: str, out: PathLike, **config: Any) -> dict[str, Any]:
    """Generates `world`'s datasets into the new (or empty) folder `out`, as `pgvl generate`.

    Keywords are config keys: the world's own parameters by name (`size=16` for the grid's
    `grid.size`), and the generate config's top-level keys (`seed=3`,
    `splits={"plan": {"episodes": 100}}`, `stay_steps=1`). Writes the split files and
    `config.json`; returns the report (`splits`: each split's episodes, steps, bytes, seconds).
    `out` follows the `pgvl` program's rule: never the working folder or one of its ancestors,
    a dangling link, or a folder pgvl did not write; a folder that is not empty is refused and
    left alone.
    """
    world = _args.string(world, "world")
    out = _args.path(out, "out")
    return json.loads(_pgvl.generate(world, out, keywords_json(config)))


def plan(
    problems: Any,
    *,
    robot: dict[str, Any] | None = None,
    motion_resolution: float | None = None,
    seed: int = 0,
    shortcut: bool = True,
    runs: int = 1,
    time_limit: float = 5.0,
) -> list[dict[str, Any]]:
    """Plans arm motions among circles with RRT-Connect (as `pgvl plan`), in parallel.

    `problems` is a problem set (`{"robot", "motion_resolution", "problems"}`, the format of
    `pgvl plan --problems` and of `problems()`) or a list of problems `{"id", "obstacles":
    [[cx, cy, r], ...], "start", "goal"}`; the arm defaults to the reacher's three links.
    `shortcut` shortens each path; `runs` plans each problem that many times and keeps the
    shortest. Returns one dict per problem: `id`, `solved`, `time_ms`, `path` (a `[waypoints,
    joints]` array), `path_length`, and `error` for a problem that could not be attempted.
    """
    if isinstance(problems, Mapping):
        set_: dict[str, Any] = dict(problems)
    elif isinstance(problems, (str, bytes)) or not hasattr(problems, "__iter__"):
        raise TypeError(
            f"problems: expected a problem set (a dict) or a list of problems, got {type(problems).__name__}"
        )
    else:
        set_ = {"problems": list(problems)}
    if robot is not None:
        if not isinstance(robot, Mapping):
            raise TypeError(
                "robot: expected a dict {link_lengths, link_radius, base, joint_limits}, "
                f"got {type(robot).__name__}"
            )
        set_["robot"] = dict(robot)
    if motion_resolution is not None:
        set_["motion_resolution"] = _args.real(motion_resolution, "motion_resolution")
    seed = _args.seed(seed)
    shortcut = _args.boolean(shortcut, "shortcut")
    runs = _args.integer(runs, "runs", 1, _args.MAX_SEED)
    time_limit = _args.real(time_limit, "time_limit")
    text = keywords_json(set_, what="argument")
    out = json.loads(_pgvl.plan(text, seed=seed, shortcut=shortcut, runs=runs, time_limit=time_limit))
    for o, p in zip(out, set_.get("problems", [])):
        start = p.get("start") if isinstance(p, Mapping) else None
        joints = len(start) if isinstance(start, (list, tuple)) else 0
        o["path"] = np.asarray(o["path"], dtype=np.float64).reshape(len(o["path"]), -1 if o["path"] else joints)
    return out


def problems(**config: Any) -> dict[str, Any]:
    """A random problem set for the reacher's arm, as `pgvl problems`: keywords `count`,
    `obstacles` (`[min, max]` circles), `radius`, `distance`, `motion_resolution`, `seed`."""
    return json.loads(_pgvl.problems(keywords_json(config)))
