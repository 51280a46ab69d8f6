"""Gymnasium environments over pgvl's worlds, stepped and rendered in Rust."""

from __future__ import annotations

import json
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _pgvl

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


def _check(key: str, value: Any) -> None:
    if value is None:
        raise ValueError(f"keyword `{key}` = None: expected a config value (a number, string, bool, list or dict)")
    if isinstance(value, dict):
        for k, v in value.items():
            _check(f"{key}.{k}", v)
    elif isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check(f"{key}[{i}]", v)


def keywords_json(kwargs: dict[str, Any]) -> str:
    """Keyword arguments as the JSON text the Rust core reads, or a ValueError naming the key."""
    for key, value in kwargs.items():
        _check(key, value)
        try:
            json.dumps(value, default=_jsonable, allow_nan=False)
        except (TypeError, ValueError) as e:
            raise ValueError(f"keyword `{key}` = {value!r}: {e}") from None
    return json.dumps(kwargs, default=_jsonable)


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
        """Actions in the action space (one, or `rows`) as the world's float32 vectors."""
        if self.discrete:
            k = np.asarray(action)
            if rows is not None and k.shape != (rows,):
                raise ValueError(f"actions: shape {k.shape}, expected ({rows},) move indices")
            if k.dtype.kind not in "iu" and not (k.dtype.kind == "f" and np.all(k == np.round(k))):
                raise ValueError(f"action {action!r}: expected an integer move index 0-8")
            k = k.astype(np.int64)
            if np.any((k < 0) | (k > 8)):
                raise ValueError(f"action {action!r}: expected move indices 0-8")
            return GRID_MOVES[k]
        u = np.asarray(action, dtype=np.float32)
        want = (self.du,) if rows is None else (rows, self.du)
        if u.shape != want:
            raise ValueError(f"action shape {u.shape}: expected {want}")
        return u

    def from_expert(self, u: np.ndarray) -> Any:
        """The world's action vector(s) as actions of the action space."""
        return move_index(u) if self.discrete else u.astype(np.float32)


def _floats(values: Any, n: int, what: str) -> np.ndarray:
    a = np.asarray(values, dtype=np.float32)
    if a.shape != (n,):
        raise ValueError(f"{what}: shape {a.shape}, expected ({n},)")
    return a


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
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        self._core = _pgvl.World(world, keywords_json(kwargs))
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
        super().reset(seed=seed)
        episode = seed if seed is not None else int(self.np_random.integers(0, 2**63))
        self._core.reset(episode)
        if options and ("x" in options or "y" in options):
            x = options.get("x", self._core.x())
            y = options.get("y", self._core.y())
            self.set_state(x, y)
        return self._observation(), {"success": self._core.at_goal(), "collided": False, "refused": False}

    def set_state(self, x: Any, y: Any) -> None:
        """Puts the world into state `(x, y)`; the expert plans afresh from there."""
        s = self._shapes
        self._core.set_state(_floats(x, s.dx, "x").tolist(), _floats(y, s.dy, "y").tolist())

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
        image = np.frombuffer(self._core.render(), dtype=np.uint8).reshape(self._shapes.h, self._shapes.w, 1)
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
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: expected None or 'rgb_array'")
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs = {num_envs!r}: expected a whole number of sub-environments, at least 1")
        if max_episode_steps is not None and max_episode_steps < 1:
            raise ValueError(f"max_episode_steps = {max_episode_steps}: expected at least 1")
        self._core = _pgvl.VecWorld(world, keywords_json(kwargs), int(num_envs))
        # A single world of the same config gives the spaces.
        self._shapes = _Shapes(_pgvl.World(world, keywords_json(kwargs)))
        self.num_envs = int(num_envs)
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
        n = self.num_envs
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"seed: {len(seeds)} seeds for {n} sub-environments")
        episode = [self._episode_seed(i, s) for i, s in enumerate(seeds)]
        obs = self._observation(*self._core.reset(episode))
        if options and ("x" in options or "y" in options):
            obs = self.set_states(options["x"], options["y"])
        self._elapsed[:] = 0
        self._autoreset[:] = False
        return obs, {}

    def set_states(self, x: Any, y: Any) -> dict[str, np.ndarray]:
        """Puts sub-environment `i` into state `(x[i], y[i])`; returns the observation."""
        s, n = self._shapes, self.num_envs
        x = np.ascontiguousarray(x, dtype=np.float32)
        y = np.ascontiguousarray(y, dtype=np.float32)
        if x.shape != (n, s.dx) or y.shape != (n, s.dy):
            raise ValueError(f"x, y: shapes {x.shape} and {y.shape}, expected ({n}, {s.dx}) and ({n}, {s.dy})")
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
