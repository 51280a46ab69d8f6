"""Measurements of the Panda's collision meshes behind docs/panda.md (FCL on pybullet_data's
meshes through tests/python/panda_pybullet.py).

    python3 scripts/panda_mesh_report.py vamp-coverage panda_spherized.urdf
        How far each link's mesh sticks out of VAMP's spheres (KavrakiLab/vamp,
        resources/panda/panda_spherized.urdf): the largest and the 99th-percentile distance of a
        surface sample outside every sphere of its link, and the share outside.
    python3 scripts/panda_mesh_report.py wrist-gap [N]
        Percentiles of the mesh distance between link 5 and link 7, and link 5 and the hand, over
        N configurations uniform within the joint limits (default 300), and how far the meshes of
        link 7, the hand and the fingers reach from joint 6's and joint 7's axes.
    python3 scripts/panda_mesh_report.py mbm MBM.json OPENING
        Per set of scripts/mbm_to_json.py's file, the starts and goals whose meshes touch an
        obstacle, with each finger OPENING metres from the middle.
    python3 scripts/panda_mesh_report.py paths MBM.json PLANS.json [OPENING]
        Every path of PLANS.json (the output of pgvl-panda's `mbm_plan` example, or of
        bench/vamp/mbm_vamp.py), each motion between its waypoints cut into states at most 1/32
        rad apart (the planners' resolution), checked at mesh level against its problem's
        obstacles and for self-collision (the 21 pairs), the fingers OPENING apart (default
        0.065 m): per set, the paths, those with a state in collision, and the deepest
        penetration into an obstacle along them (FCL's contact estimate).
"""

import json
import os
import random
import sys
import xml.etree.ElementTree as ET

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "python"))
import panda_pybullet as pp  # noqa: E402

LIMITS = [(-2.8973, 2.8973), (-1.7628, 1.7628), (-2.8973, 2.8973), (-3.0718, -0.0698), (-2.8973, 2.8973),
          (-0.0175, 3.7525), (-2.8973, 2.8973)]


def vamp_coverage(urdf):
    import pybullet_data
    import trimesh

    spheres = {}
    for link in ET.parse(urdf).getroot().findall("link"):
        for c in link.findall("collision"):
            g = c.find("geometry/sphere")
            if g is not None:
                xyz = [float(v) for v in c.find("origin").get("xyz").split()]
                spheres.setdefault(link.get("name"), []).append(xyz + [float(g.get("radius"))])
    folder = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
    for link, name in pp.MESH_LINKS.items():
        mesh = trimesh.load(os.path.join(folder, name + ".obj"), force="mesh", process=False)
        points = np.vstack([mesh.vertices, trimesh.sample.sample_surface(mesh, 20000, seed=1)[0]])
        if link == "panda_rightfinger":
            points = points * np.array([-1.0, -1.0, 1.0])
        s = np.array(spheres[link])
        out = (np.linalg.norm(points[:, None, :3] - s[None, :, :3], axis=2) - s[None, :, 3]).min(axis=1)
        print(f"{link:18s} {len(s):2d} spheres: outside by up to {out.max():.4f} m "
              f"(99th percentile {np.percentile(out, 99):.4f}), {np.mean(out > 0) * 100:.1f} % of samples outside")


def wrist_gap(n):
    import fcl

    import pybullet_data
    import trimesh

    folder = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
    verts = {
        link: trimesh.load(os.path.join(folder, pp.MESH_LINKS[link] + ".obj"), force="mesh", process=False).vertices
        for link in ("panda_link7", "panda_hand", "panda_leftfinger", "panda_rightfinger")
    }
    m = pp.Meshes()
    random.seed(3)
    gaps = {"panda_link7": [], "panda_hand": []}
    reach = [0.0, 0.0]

    def pose(link):
        pos, orn = pp.link_pose(m.robot, m.index[link])
        return np.array(pp.p.getMatrixFromQuaternion(orn)).reshape(3, 3), np.array(pos)

    for _ in range(n):
        pp.set_config(m.robot, [random.uniform(a, b) for a, b in LIMITS])
        for k, axis_link in enumerate(("panda_link6", "panda_link7")):
            ra, pa = pose(axis_link)
            for link, v in verts.items():
                r, pos = pose(link)
                if link == "panda_rightfinger":
                    r = r @ np.diag([-1.0, -1.0, 1.0])
                local = (v @ r.T + pos - pa) @ ra
                reach[k] = max(reach[k], float(np.hypot(local[:, 0], local[:, 1]).max()))
        objects = {}
        for link in ("panda_link5", "panda_link7", "panda_hand"):
            pos, orn = pp.link_pose(m.robot, m.index[link])
            rot = np.array(pp.p.getMatrixFromQuaternion(orn)).reshape(3, 3)
            objects[link] = fcl.CollisionObject(m.models[link], fcl.Transform(rot, np.array(pos)))
        for link in gaps:
            gaps[link].append(fcl.distance(objects["panda_link5"], objects[link], fcl.DistanceRequest(), fcl.DistanceResult()))
    for link, d in gaps.items():
        q = np.percentile(d, [0, 10, 25, 50, 75, 100])
        print(f"link 5 to {link}: distance percentiles 0/10/25/50/75/100: " + " ".join(f"{v:.4f}" for v in q))
    print(f"link 7, the hand and the fingers reach {reach[0]:.4f} m from joint 6's axis, {reach[1]:.4f} m from joint 7's")


