"""Datasets, planning and trained policies from Python, against the command-line program."""

import json
import pathlib
import subprocess

import numpy as np
import pytest

import pgvl

SPLITS = {"plan": {"episodes": 400}, "demo": {"episodes": 40}, "auto": {"images": 30}, "test": {"episodes": 12}}
CLI_SPLITS = [f"splits.{s}.{k}={v}" for s, d in SPLITS.items() for k, v in d.items()]


def run(cmd):
    o = subprocess.run([str(c) for c in cmd], capture_output=True, text=True)
    assert o.returncode == 0, f"{cmd}: {o.stderr}"
    return o


def sets(pairs):
    return [a for p in pairs for a in ("--set", p)]


@pytest.fixture(scope="module")
def grid_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("grid") / "data"
    report = pgvl.generate("grid", out, splits=SPLITS, seed=2)
    assert [s["split"] for s in report["splits"]] == ["plan", "demo", "auto", "test"]
    return out


def test_generate_writes_what_the_cli_writes(grid_data, pgvl_bin, tmp_path):
    cli = tmp_path / "cli"
    run([pgvl_bin, "generate", "grid", "--out", cli, "--seed", "2", "-q", *sets(CLI_SPLITS)])
    names = sorted(p.name for p in grid_data.iterdir())
    assert names == sorted(p.name for p in cli.iterdir())
    assert "config.json" in names and "test.safetensors" in names
    for name in names:
        assert (grid_data / name).read_bytes() == (cli / name).read_bytes(), name


def test_load_gives_arrays_and_metadata(grid_data):
    data = pgvl.load(grid_data)
    assert set(data) == {"plan", "demo", "auto", "test"}
    test = data["test"]
    assert test.num_episodes == 12 and test.metadata["world"] == "grid"
    assert test["x"].dtype == np.float32 and test["x"].shape[1] == 2
    assert test["image"].shape[1:] == (32, 32) and test["image"].dtype == np.uint8
    ep = test.episode(3)
    a, b = test["episode_offsets"][3], test["episode_offsets"][4]
    np.testing.assert_array_equal(ep["u"], test["u"][a:b])
    assert data["auto"]["image"].shape == (30, 32, 32)
    assert pgvl.load_config(grid_data)["seed"] == 2
    single = pgvl.load(grid_data / "plan.safetensors")
    assert single.num_episodes == 400


def test_generate_refuses_a_full_folder_and_bad_keys(grid_data, tmp_path):
    before = sorted(p.name for p in grid_data.iterdir())
    with pytest.raises(ValueError, match="not empty"):
        pgvl.generate("grid", grid_data, splits=SPLITS)
    assert sorted(p.name for p in grid_data.iterdir()) == before
    with pytest.raises(ValueError, match="splits.plan.episodez"):
        pgvl.generate("grid", tmp_path / "x", splits={"plan": {"episodez": 3}})
    with pytest.raises(ValueError, match="seed"):
        pgvl.generate("grid", tmp_path / "y", seed=None)
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
    with pytest.raises(ValueError, match="safetensors"):
        pgvl.load(tmp_path)


def test_the_expert_in_python_reproduces_the_planner_rollout(grid_data):
    # The test split's episodes are the greedy planner's: stepping the environment with the
    # expert from each episode's start state gives the same actions.
    test = pgvl.load(grid_data / "test.safetensors")
    import gymnasium as gym

    env = gym.make("pgvl/Grid-v0").unwrapped
    env.reset(seed=0)
    for i in range(test.num_episodes):
        ep = test.episode(i)
        env.set_state(ep["x"][0], ep["y"][0])
        for t in range(len(ep["u"])):
            np.testing.assert_array_equal(env.state()[0], ep["x"][t])
            k = env.expert_action()
            np.testing.assert_array_equal(pgvl.GRID_MOVES[k], ep["u"][t])
            env.step(k)


def eval_cli(pgvl_bin, ckpt, data, out):
    run([pgvl_bin, "eval", "--checkpoint", ckpt, "--data", data, "--out", out, "-q"])
    return json.loads(pathlib.Path(out).read_text())


