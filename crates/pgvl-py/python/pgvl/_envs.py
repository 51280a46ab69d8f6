"""Gymnasium environments over pgvl's worlds, stepped and rendered in Rust."""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _args, _pgvl

# The grid's nine moves, in the order of its `Discrete(9)` actions: index 3 * (dx + 1) + (dy + 1)
# for the move (dx, dy) with dx, dy in {-1, 0, 1}; index 4 is "stay".
GRID_MOVES = np.array([[a, b] for a in (-1, 0, 1) for b in (-1, 0, 1)], dtype=np.float32)
STAY = 4


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"{type(value).__name__} is not a config value")


# Config integers are TOML's: signed 64-bit.
_INT_RANGE = 2**63


def _check(key: str, value: Any, what: str) -> None:
    """A `ValueError` or `TypeError` naming `key` (dotted, with list indices) for a value no
    config holds: None, a non-finite number, an integer beyond ±2**63, an object JSON lacks."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if value is None:
        raise ValueError(f"{what} `{key}` = None: expected a config value (a number, string, bool, list or dict)")
    if isinstance(value, (bool, str)):
        return
    if isinstance(value, numbers.Integral):
        if not -_INT_RANGE <= int(value) < _INT_RANGE:
            raise ValueError(f"{what} `{key}` = {value}: expected an integer within ±2**63")
    elif isinstance(value, numbers.Real):
        if not math.isfinite(value):
            raise ValueError(f"{what} `{key}` = {value}: expected a finite number")
    elif isinstance(value, Mapping):
        for k, v in value.items():
            if not isinstance(k, str):
                raise TypeError(f"{what} `{key}`: key {k!r} is not a string")
            _check(f"{key}.{k}", v, what)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check(f"{key}[{i}]", v, what)
    else:
        raise TypeError(
            f"{what} `{key}`: {type(value).__name__} is not a config value (a number, string, bool, list or dict)"
        )


def keywords_json(kwargs: Mapping[str, Any], what: str = "keyword") -> str:
    """Keyword arguments as the JSON text the Rust core reads, or an error naming the key (and
    the place within it) whose value no config holds."""
    for key, value in kwargs.items():
        _check(key, value, what)
    return json.dumps(dict(kwargs), default=_jsonable, allow_nan=False)


def move_index(u: np.ndarray) -> np.ndarray:
    """The `Discrete(9)` index of grid moves `u` (`[..., 2]`, values -1, 0, 1)."""
    u = np.asarray(u)
    return ((u[..., 0] + 1) * 3 + (u[..., 1] + 1)).astype(np.int64)


class _Shapes:
    """The spaces and the layout of `y` of one world core."""

    def __init__(self, core: Any) -> None:
        dx, dy, du, h, w, discrete = core.spec
        goal, slots, width = core.layout
        self.dx, self.dy, self.du, self.h, self.w = dx, dy, du, h, w
        self.discrete = discrete
        self.goal, self.slots, self.width = goal, slots, width
        (xl, xh), (gl, gh), (sl, sh) = (tuple(np.array(b, dtype=np.float32) for b in p) for p in core.bounds)
        obs = {
            "x": spaces.Box(xl, xh, (dx,), np.float32),
            "goal": spaces.Box(gl, gh, (goal,), np.float32),
        }
        if slots:
            obs["obstacles"] = spaces.Box(np.tile(sl, (slots, 1)), np.tile(sh, (slots, 1)), (slots, width), np.float32)
        obs["image"] = spaces.Box(0, 255, (h, w, 1), np.uint8)
        self.observation_space = spaces.Dict(obs)
        if discrete:
            self.action_space: spaces.Space = spaces.Discrete(9)
        else:
            m = np.float32(core.max_step)
            self.action_space = spaces.Box(-m, m, (du,), np.float32)

    def observation(self, x: np.ndarray, y: np.ndarray, image: np.ndarray) -> dict[str, np.ndarray]:
        """The observation dict of states `x` `[..., dx]`, `y` `[..., dy]` and images `[..., h*w]`."""
        lead = x.shape[:-1]
        obs = {"x": x, "goal": y[..., : self.goal].copy()}
        if self.slots:
            obs["obstacles"] = y[..., self.goal :].reshape(*lead, self.slots, self.width).copy()
        obs["image"] = image.reshape(*lead, self.h, self.w, 1)
        return obs

    def actions(self, action: Any, rows: int | None) -> np.ndarray:
        """Actions of the action space (one, or `rows`) as the world's float32 vectors.

        A move index outside `Discrete(9)` raises `ValueError`; a joint step outside the `Box`
        is clipped by the world to `max_step` per joint, but a non-finite one raises
        `ValueError` naming its index; a wrong shape raises `ValueError`, what is not a number
        `TypeError`."""
        name = "action" if rows is None else "actions"
        lead = () if rows is None else (rows,)
        if self.discrete:
            return GRID_MOVES[_args.move_indices(action, name, lead, len(GRID_MOVES))]
        return _args.actions(action, name, (*lead, self.du))

    def from_expert(self, u: np.ndarray) -> Any:
        """The world's action vector(s) as actions of the action space."""
        return move_index(u) if self.discrete else u.astype(np.float32)


