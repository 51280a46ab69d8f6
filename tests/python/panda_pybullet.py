"""The Panda of pybullet_data, as an independent check of pgvl-panda's geometry: PyBullet's
forward kinematics, and exact collision checks of the URDF's triangle meshes by FCL (through
trimesh and python-fcl, as MoveIt checks them).

    python3 panda_pybullet.py fk IN.json OUT.json
        IN: {"configs": [[q1..q7], ...], "links": [urdf link name, ...]}
        OUT: {"frames": [[[x, y, z, qx, qy, qz, qw] per link] per config]}, the links' URDF
        frames from pybullet's forward kinematics, each finger "opening" (optional, metres) from
        the middle; the other modes take "opening" too.

    python3 panda_pybullet.py meshes IN.json OUT.json
        IN: {"configs": [...], "obstacles": [{"type": "cuboid"|"cylinder"|"sphere", ...}],
             "self_pairs": [[link name, link name], ...]}
        OUT: {"obstacle": [whether a link's triangle mesh touches an obstacle, per config],
              "self_pairs": [[whether the pair's meshes touch, per pair] per config]}: FCL on
        the collision meshes placed by PyBullet's forward kinematics.

    python3 panda_pybullet.py rays IN.json OUT.json
        IN: {"config": [q1..q7], "opening": o, "obstacles": [...], "rays": [[from x, y, z, to x, y, z], ...]}
        OUT: {"hits": [[what, x, y, z] per ray]}: PyBullet's own ray casts (rayTestBatch)
        against the robot (its URDF's collision shapes) and the obstacles as PyBullet shapes;
        `what` is -1 for no hit, -2 for the robot, else the obstacle's index.

    python3 panda_pybullet.py problems IN.json OUT.json
        IN: {"problems": [{"start", "goal", "obstacles"}, ...], "self_pairs": [...]}
        OUT: {"touches": [[start touches an obstacle, start touches itself, the same for the
              goal] per problem]}, at mesh level as `meshes`.
"""

import json
import os
import sys

import pybullet as p
import pybullet_data


_LOADED = None


def load():
    """The robot and its links' indices by name (`-1`: the base), loaded once per process."""
    global _LOADED
    if _LOADED is not None:
        return _LOADED
    p.connect(p.DIRECT)
    p.setAdditionalSearchPath(pybullet_data.getDataPath())
    robot = p.loadURDF("franka_panda/panda.urdf", useFixedBase=True)
    index = {}
    for j in range(p.getNumJoints(robot)):
        info = p.getJointInfo(robot, j)
        index[info[12].decode()] = j
    index["panda_link0"] = -1
    _LOADED = robot, index
    return _LOADED


def set_config(robot, q, opening=0.0):
    for j in range(7):
        p.resetJointState(robot, j, q[j])
    # Each finger `opening` from the middle (0: closed).
    for j in (9, 10):
        p.resetJointState(robot, j, opening)


def link_pose(robot, j):
    """Link `j`'s URDF frame (`-1`: the base) as position and quaternion `(x, y, z, w)`."""
    if j < 0:
        # PyBullet places the base by its inertial frame (0.05 m above panda_link0's frame in
        # this URDF): back to the link's own frame.
        pos, orn = p.getBasePositionAndOrientation(robot)
        local_pos, local_orn = p.getDynamicsInfo(robot, -1)[3:5]
        return p.multiplyTransforms(pos, orn, *p.invertTransform(local_pos, local_orn))
    s = p.getLinkState(robot, j, computeForwardKinematics=True)
    return s[4], s[5]


def fk(data):
    robot, index = load()
    out = []
    for q in data["configs"]:
        set_config(robot, q, data.get("opening", 0.0))
        frames = []
        for name in data["links"]:
            pos, orn = link_pose(robot, index[name])
            frames.append(list(pos) + list(orn))
        out.append(frames)
    return {"frames": out}


MESH_LINKS = {
    "panda_link0": "link0", "panda_link1": "link1", "panda_link2": "link2", "panda_link3": "link3",
    "panda_link4": "link4", "panda_link5": "link5", "panda_link6": "link6", "panda_link7": "link7",
    "panda_hand": "hand", "panda_leftfinger": "finger", "panda_rightfinger": "finger",
}


