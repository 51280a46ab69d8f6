"""Why a grid image policy fails: its rollouts classified by how they end.

    python scripts/grid_freezes.py RUN [METHOD ...]

RUN is a `pgvl reproduce grid` folder (or one `seed-K` folder of a `--seeds` run); METHOD a
checkpoint name under `RUN/checkpoints` (default: latent_xy latent_y). Every test trajectory of
`RUN/data/test.safetensors` is rolled out for its ground-truth length T, as `pgvl eval`'s exact
rollout, through the `pgvl` Python package (`pgvl.Policy`, `pgvl/Grid-v0`). The grid's image is
a function of the state, so a rollout whose state stops changing off the goal is frozen for good:
the policy sees the same image and repeats the same action. A failure is counted as

- `stay`: the policy chose "stay" (action `pgvl.STAY`) off the goal,
- `refused`: it chose a move off the grid (refused: the robot stays where it is),
- `other`: it reached step T elsewhere without freezing (a wrong turn or an oscillation).

Printed per method: the rollouts, successes, each kind of failure, the policy accuracy over all
rollouts (the paper's "accuracy avg": the share of the first T steps whose action equals the
ground truth's, averaged over trajectories) and over the rollouts that did not freeze.
Needs the `pgvl` wheel and gymnasium (docs/python.md, "Install").
"""

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

import pgvl


def action_of(move):
    """The grid's action index of a move `(dx, dy)` (`pgvl.GRID_MOVES[action_of(m)] == m`)."""
    dx, dy = (int(v) for v in move)
    return 3 * (dx + 1) + (dy + 1)


def classify(policy, env, ep):
    """(kind, accuracy) of one exact-length rollout from test episode `ep`."""
    x0, y = ep["x"][0], ep["y"][0]
    goal = ep["x_next"][-1]
    moves = [action_of(u) for u in ep["u"]]
    obs, _ = env.reset(options={"x": x0, "y": y})
    right, kind = 0, None
    for t, truth in enumerate(moves):
        a = int(policy.act(obs))
        right += a == truth
        off_goal = not np.array_equal(obs["x"], goal)
        if kind is None and a == pgvl.STAY and off_goal:
            kind = "stay"
        obs, _, _, _, info = env.step(a)
        if kind is None and info.get("refused") and off_goal:
            kind = "refused"
    if np.array_equal(obs["x"], goal):
        kind = "success"
    return kind or "other", right / len(moves)


def main(argv):
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv else 2
    run = Path(argv[0])
    methods = argv[1:] or ["latent_xy", "latent_y"]
    data = pgvl.load(run / "data" / "test.safetensors")
    world = data.metadata.get("world")
    if world != "grid":
        print(f"{run}/data/test.safetensors: world `{world}`; expected `grid`", file=sys.stderr)
        return 2
    env = gym.make("pgvl/Grid-v0")
    for m in methods:
        policy = pgvl.Policy.load(run / "checkpoints" / m)
        kinds, accs = [], []
        for e in range(data.num_episodes):
            k, a = classify(policy, env, data.episode(e))
            kinds.append(k)
            accs.append(a)
        accs = np.array(accs)
        frozen = np.array([k in ("stay", "refused") for k in kinds])
        count = {k: kinds.count(k) for k in ("success", "stay", "refused", "other")}
        print(
            f"{m}: {len(kinds)} rollouts, {count['success']} successes; failures: "
            f"{count['stay']} frozen by stay off the goal, {count['refused']} by a refused move, "
            f"{count['other']} other; accuracy {100 * accs.mean():.2f} % "
            f"({100 * accs[~frozen].mean():.2f} % over the {int((~frozen).sum())} not frozen)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