def mbm(path, opening):
    data = json.load(open(path))
    for name, problems in data["sets"].items():
        out = pp.problems({"problems": problems, "opening": opening})["touches"]
        print(f"{name}: {len(problems)} problems, starts touching an obstacle {sum(r[0] for r in out)}, "
              f"goals {sum(r[2] for r in out)}")


SELF_PAIRS = [
    ("panda_link0", "panda_link5"), ("panda_link0", "panda_link6"), ("panda_link0", "panda_link7"),
    ("panda_link0", "panda_hand"), ("panda_link0", "panda_leftfinger"), ("panda_link0", "panda_rightfinger"),
    ("panda_link1", "panda_link5"), ("panda_link1", "panda_link6"), ("panda_link1", "panda_link7"),
    ("panda_link1", "panda_hand"), ("panda_link1", "panda_leftfinger"), ("panda_link1", "panda_rightfinger"),
    ("panda_link2", "panda_link5"), ("panda_link2", "panda_link7"), ("panda_link2", "panda_hand"),
    ("panda_link2", "panda_leftfinger"), ("panda_link2", "panda_rightfinger"), ("panda_link5", "panda_link7"),
    ("panda_link5", "panda_hand"), ("panda_link5", "panda_leftfinger"), ("panda_link5", "panda_rightfinger"),
]


def paths(mbm_path, plans_path, opening):
    problems = json.load(open(mbm_path))["sets"]
    plans = json.load(open(plans_path))["sets"]
    m = pp.Meshes()
    for name, rows in plans.items():
        by_id = {p["id"]: p for p in problems[name]}
        checked = states = 0
        deepest = 0.0
        bad = {"obstacle": 0, "itself": 0, "either": 0}
        for row in rows:
            if not row.get("solved") or not row.get("path"):
                continue
            obstacles = m.obstacles(by_id[row["id"]]["obstacles"])
            path = np.array(row["path"], dtype=float)
            hit = {"obstacle": False, "itself": False}
            depth = 0.0
            for a, b in zip(path[:-1], path[1:]):
                n = max(1, int(np.ceil(np.linalg.norm(b - a) * 32.0)))
                for t in np.arange(n + 1) / n:
                    states += 1
                    q = list(a + t * (b - a))
                    h, own = m.check(q, obstacles, SELF_PAIRS, opening)
                    hit["obstacle"] |= h
                    hit["itself"] |= any(own)
                    if h:
                        depth = max(depth, pp.deepest(m, q, obstacles, opening))
            deepest = max(deepest, depth)
            checked += 1
            for k in ("obstacle", "itself"):
                bad[k] += int(hit[k])
            bad["either"] += int(any(hit.values()))
            if any(hit.values()):
                what = " and ".join(k for k, v in hit.items() if v)
                print(f"  {name} problem {row['id']}: a state of its path touches {what} at mesh level"
                      f" (deepest into an obstacle {depth * 1000:.1f} mm)")
        print(f"{name}: {checked} paths ({states} states) checked at mesh level, {bad['either']} with a state "
              f"in collision ({bad['obstacle']} touching an obstacle, {bad['itself']} the arm itself; deepest into an "
              f"obstacle {deepest * 1000:.1f} mm)")


def main():
    mode = sys.argv[1]
    if mode == "vamp-coverage":
        vamp_coverage(sys.argv[2])
    elif mode == "wrist-gap":
        wrist_gap(int(sys.argv[2]) if len(sys.argv) > 2 else 300)
    elif mode == "mbm":
        mbm(sys.argv[2], float(sys.argv[3]))
    elif mode == "paths":
        paths(sys.argv[2], sys.argv[3], float(sys.argv[4]) if len(sys.argv) > 4 else 0.065)
    else:
        raise SystemExit(__doc__)


if __name__ == "__main__":
    main()
