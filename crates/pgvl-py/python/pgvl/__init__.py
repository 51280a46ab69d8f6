"""pgvl from Python: motion planner guided visuomotor policy learning on pgvl's Rust core.

- Gymnasium environments for every world: `gymnasium.make("pgvl/Grid-v0")`, `Reacher-v0`,
  `GridObstacles-v0`, `ArmObstacles-v0` (keywords: the world's config keys), vectorised in Rust
  with `gymnasium.make_vec(..., num_envs=64)`; the planner as an expert from any state
  (`env.unwrapped.expert_action()`).
- Datasets: `generate(world, out, **config)`, `load(path)`.
- Planning: `plan(problems)`, `problems(**config)`.
- Trained policies: `Policy.load(checkpoint).act(observation)`.
"""

import gymnasium as _gym

from ._data import Dataset, generate, load, load_config, plan, problems
from ._envs import GRID_MOVES, STAY, PgvlEnv, PgvlVectorEnv
from ._pgvl import __version__
from ._pgvl import worlds as _worlds
from ._policy import Policy

__all__ = [
    "GRID_MOVES",
    "STAY",
    "ENV_IDS",
    "Dataset",
    "PgvlEnv",
    "PgvlVectorEnv",
    "Policy",
    "__version__",
    "generate",
    "load",
    "load_config",
    "plan",
    "problems",
    "worlds",
]

# Every world of the Rust core: name, about, environment id, steps before truncation (several
# times the longest expert episode), in the order the core lists them.
_WORLDS = _worlds()

#: The registered environment ids, by world name.
ENV_IDS = {world: env_id for world, _, env_id, _ in _WORLDS}


def worlds() -> dict[str, str]:
    """The built-in worlds: name → one line about it."""
    return {world: about for world, about, _, _ in _WORLDS}


for _world, _, _id, _steps in _WORLDS:
    if _id not in _gym.registry:
        _gym.register(
            id=_id,
            entry_point="pgvl._envs:PgvlEnv",
            vector_entry_point="pgvl._envs:PgvlVectorEnv",
            max_episode_steps=_steps,
            kwargs={"world": _world},
        )
