"""The repository's analysis scripts that use the package: `scripts/grid_freezes.py`."""

import importlib.util
import pathlib

import gymnasium as gym
import numpy as np
import pytest

import pgvl

REPO = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def freezes():
    spec = importlib.util.spec_from_file_location("grid_freezes", REPO / "scripts" / "grid_freezes.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def test_split(tmp_path_factory):
    out = tmp_path_factory.mktemp("grid") / "data"
    splits = {"plan": {"episodes": 2}, "demo": {"episodes": 2}, "auto": {"images": 2}, "test": {"episodes": 20}}
    pgvl.generate("grid", out, splits=splits, seed=5)
    return pgvl.load(out / "test.safetensors")


class Replay:
    """Acts the episode's ground-truth moves in order, but `wrong` from step `at` on (`once`: at
    step `at` only), as a policy that sees the same image after a "stay" repeats itself."""

    def __init__(self, moves, at=None, wrong=pgvl.STAY, once=False):
        self.moves, self.at, self.wrong, self.once, self.t = moves, at, wrong, once, 0

    def act(self, obs):
        t, self.t = self.t, self.t + 1
        if self.at is not None and (t == self.at or (t > self.at and not self.once)):
            return self.wrong
        return self.moves[t]


def test_action_of_inverts_the_move_table(freezes):
    assert [freezes.action_of(m) for m in pgvl.GRID_MOVES] == list(range(len(pgvl.GRID_MOVES)))


def test_the_expert_succeeds_and_a_stay_off_the_goal_freezes(freezes, test_split):
    env = gym.make("pgvl/Grid-v0")
    long = [e for e in range(test_split.num_episodes) if len(test_split.episode(e)["u"]) >= 4]
    assert long, "the test split has no trajectory of four moves"
    for e in long:
        ep = test_split.episode(e)
        moves = [freezes.action_of(u) for u in ep["u"]]
        assert freezes.classify(Replay(moves), env, ep) == ("success", 1.0)
        # "stay" at step 2: the robot stays two moves short, and every later step is wrong.
        kind, acc = freezes.classify(Replay(moves, at=2), env, ep)
        assert kind == "stay"
        assert acc == pytest.approx(2 / len(moves))


def test_a_policy_that_never_stays_but_errs_is_not_frozen(freezes, test_split):
    env = gym.make("pgvl/Grid-v0")
    ep = max((test_split.episode(e) for e in range(test_split.num_episodes)), key=lambda ep: len(ep["u"]))
    moves = [freezes.action_of(u) for u in ep["u"]]
    # One wrong move at the start (the opposite of the truth), then the truth: ends off the goal.
    opposite = freezes.action_of(-np.asarray(pgvl.GRID_MOVES[moves[0]]))
    kind, acc = freezes.classify(Replay(moves, at=0, wrong=opposite, once=True), env, ep)
    assert kind in ("other", "refused")
    assert acc == pytest.approx((len(moves) - 1) / len(moves))


def test_failed_starts_lists_the_unsuccessful_episodes_in_order():
    spec = importlib.util.spec_from_file_location("failed_starts", REPO / "scripts" / "failed_starts.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    results = {
        "per_trajectory": [
            {"episode": e, "exact": {"success": ok_exact}, "horizon": {"success": ok_horizon}}
            for e, ok_exact, ok_horizon in [(0, True, True), (1, False, True), (2, False, False), (3, True, False)]
        ]
    }
    assert module.failures(results, "exact") == [1, 2]
    assert module.failures(results, "horizon") == [2, 3]