#: The most sub-environments one vector environment holds (as the Rust core allows).
MAX_SUB_ENVS = 65_536


def _render_mode(render_mode: Any, modes: list[str]) -> None:
    if render_mode is not None and not (isinstance(render_mode, str) and render_mode in modes):
        raise ValueError(f"render_mode = {render_mode!r}: expected None or 'rgb_array'")


def _options(options: Any) -> Mapping[str, Any]:
    """`reset`'s options: None, or a dict of `x` and/or `y` (the state to start from)."""
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise TypeError(f"options: expected a dict (keys 'x', 'y') or None, got {type(options).__name__}")
    unknown = sorted(str(k) for k in options if k not in ("x", "y"))
    if unknown:
        raise ValueError(f"options: unknown key(s) {', '.join(unknown)}; expected 'x' and/or 'y' (the start state)")
    return options


class PgvlEnv(gym.Env):
    """One pgvl world as a Gymnasium environment.

    Observations are a `Dict`: `x` (the robot state), `goal`, `obstacles` (worlds with obstacle
    slots: `[slots, width]`, an unused slot all zeros) and `image` (`uint8`, `[H, W, 1]`, the
    world's camera). Actions are `Discrete(9)` grid moves (see `GRID_MOVES`) or a `Box` of joint
    steps of at most `max_step` radians. An episode terminates at the goal (reward 1, else 0);
    `info` carries `success`, `collided` and `refused` (a move off the grid). `reset(seed=s)`
    starts the episode that dataset generation draws from seed `s`, so an expert rollout from it
    reproduces that dataset episode. `options={"x": ..., "y": ...}` starts from a given state.
    The keyword arguments are the world's config keys (`pgvl generate <world> --print-config`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, world: str = "grid", render_mode: str | None = None, **kwargs: Any) -> None:
        _render_mode(render_mode, self.metadata["render_modes"])
        self._core = _pgvl.World(_args.string(world, "world"), keywords_json(kwargs))
        self._shapes = _Shapes(self._core)
        self.observation_space = self._shapes.observation_space
        self.action_space = self._shapes.action_space
        self.render_mode = render_mode
        self.world = world

    @property
    def config(self) -> dict[str, Any]:
        """The world's resolved config (the defaults of `pgvl generate <world>` and the keywords)."""
        return json.loads(self._core.config)

    @property
    def success_threshold(self) -> float:
        """The largest goal deviation that counts as success (cells or radians)."""
        return self._core.success_threshold

    def _observation(self) -> dict[str, np.ndarray]:
        x = np.asarray(self._core.x(), dtype=np.float32)
        y = np.asarray(self._core.y(), dtype=np.float32)
        image = np.frombuffer(self._core.render(), dtype=np.uint8).copy()
        return self._shapes.observation(x, y, image)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None:
            seed = _args.seed(seed)
        s = self._shapes
        given = _options(options)
        # Checked before anything changes: a bad option leaves the environment as it was.
        x = None if "x" not in given else _args.finite(given["x"], "options['x']", (s.dx,))
        y = None if "y" not in given else _args.finite(given["y"], "options['y']", (s.dy,))
        super().reset(seed=seed)
        episode = seed if seed is not None else int(self.np_random.integers(0, 2**63))
        self._core.reset(episode)
        if x is not None or y is not None:
            cx, cy = self.state()
            self._core.set_state(
                (cx if x is None else x).tolist(), (cy if y is None else y).tolist()
            )
        return self._observation(), {"success": self._core.at_goal(), "collided": False, "refused": False}

    def set_state(self, x: Any, y: Any) -> None:
        """Puts the world into state `(x, y)`; the expert plans afresh from there."""
        s = self._shapes
        self._core.set_state(_args.finite(x, "x", (s.dx,)).tolist(), _args.finite(y, "y", (s.dy,)).tolist())

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The robot state `x` and the environment state `y` (goal, then the obstacle slots)."""
        return np.asarray(self._core.x(), dtype=np.float32), np.asarray(self._core.y(), dtype=np.float32)

    def step(self, action: Any):
        u = self._shapes.actions(action, None)
        done, refused, collided = self._core.step(u.tolist())
        info = {"success": done, "collided": collided, "refused": refused}
        return self._observation(), float(done), done, False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        h, w = self._shapes.h, self._shapes.w
        rgb = self._core.render_rgb()
        if rgb is not None:
            return np.frombuffer(rgb, dtype=np.uint8).reshape(h, w, 3).copy()
        image = np.frombuffer(self._core.render(), dtype=np.uint8).reshape(h, w, 1)
        return np.repeat(image, 3, axis=2)

    def expert_action(self) -> Any:
        """The planner's action from the current state (the expert that labels the world's datasets).

        While the episode follows the expert, this is the next step of its plan; after any other
        action it plans again from the state reached, seeded by that state, so a state reached off
        the plan is labelled the same way whenever it is asked. At the goal it is the stay action.
        """
        u = self._core.expert_action()
        if u is None:
            return STAY if self._shapes.discrete else np.zeros(self._shapes.du, dtype=np.float32)
        u = np.asarray(u, dtype=np.float32)
        return int(move_index(u)) if self._shapes.discrete else u


class PgvlVectorEnv(VectorEnv):
    """`num_envs` copies of one pgvl world, stepped and rendered together in Rust.

    The same observations, rewards and infos as `num_envs` `PgvlEnv`s (sub-environment `i` of
    `reset(seed=s)` is `PgvlEnv.reset(seed=s + i)`), with Gymnasium's next-step autoreset: the step
    after an episode ends resets that sub-environment. `max_episode_steps` truncates as
    Gymnasium's `TimeLimit` does.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        world: str = "grid",
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        _render_mode(render_mode, self.metadata["render_modes"])
        num_envs = _args.integer(num_envs, "num_envs", 1, MAX_SUB_ENVS)
        if max_episode_steps is not None:
            max_episode_steps = _args.integer(max_episode_steps, "max_episode_steps", 1)
        world = _args.string(world, "world")
        self._core = _pgvl.VecWorld(world, keywords_json(kwargs), num_envs)
        # A single world of the same config gives the spaces.
        self._shapes = _Shapes(_pgvl.World(world, keywords_json(kwargs)))
        self.num_envs = num_envs
        self.world = world
        self.render_mode = render_mode
        self.single_observation_space = self._shapes.observation_space
        self.single_action_space = self._shapes.action_space
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._max_steps = max_episode_steps
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._images: np.ndarray | None = None

    @property
    def config(self) -> dict[str, Any]:
        """The world's resolved config."""
        return json.loads(self._core.config)

    def _observation(self, xb: bytes, yb: bytes, ib: bytes) -> dict[str, np.ndarray]:
        s, n = self._shapes, self.num_envs
        x = np.frombuffer(xb, dtype=np.float32).reshape(n, s.dx).copy()
        y = np.frombuffer(yb, dtype=np.float32).reshape(n, s.dy)
        images = np.frombuffer(ib, dtype=np.uint8).reshape(n, s.h * s.w).copy()
        self._images = images
        return s.observation(x, y, images)

    def _episode_seed(self, i: int, seed: int | None) -> int:
        if seed is not None or self._rngs[i] is None:
            self._rngs[i], _ = seeding.np_random(seed)
            if seed is not None:
                return int(seed)
        return int(self._rngs[i].integers(0, 2**63))

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        n, s = self.num_envs, self._shapes
        seeds = self._seeds(seed)
        given = _options(options)
        # Checked before anything changes: a bad option leaves the environment as it was.
        x = None if "x" not in given else _args.finite(given["x"], "options['x']", (n, s.dx))
        y = None if "y" not in given else _args.finite(given["y"], "options['y']", (n, s.dy))
        episode = [self._episode_seed(i, v) for i, v in enumerate(seeds)]
        xb, yb, ib = self._core.reset(episode)
        if x is not None or y is not None:
            x = np.frombuffer(xb, dtype=np.float32).reshape(n, s.dx) if x is None else x
            y = np.frombuffer(yb, dtype=np.float32).reshape(n, s.dy) if y is None else y
            xb, yb, ib = self._core.set_states(np.ascontiguousarray(x).tobytes(), np.ascontiguousarray(y).tobytes())
        obs = self._observation(xb, yb, ib)
        self._elapsed[:] = 0
        self._autoreset[:] = False
        return obs, {}

    def _seeds(self, seed: Any) -> list[int | None]:
        """The seed of every sub-environment: `seed + i` for one seed, or one each (None: from
        the sub-environment's generator)."""
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (numbers.Integral, np.bool_)):
            first = _args.seed(seed)
            if first + n - 1 > _args.MAX_SEED:
                raise ValueError(
                    f"seed = {first}: sub-environment {n - 1} would get seed {first + n - 1}, beyond 2**64 - 1"
                )
            return [first + i for i in range(n)]
        if isinstance(seed, (str, bytes, Mapping)) or not hasattr(seed, "__len__"):
            raise TypeError(f"seed: expected an integer, a list of {n} seeds or None, got {type(seed).__name__}")
        seeds = list(seed)
        if len(seeds) != n:
            raise ValueError(f"seed: {len(seeds)} seeds for {n} sub-environments")
        return [None if v is None else _args.seed(v, f"seed[{i}]") for i, v in enumerate(seeds)]

    def set_states(self, x: Any, y: Any) -> dict[str, np.ndarray]:
        """Puts sub-environment `i` into state `(x[i], y[i])`; returns the observation."""
        s, n = self._shapes, self.num_envs
        x = np.ascontiguousarray(_args.finite(x, "x", (n, s.dx)))
        y = np.ascontiguousarray(_args.finite(y, "y", (n, s.dy)))
        return self._observation(*self._core.set_states(x.tobytes(), y.tobytes()))

    def step(self, actions: Any):
        n = self.num_envs
        u = np.ascontiguousarray(self._shapes.actions(actions, n), dtype=np.float32)
        resets = [(int(i), self._episode_seed(int(i), None)) for i in np.flatnonzero(self._autoreset)]
        xb, yb, ib, fb = self._core.step(u.tobytes(), resets)
        obs = self._observation(xb, yb, ib)
        flags = np.frombuffer(fb, dtype=np.bool_).reshape(n, 3)  # bytes 0 or 1
        terminated, refused, collided = flags[:, 0].copy(), flags[:, 1].copy(), flags[:, 2].copy()
        self._elapsed += 1
        self._elapsed[self._autoreset] = 0
        if self._max_steps is None:
            truncated = np.zeros(n, dtype=bool)
        else:
            truncated = self._elapsed >= self._max_steps
        truncated[self._autoreset] = False
        reward = terminated.astype(np.float64)
        live = ~self._autoreset
        info = {
            "success": terminated,
            "_success": live.copy(),
            "collided": collided,
            "_collided": live.copy(),
            "refused": refused,
            "_refused": live.copy(),
        }
        self._autoreset = terminated | truncated
        return obs, reward, terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array" or self._images is None:
            return None
        s = self._shapes
        frames = self._images.reshape(self.num_envs, s.h, s.w, 1)
        return tuple(np.repeat(frames, 3, axis=3))

    def expert_actions(self) -> tuple[Any, np.ndarray]:
        """The planner's action for every sub-environment (planned in parallel) and whether it
        gave one: False where it considers the goal reached or finds no path from the state (the
        action there is "stay")."""
        ub, gb = self._core.expert_actions()
        u = np.frombuffer(ub, dtype=np.float32).reshape(self.num_envs, self._shapes.du).copy()
        return self._shapes.from_expert(u), np.frombuffer(gb, dtype=np.uint8).astype(bool)
