"""Tabulates where the Panda's wrist collides with itself: link 5 against link 7, the hand and the
closed fingers, whose relative poses depend on joints 6 and 7 alone, as a bit table over a grid
of (q6, q7), for pgvl-panda's checker.

    pip install trimesh python-fcl pybullet numpy
    python3 scripts/panda_wrist.py crates/pgvl-panda/src/spheres/wrist.bin

A grid node is marked when FCL finds the triangle meshes (pybullet_data's Panda, placed by
PyBullet's forward kinematics) closer than `MARGIN`: within half a step of a node in each joint
no mesh point moves farther than that (every point of these links lies within 0.3 m of joint 6's
axis and 0.2 m of joint 7's), so a configuration whose nearest node is not marked is free at
mesh level. Rows are q6, columns q7, bits little-endian within each byte, row after row.
"""

import os
import sys

import fcl
import numpy as np
import pybullet as p
import pybullet_data
import trimesh

LO6, HI6 = -0.0873, 3.8223
LO7, HI7 = -2.9671, 2.9671
STEP = 0.01
MARGIN = 0.25 * STEP
LINKS = {"panda_link7": "link7", "panda_hand": "hand", "panda_leftfinger": "finger", "panda_rightfinger": "finger"}


def bvh(name):
    folder = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
    m = trimesh.load(os.path.join(folder, name + ".obj"), force="mesh", process=False)
    b = fcl.BVHModel()
    b.beginModel(len(m.vertices), len(m.faces))
    b.addSubModel(np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=int))
    b.endModel()
    return b


def main():
    out = sys.argv[1]
    p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath())
    robot = p.loadURDF("franka_panda/panda.urdf", useFixedBase=True)
    index = {p.getJointInfo(robot, j)[12].decode(): j for j in range(p.getNumJoints(robot))}
    link5 = bvh("link5")
    others = {k: bvh(v) for k, v in LINKS.items()}
    flip = np.diag([-1.0, -1.0, 1.0])
    n6 = int(round((HI6 - LO6) / STEP)) + 1
    n7 = int(round((HI7 - LO7) / STEP)) + 1
    bits = np.zeros((n6, n7), dtype=bool)
    request = fcl.DistanceRequest()
    for i in range(n6):
        for j in range(n7):
            q = [0.0, 0.0, 0.0, -1.5, 0.0, LO6 + i * STEP, LO7 + j * STEP]
            for k in range(7):
                p.resetJointState(robot, k, q[k])
            for k in (9, 10):
                p.resetJointState(robot, k, 0.0)

            def placed(model, link, turn=False):
                s = p.getLinkState(robot, index[link], computeForwardKinematics=True)
                rot = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
                if turn:
                    rot = rot @ flip
                return fcl.CollisionObject(model, fcl.Transform(rot, np.array(s[4])))

            a = placed(link5, "panda_link5")
            for link, model in others.items():
                b = placed(model, link, link == "panda_rightfinger")
                if fcl.distance(a, b, request, fcl.DistanceResult()) < MARGIN:
                    bits[i, j] = True
                    break
        print(f"row {i + 1} of {n6}", file=sys.stderr)
    with open(out, "wb") as f:
        f.write(np.packbits(bits.ravel(), bitorder="little").tobytes())
    print(f"{n6} x {n7} nodes, {bits.mean() * 100:.1f} % marked", file=sys.stderr)


if __name__ == "__main__":
    main()