def rollout(policy, test, lengths):
    """Rolls `policy` out from every test episode's start for `lengths[i]` steps, the live
    trajectories acting together as `pgvl eval` batches them; returns the visited states."""
    n = test.num_episodes
    envs = [pgvl.PgvlEnv("grid") for _ in range(n)]
    states = []
    for i, env in enumerate(envs):
        env.reset(seed=0)
        ep = test.episode(i)
        env.set_state(ep["x"][0], ep["y"][0])
        states.append([env.state()[0]])
    obs = [env._observation() for env in envs]
    for t in range(max(lengths)):
        live = [i for i in range(n) if lengths[i] > t]
        batch = {k: np.stack([obs[i][k] for i in live]) for k in obs[0]}
        actions = policy.act(batch)
        for i, a in zip(live, actions):
            obs[i], *_ = envs[i].step(int(a))
            states[i].append(envs[i].state()[0])
    return [np.array(s, dtype=np.float64) for s in states]


@pytest.mark.parametrize("stage", ["policy", "image-bc"])
def test_a_cli_checkpoint_acts_in_python_as_in_pgvl_eval(stage, grid_data, pgvl_bin, tmp_path):
    ckpt = tmp_path / stage
    extra = ["fit.epochs=3", "policy.hidden=[32, 32]"] if stage == "policy" else ["fit.epochs=1"]
    run([pgvl_bin, "train", stage, "--data", grid_data, "--out", ckpt, "-q", *sets(extra)])
    report = eval_cli(pgvl_bin, ckpt, grid_data, tmp_path / "eval.json")
    policy = pgvl.Policy.load(ckpt)
    assert policy.method == ("pi_mp" if stage == "policy" else "image_bc")
    assert policy.needs_images == (stage != "policy") and policy.discrete
    test = pgvl.load(grid_data / "test.safetensors")
    n = test.num_episodes
    truth = []
    for i in range(n):
        ep = test.episode(i)
        truth.append(np.vstack([ep["x"], ep["x_next"][-1:]]).astype(np.float64))
    for kind, lengths in (("exact", [len(t) - 1 for t in truth]), ("horizon", [report["horizon"]] * n)):
        states = rollout(policy, test, lengths)
        for i in range(n):
            want = report["per_trajectory"][i][kind]
            dev = float(np.sqrt(((states[i][-1] - truth[i][-1]) ** 2).sum()))
            assert dev == pytest.approx(want["goal_deviation"], abs=1e-9), (kind, i)
            m = min(len(states[i]), len(truth[i]))
            err = float(((states[i][:m] - truth[i][:m]) ** 2).sum(axis=1).mean())
            assert err == pytest.approx(want["trajectory_error"], abs=1e-9), (kind, i)
    # A single observation gives one move index the environment takes.
    env = pgvl.PgvlEnv("grid")
    obs, _ = env.reset(seed=5)
    a = policy.act(obs)
    assert isinstance(a, int) and env.action_space.contains(a)
    env.step(a)


def test_policy_load_refuses_what_is_not_a_checkpoint(tmp_path, grid_data):
    with pytest.raises(ValueError):
        pgvl.Policy.load(tmp_path / "missing")
    with pytest.raises(ValueError):
        pgvl.Policy.load(grid_data)


def test_plan_takes_the_paths_of_pgvl_plan(pgvl_bin, tmp_path):
    problem_set = pgvl.problems(count=6, seed=1)
    out = pgvl.plan(problem_set, shortcut=True, seed=4)
    assert [o["id"] for o in out] == [p["id"] for p in problem_set["problems"]]
    for o, p in zip(out, problem_set["problems"]):
        assert o["solved"], o
        np.testing.assert_allclose(o["path"][0], p["start"])
        np.testing.assert_allclose(o["path"][-1], p["goal"])
    f = tmp_path / "problems.json"
    f.write_text(json.dumps(problem_set))
    run([pgvl_bin, "plan", "--problems", f, "--out", tmp_path / "out.jsonl", "--shortcut", "--seed", "4", "-q"])
    cli = [json.loads(line) for line in (tmp_path / "out.jsonl").read_text().splitlines()]
    for o, c in zip(out, cli):
        np.testing.assert_array_equal(o["path"], np.array(c["path"]))
    # A bad problem is reported in its own outcome; a bad robot raises.
    bad = pgvl.plan([{"id": 7, "obstacles": [[0.5, 0.5, -1.0]], "start": [0, 0, 0], "goal": [1, 1, 1]}])
    assert not bad[0]["solved"] and bad[0]["error"]
    with pytest.raises(ValueError, match="robot"):
        pgvl.plan({"robot": {"link_lengths": [], "link_radius": 0.1, "base": [0, 0], "joint_limits": []}, "problems": []})
    with pytest.raises(ValueError, match="runs"):
        pgvl.plan(problem_set, runs=0)
    with pytest.raises(ValueError, match="count"):
        pgvl.problems(count="many")
