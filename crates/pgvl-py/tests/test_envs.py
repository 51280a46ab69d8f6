"""The Gymnasium environments: the checker, the expert, the vector environment, bad input."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import pgvl

IDS = sorted(pgvl.ENV_IDS.values())


def test_every_world_is_registered():
    assert set(pgvl.ENV_IDS) == set(pgvl.worlds())
    assert {
        "pgvl/Grid-v0",
        "pgvl/Reacher-v0",
        "pgvl/GridObstacles-v0",
        "pgvl/ArmObstacles-v0",
        "pgvl/Panda-v0",
    } == set(IDS)


def test_the_panda_observes_its_joints_goal_obstacles_and_a_depth_image():
    env = gym.make("pgvl/Panda-v0")
    obs, _ = env.reset(seed=0)
    assert obs["x"].shape == (7,) and obs["goal"].shape == (7,) and obs["image"].shape == (64, 64, 1)
    slots = obs["obstacles"]
    assert slots.shape == (16, 14)
    present = slots[:, 13] == 1
    # Every scene family has five obstacles or more; an empty slot is all zeros.
    assert present.sum() >= 5 and np.all(slots[~present] == 0)
    # One kind per obstacle, and unit quaternions.
    np.testing.assert_array_equal(slots[present, :3].sum(axis=1), 1)
    np.testing.assert_allclose(np.linalg.norm(slots[present, 6:10], axis=1), 1, rtol=1e-5)
    # The depth image sees the arm and the scene (0: nothing within the depth range).
    assert (obs["image"] > 0).mean() > 0.1
    assert isinstance(env.action_space, gym.spaces.Box) and env.action_space.shape == (7,)
    np.testing.assert_allclose(env.action_space.high, 0.1)
    with pytest.raises(ValueError, match="panda.families"):
        gym.make("pgvl/Panda-v0", families=["kitchen"])
    # `rgb_array` shows the shaded view (coloured), the observation the depth image.
    frame = gym.make("pgvl/Panda-v0", render_mode="rgb_array")
    frame.reset(seed=0)
    rgb = frame.render()
    assert rgb.shape == (64, 64, 3) and (rgb[..., 0] != rgb[..., 2]).any()


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    check_env(env.unwrapped, skip_render_check=False)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    frame = env.render()
    h, w, _ = env.observation_space["image"].shape
    assert frame.shape == (h, w, 3) and frame.dtype == np.uint8


@pytest.mark.parametrize("env_id", IDS)
def test_the_expert_reaches_the_goal(env_id):
    env = gym.make(env_id)
    for seed in range(3):
        obs, info = env.reset(seed=seed)
        for _ in range(1000):
            obs, reward, terminated, truncated, info = env.step(env.unwrapped.expert_action())
            if terminated or truncated:
                break
        assert terminated and info["success"] and reward == 1.0, f"{env_id} seed {seed}: {info}"
        assert not info["collided"]


def test_spaces_and_observation_layout():
    env = gym.make("pgvl/GridObstacles-v0")
    obs, _ = env.reset(seed=1)
    assert set(obs) == {"x", "goal", "obstacles", "image"}
    assert env.action_space == gym.spaces.Discrete(9)
    x, y = env.unwrapped.state()
    np.testing.assert_array_equal(obs["x"], x)
    np.testing.assert_array_equal(np.concatenate([obs["goal"], obs["obstacles"].ravel()]), y)
    arm = gym.make("pgvl/Reacher-v0", max_step=0.05)
    assert isinstance(arm.action_space, gym.spaces.Box) and arm.action_space.shape == (3,)
    np.testing.assert_allclose(arm.action_space.high, 0.05)
    assert "obstacles" not in arm.observation_space.spaces
    assert arm.unwrapped.config["reacher"]["max_step"] == 0.05


def test_reset_is_seeded_and_options_set_the_state():
    env = gym.make("pgvl/Reacher-v0")
    a, _ = env.reset(seed=7)
    b, _ = env.reset(seed=7)
    c, _ = env.reset(seed=8)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert not np.array_equal(a["x"], c["x"])
    d, _ = env.reset(seed=8, options={"x": a["x"], "y": a["goal"]})
    for k in a:
        np.testing.assert_array_equal(d[k], a[k])


def test_the_expert_labels_a_state_the_same_way_off_its_plan():
    env = gym.make("pgvl/ArmObstacles-v0").unwrapped
    env.reset(seed=3)
    # Half the planned step: off the plan, so the expert plans again from the state reached.
    env.step(env.expert_action() * np.float32(0.5))
    first = env.expert_action()
    x, y = env.state()
    env.reset(seed=4)
    env.set_state(x, y)
    np.testing.assert_array_equal(env.expert_action(), first)


@pytest.mark.parametrize(
    "env_id, limit",
    [("pgvl/Grid-v0", None), ("pgvl/Reacher-v0", None), ("pgvl/GridObstacles-v0", None), ("pgvl/Grid-v0", 7)],
)
def test_a_vector_env_of_64_equals_64_single_envs(env_id, limit):
    n, steps = 64, 60
    kw = {} if limit is None else {"max_episode_steps": limit}
    vec = gym.make_vec(env_id, num_envs=n, **kw)
    assert isinstance(vec.unwrapped, pgvl.PgvlVectorEnv)
    ref = SyncVectorEnv([lambda: gym.make(env_id, **kw) for _ in range(n)], autoreset_mode=AutoresetMode.NEXT_STEP)
    a, _ = vec.reset(seed=100)
    b, _ = ref.reset(seed=100)
    ended = truncations = 0
    for t in range(steps):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k], err_msg=f"{env_id} step {t} {k}")
        # Half the sub-environments follow the expert (and so end episodes and autoreset).
        expert, _ = vec.unwrapped.expert_actions()
        random = vec.action_space.sample()
        actions = np.where((np.arange(n) % 2 == 0).reshape((n,) + (1,) * (np.ndim(random) - 1)), expert, random)
        a, ra, ta, tra, ia = vec.step(actions)
        b, rb, tb, trb, ib = ref.step(actions)
        np.testing.assert_array_equal(ra, rb)
        np.testing.assert_array_equal(ta, tb)
        np.testing.assert_array_equal(tra, trb)
        np.testing.assert_array_equal(ia["success"], ib["success"])
        np.testing.assert_array_equal(ia["collided"], ib["collided"])
        ended += int(ta.sum() + tra.sum())
        truncations += int(tra.sum())
    assert ended >= n // 4, f"only {ended} episodes ended: autoreset untested"
    if limit is not None:
        assert truncations > 0, "no episode was truncated"


def test_bad_input_raises_value_error_naming_it():
    with pytest.raises(ValueError, match="grid.sise"):
        gym.make("pgvl/Grid-v0", sise=16)
    with pytest.raises(ValueError, match="grid.size"):
        gym.make("pgvl/Grid-v0", size="big")
    with pytest.raises(ValueError, match="planner.attempts"):
        gym.make("pgvl/ArmObstacles-v0", planner={"attempts": 0})
    with pytest.raises(ValueError, match="mars"):
        pgvl.PgvlEnv(world="mars")
    with pytest.raises(ValueError, match="render_mode"):
        pgvl.PgvlEnv(render_mode="human")
    env = gym.make("pgvl/Grid-v0").unwrapped
    env.reset(seed=0)
    for bad in (9, -1, 2.5):
        with pytest.raises(ValueError, match="move ind"):
            env.step(bad)
    arm = gym.make("pgvl/Reacher-v0").unwrapped
    arm.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        arm.step(np.zeros(2, dtype=np.float32))
    with pytest.raises(ValueError):
        arm.set_state([0.0, 0.0], [0.0, 0.0, 0.0])
    for n in (0, -3, 10**9):
        with pytest.raises(ValueError, match="num_envs"):
            gym.make_vec("pgvl/Grid-v0", num_envs=n)
    vec = gym.make_vec("pgvl/Grid-v0", num_envs=4)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match="actions"):
        vec.step(np.zeros(3, dtype=np.int64))