class Meshes:
    """The Panda's collision meshes as FCL objects, placed by PyBullet's forward kinematics."""

    def __init__(self):
        import fcl
        import numpy as np
        import trimesh

        self.fcl, self.np = fcl, np
        self.robot, self.index = load()
        folder = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
        self.models = {}
        for link, name in MESH_LINKS.items():
            m = trimesh.load(os.path.join(folder, name + ".obj"), force="mesh", process=False)
            bvh = fcl.BVHModel()
            bvh.beginModel(len(m.vertices), len(m.faces))
            bvh.addSubModel(np.asarray(m.vertices, dtype=float), np.asarray(m.faces, dtype=int))
            bvh.endModel()
            self.models[link] = bvh
        self.request = fcl.CollisionRequest()

    def obstacles(self, obstacles):
        fcl, np = self.fcl, self.np
        out = []
        for o in obstacles:
            if o["type"] == "cuboid":
                g = fcl.Box(*[2 * h for h in o["half_extents"]])
            elif o["type"] == "cylinder":
                g = fcl.Cylinder(o["radius"], 2 * o["half_length"])
            else:
                g = fcl.Sphere(o["radius"])
            x, y, z, w = o.get("orientation", [0, 0, 0, 1])
            out.append(fcl.CollisionObject(g, fcl.Transform(np.array([w, x, y, z]), np.array(o["centre"]))))
        return out

    def check(self, q, obstacles, pairs, opening=0.0):
        """(whether a link touches an obstacle, [whether each pair touches]) at `q`."""
        fcl, np = self.fcl, self.np
        set_config(self.robot, q, opening)
        objects = {}
        for link in MESH_LINKS:
            pos, orn = link_pose(self.robot, self.index[link])
            rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
            if link == "panda_rightfinger":
                # The URDF turns the right finger's collision mesh half a turn about z.
                rot = rot @ np.diag([-1.0, -1.0, 1.0])
            objects[link] = fcl.CollisionObject(self.models[link], fcl.Transform(rot, np.array(pos)))

        def touches(a, b):
            return fcl.collide(a, b, self.request, fcl.CollisionResult()) > 0

        hit = any(touches(objects[link], o) for link in MESH_LINKS for o in obstacles)
        return hit, [touches(objects[a], objects[b]) for a, b in pairs]


def deepest(m, q, obstacles, opening=0.0):
    """The deepest penetration (metres; 0 when none) of a link's mesh into an obstacle at `q`,
    as FCL's contacts estimate it."""
    fcl, np = m.fcl, m.np
    set_config(m.robot, q, opening)
    request = fcl.CollisionRequest(num_max_contacts=32, enable_contact=True)
    worst = 0.0
    for link in MESH_LINKS:
        pos, orn = link_pose(m.robot, m.index[link])
        rot = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)
        if link == "panda_rightfinger":
            rot = rot @ np.diag([-1.0, -1.0, 1.0])
        body = fcl.CollisionObject(m.models[link], fcl.Transform(rot, np.array(pos)))
        for o in obstacles:
            result = fcl.CollisionResult()
            if fcl.collide(body, o, request, result):
                worst = max([worst] + [c.penetration_depth for c in result.contacts])
    return worst


def meshes(data):
    m = Meshes()
    obstacles = m.obstacles(data.get("obstacles", []))
    pairs = data.get("self_pairs", [])
    hit, per_pair = [], []
    for q in data["configs"]:
        h, own = m.check(q, obstacles, pairs, data.get("opening", 0.0))
        hit.append(h)
        per_pair.append(own)
    return {"obstacle": hit, "self_pairs": per_pair}


def problems(data):
    m = Meshes()
    pairs = data.get("self_pairs", [])
    out = []
    for problem in data["problems"]:
        obstacles = m.obstacles(problem["obstacles"])
        row = []
        for q in (problem["start"], problem["goal"]):
            h, own = m.check(q, obstacles, pairs, data.get("opening", 0.0))
            row += [h, any(own)]
        out.append(row)
    return {"touches": out}


def rays(data):
    robot, _ = load()
    set_config(robot, data["config"], data.get("opening", 0.0))
    bodies = {}
    for i, o in enumerate(data["obstacles"]):
        if o["type"] == "cuboid":
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=o["half_extents"])
        elif o["type"] == "cylinder":
            shape = p.createCollisionShape(p.GEOM_CYLINDER, radius=o["radius"], height=2 * o["half_length"])
        else:
            shape = p.createCollisionShape(p.GEOM_SPHERE, radius=o["radius"])
        body = p.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, basePosition=o["centre"],
                                 baseOrientation=o.get("orientation", [0, 0, 0, 1]))
        bodies[body] = i
    out = []
    batch = data["rays"]
    for k in range(0, len(batch), 1000):
        chunk = batch[k:k + 1000]
        for hit in p.rayTestBatch([r[:3] for r in chunk], [r[3:] for r in chunk]):
            uid = hit[0]
            what = -1 if uid < 0 else (-2 if uid == robot else bodies[uid])
            out.append([what] + list(hit[3]))
    for body in bodies:
        p.removeBody(body)
    return {"hits": out}


def main():
    mode, src, dst = sys.argv[1:4]
    with open(src) as f:
        data = json.load(f)
    out = {"fk": fk, "meshes": meshes, "problems": problems, "rays": rays}[mode](data)
    with open(dst, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
