"""The start state of every test trajectory a method fails, for any world.

    python scripts/failed_starts.py RUN METHOD [METHOD ...]

RUN is a `pgvl reproduce` folder (or one `seed-K` folder of a `--seeds` run); METHOD a name under
`RUN/eval`. Reads `RUN/eval/METHOD/results.json` (`pgvl eval`'s per-trajectory scores) and the
starts `x` of `RUN/data/test.safetensors`, and prints, per method and rollout length (`exact`,
`horizon`), the failures and each one's start (the grid's cell, the reacher's joint angles).
Needs the `pgvl` wheel (docs/python.md, "Install").
"""

import json
import sys
from pathlib import Path

import pgvl


def failures(results, kind):
    """The episodes whose `kind` rollout did not succeed, in order."""
    return [t["episode"] for t in results["per_trajectory"] if not t[kind]["success"]]


def main(argv):
    if len(argv) < 2 or argv[0] in ("-h", "--help"):
        print(__doc__)
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    run = Path(argv[0])
    data = pgvl.load(run / "data" / "test.safetensors")
    for m in argv[1:]:
        results = json.loads((run / "eval" / m / "results.json").read_text())
        for kind in ("exact", "horizon"):
            f = failures(results, kind)
            starts = ", ".join(
                "[" + " ".join(f"{v:.2f}" for v in data.episode(e)["x"][0]) + "]" for e in f
            )
            print(f"{m} {kind}: {len(f)} of {len(results['per_trajectory'])} fail; starts: {starts or '-'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
