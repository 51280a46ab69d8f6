"""Converts MotionBenchMaker's Panda problem sets, as VAMP ships them
(`resources/panda/problems.tar.bz2` of KavrakiLab/vamp: `<set>_panda/sceneNNNN.yaml`, MoveIt
planning scenes, and `requestNNNN.yaml`, MoveIt motion-plan requests), into one JSON file of
pgvl-panda problems: per set, each problem's start and goal joint angles and its obstacles in
`pgvl_panda::Obstacle`'s format (boxes and cylinders with their poses).

    pip install pyyaml
    python3 scripts/mbm_to_json.py DIR/problems OUT.json
    python3 scripts/mbm_to_json.py DIR/problems OUT.json --plan-files FOLDER

With `--plan-files FOLDER`, each set is also written as `FOLDER/<set>.json` in `pgvl plan`'s
Panda format (VAMP's joint limits, the fingers 0.065 m from the middle as its URDF holds them).
"""

import json
import os
import sys

import yaml


def obstacles(scene):
    out = []
    for obj in scene["world"]["collision_objects"]:
        for prim, pose in zip(obj["primitives"], obj["primitive_poses"]):
            centre = [float(v) for v in pose["position"]]
            orientation = [float(v) for v in pose["orientation"]]
            d = [float(v) for v in prim["dimensions"]]
            if prim["type"] == "box":
                out.append({"type": "cuboid", "centre": centre, "half_extents": [v / 2 for v in d], "orientation": orientation})
            elif prim["type"] == "cylinder":
                # MoveIt's cylinder: [height, radius].
                out.append({"type": "cylinder", "centre": centre, "radius": d[1], "half_length": d[0] / 2, "orientation": orientation})
            elif prim["type"] == "sphere":
                out.append({"type": "sphere", "centre": centre, "radius": d[0]})
            else:
                raise ValueError(f"{obj['id']}: primitive type {prim['type']!r}")
    return out


# VAMP's Panda joint limits (`pgvl_panda::kinematics::VAMP_LIMITS`).
VAMP_LIMITS = [
    [-2.9671, 2.9671],
    [-1.8326, 1.8326],
    [-2.9671, 2.9671],
    [-3.1416, 0.0873],
    [-2.9671, 2.9671],
    [-0.0873, 3.8223],
    [-2.9671, 2.9671],
]


def main():
    src, dst = sys.argv[1:3]
    plan_files = sys.argv[sys.argv.index("--plan-files") + 1] if "--plan-files" in sys.argv else None
    sets = {}
    for name in sorted(os.listdir(src)):
        folder = os.path.join(src, name)
        problems = []
        for f in sorted(os.listdir(folder)):
            if not f.startswith("request"):
                continue
            k = f[len("request"):-len(".yaml")]
            with open(os.path.join(folder, f)) as fh:
                request = yaml.safe_load(fh)
            with open(os.path.join(folder, f"scene{k}.yaml")) as fh:
                scene = yaml.safe_load(fh)
            js = request["start_state"]["joint_state"]
            start = [float(v) for n, v in zip(js["name"], js["position"]) if n.startswith("panda_joint")]
            goal = [float(c["position"]) for c in request["goal_constraints"][0]["joint_constraints"]]
            problems.append({"id": int(k), "start": start[:7], "goal": goal[:7], "obstacles": obstacles(scene)})
        sets[name.removesuffix("_panda")] = problems
    with open(dst, "w") as fh:
        json.dump({"source": "MotionBenchMaker via KavrakiLab/vamp resources/panda/problems.tar.bz2", "sets": sets}, fh)
    if plan_files:
        os.makedirs(plan_files, exist_ok=True)
        for name, problems in sets.items():
            plan = {"robot": "panda", "motion_resolution": 1 / 32, "joint_limits": VAMP_LIMITS,
                    "finger_opening": 0.065, "problems": problems}
            with open(os.path.join(plan_files, f"{name}.json"), "w") as fh:
                json.dump(plan, fh)


if __name__ == "__main__":
    main()
