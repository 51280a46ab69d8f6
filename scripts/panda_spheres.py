"""Fits the sphere tree of pgvl-panda's collision model to the Panda's collision meshes, so that
the model is conservative (every point of each link's triangle mesh lies inside one of its fine
spheres) and tight (no fine sphere reaches more than its link's tolerance beyond the mesh).

    pip install trimesh pybullet numpy scipy
    python3 scripts/panda_spheres.py > crates/pgvl-panda/src/spheres/table.rs
    cargo fmt -p pgvl-panda

For each link the mesh of `pybullet_data/franka_panda/meshes/collision` (the right finger's
turned half a turn about z, as the URDF places it) is sampled on a square lattice on every
triangle and along its sides, half the link's tolerance `TOL` apart; `gap`, the largest distance
from a point of the surface to the nearest sample, is measured with a dense random probe of the
surface and grown by a tenth. Candidate centres lie a depth `d` below a sample along its inward
normal, at several depths, kept where they are inside the solid (a ray test) and no nearer
another face than `d` allows. A candidate's radius is its distance `t` to the solid's surface
plus `TOL`, so that no point of the sphere is farther than `TOL` outside the solid (a ray from
the centre leaves the solid at least `t` out). The solid is the mesh, closed for every link but
link 6, whose spheres are held within its convex hull instead. A candidate covers the samples
within its radius less `gap`, and then the surface about them too. A lazy greedy cover picks,
again and again, the candidate that covers the most samples not yet covered, until every sample
is: the fine spheres. They are then grouped (k-means on their centres, a fixed number per group)
under coarse spheres that enclose every sphere of their group, the coarse ones under mid spheres
the same way, and each link's mid spheres under one sphere for the link; each enclosing sphere's
centre is moved (Nelder-Mead) to where its radius is least. Deterministic: fixed seeds.

A surface covered this way is enough for collision: two closed surfaces that intersect cross
each other, and the crossing points are covered by spheres of both.
"""

import heapq
import os
import sys

import numpy as np
import pybullet_data
import trimesh
from scipy.optimize import minimize
from scipy.spatial import cKDTree

# (link, mesh, tolerance in metres): tight where the arm works close to objects.
LINKS = [
    ("Link0", "link0", 0.006), ("Link1", "link1", 0.006), ("Link2", "link2", 0.006),
    ("Link3", "link3", 0.005), ("Link4", "link4", 0.004), ("Link5", "link5", 0.002),
    ("Link6", "link6", 0.002), ("Link7", "link7", 0.002), ("Hand", "hand", 0.002),
    ("LeftFinger", "finger", 0.002), ("RightFinger", "finger", 0.002),
]
# Samples' spacing as a share of the link's tolerance, and random probes of the gaps between them.
STEP = 0.5
PROBES = 400_000
DEPTHS = [0.0015, 0.003, 0.005, 0.008, 0.012, 0.017, 0.023, 0.03, 0.04, 0.055]
CANDIDATE_SAMPLES = 2500
GROUP = 16
MID = 6


def surface_samples(mesh, step):
    """Points on every triangle: a square lattice `step` apart in the triangle's plane (aligned
    with its longest side) clipped to the triangle, and points at most `step` apart along its
    sides, with the triangle's normal."""
    points, normals = [], []
    for tri, n in zip(mesh.triangles, mesh.face_normals):
        sides = [tri[(i + 1) % 3] - tri[i] for i in range(3)]
        longest = int(np.argmax([np.linalg.norm(e) for e in sides]))
        o = tri[longest]
        u = sides[longest] / np.linalg.norm(sides[longest])
        v = np.cross(n, u)
        local = (tri - o) @ np.stack([u, v]).T
        lo, hi = local.min(axis=0), local.max(axis=0)
        gu = np.arange(lo[0], hi[0] + step, step)
        gv = np.arange(lo[1], hi[1] + step, step)
        g = np.stack(np.meshgrid(gu, gv, indexing="ij"), axis=-1).reshape(-1, 2)
        # Inside the triangle: the same side of all three edges.
        a, b, c = local
        def side(p, q, r):
            return (q[0] - p[0]) * (r[:, 1] - p[1]) - (q[1] - p[1]) * (r[:, 0] - p[0])
        s1, s2, s3 = side(a, b, g), side(b, c, g), side(c, a, g)
        inside = ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))
        p = [o + g[inside, :1] * u + g[inside, 1:] * v]
        for i, e in enumerate(sides):
            k = max(1, int(np.ceil(np.linalg.norm(e) / step)))
            p.append(tri[i] + np.linspace(0.0, 1.0, k + 1)[:, None] * e)
        p = np.vstack(p)
        points.append(p)
        normals.append(np.repeat(n[None], len(p), axis=0))
    points, normals = np.vstack(points), np.vstack(normals)
    # Shared sides and corners give the same point more than once.
    _, first = np.unique(np.round(points, 7), axis=0, return_index=True)
    first.sort()
    return points[first], normals[first]


def measured_gap(mesh, tree, seed):
    """The largest distance from a dense random sample of the surface to the nearest sample."""
    probe, _ = trimesh.sample.sample_surface(mesh, PROBES, seed=seed)
    return float(tree.query(np.vstack([probe, mesh.vertices]))[0].max())


def fine_cover(mesh, tol, seed):
    points, normals = surface_samples(mesh, STEP * tol)
    tree = cKDTree(points)
    # Grown by a tenth: the probes find the largest gap to within that.
    gap = 1.1 * measured_gap(mesh, tree, seed)
    assert gap < 0.8 * tol, (gap, tol)
    # The solid a sphere may not leave by more than `tol`: the mesh where it is closed, its
    # convex hull (which holds it) where it is not.
    solid = mesh if mesh.is_watertight else mesh.convex_hull
    query = trimesh.proximity.ProximityQuery(solid)
    pick = np.linspace(0, len(points) - 1, min(CANDIDATE_SAMPLES, len(points))).astype(int)
    centres = np.vstack([points[pick] - normals[pick] * d for d in DEPTHS])
    depth = np.concatenate([np.full(len(pick), d) for d in DEPTHS])
    _, t, _ = query.on_surface(centres)
    # A centre that came out nearer another face than `depth` allows has crossed the mesh.
    keep = (t >= 0.6 * depth) & (query.signed_distance(centres) > 0)  # trimesh: positive inside
    centres, t = centres[keep], t[keep]
    radii = t + tol
    covers = []
    for k in range(0, len(centres), 2000):
        covers += [np.asarray(c, dtype=np.int32) for c in tree.query_ball_point(centres[k:k + 2000], radii[k:k + 2000] - gap)]
    # Samples no candidate reaches (at sharp edges): a sphere of radius `tol` on each, in turn.
    left = np.ones(len(points), dtype=bool)
    heap = [(-len(c), k) for k, c in enumerate(covers)]
    heapq.heapify(heap)
    chosen = []
    while heap:
        neg, k = heapq.heappop(heap)
        gain = int(left[covers[k]].sum())
        if gain == 0:
            continue
        if gain < -neg and heap and gain < -heap[0][0]:
            heapq.heappush(heap, (-gain, k))
            continue
        chosen.append((centres[k], radii[k]))
        left[covers[k]] = False
    for j in np.flatnonzero(left):
        if left[j]:
            c = points[j]
            chosen.append((c, tol))
            left[tree.query_ball_point(c, tol - gap)] = False
    return chosen, len(points), gap


def kmeans(x, k, seed):
    """Lloyd's k-means from a fixed farthest-point start."""
    rng = np.random.default_rng(seed)
    start = [int(rng.integers(len(x)))]
    for _ in range(1, k):
        d = np.min(np.linalg.norm(x[:, None] - x[start][None], axis=2), axis=1)
        start.append(int(np.argmax(d)))
    c = x[start].copy()
    for _ in range(50):
        label = np.argmin(np.linalg.norm(x[:, None] - c[None], axis=2), axis=1)
        new = np.array([x[label == i].mean(axis=0) if np.any(label == i) else c[i] for i in range(k)])
        if np.allclose(new, c):
            break
        c = new
    return label


def enclosing(centres, radii):
    """A small sphere enclosing every sphere given: its centre moved from their centroid by
    Nelder-Mead to where the farthest reach is least."""
    def reach(c):
        return float(np.max(np.linalg.norm(centres - c, axis=1) + radii))

    start = centres.mean(axis=0)
    best = minimize(reach, start, method="Nelder-Mead", options={"xatol": 1e-7, "fatol": 1e-8, "maxiter": 4000})
    c = best.x if reach(best.x) < reach(start) else start
    return c, reach(c)


def main():
    folder = os.path.join(pybullet_data.getDataPath(), "franka_panda", "meshes", "collision")
    links, mids, coarse, fine = [], [], [], []
    for k, (link, name, tol) in enumerate(LINKS):
        mesh = trimesh.load(os.path.join(folder, name + ".obj"), force="mesh")
        # The files' triangles share no vertices (each has its own normals): merged, every mesh
        # but link 6's is closed, its normals pointing out.
        mesh.merge_vertices(merge_tex=True, merge_norm=True)
        mesh.fix_normals()
        if link == "RightFinger":
            mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi, [0, 0, 1]))
        spheres, samples, gap = fine_cover(mesh, tol, seed=k)
        c = np.array([s[0] for s in spheres])
        r = np.array([s[1] for s in spheres])
        # Fine spheres in groups under coarse ones, coarse ones in groups under mid ones.
        n_coarse = max(1, int(np.ceil(len(spheres) / GROUP)))
        label = kmeans(c, n_coarse, seed=k) if n_coarse > 1 else np.zeros(len(c), dtype=int)
        groups = [np.flatnonzero(label == g) for g in range(n_coarse)]
        groups = [g for g in groups if len(g)]
        gc = np.array([c[g].mean(axis=0) for g in groups])
        n_mid = max(1, min(len(groups), int(np.ceil(len(groups) / MID))))
        mid_label = kmeans(gc, n_mid, seed=k) if n_mid > 1 else np.zeros(len(groups), dtype=int)
        first_mid = len(mids)
        for mg in range(n_mid):
            members = [groups[i] for i in np.flatnonzero(mid_label == mg)]
            if not members:
                continue
            first_coarse = len(coarse)
            for g in members:
                cc, cr = enclosing(c[g], r[g])
                coarse.append((link, cc, cr, len(fine), len(fine) + len(g)))
                fine.extend((link, c[m], r[m]) for m in g)
            mc, mr = enclosing(np.array([x[1] for x in coarse[first_coarse:]]),
                               np.array([x[2] for x in coarse[first_coarse:]]))
            mids.append((link, mc, mr, first_coarse, len(coarse)))
        lc, lr = enclosing(np.array([x[1] for x in mids[first_mid:]]), np.array([x[2] for x in mids[first_mid:]]))
        links.append((link, lc, lr, first_mid, len(mids), tol, samples, gap))
        print(f"{link}: {len(spheres)} fine spheres in {len(groups)} coarse groups under {len(mids) - first_mid} "
              f"({samples} samples, gap {gap * 1000:.2f} mm, tolerance {tol * 1000:.1f} mm)", file=sys.stderr)

    def sphere(link, c, r, pad):
        # Grown by `pad`, so that the printed sphere holds the fitted one (and a printed parent
        # its printed children) whatever the rounding to 1e-6.
        return f"Sphere {{ link: Link::{link}, centre: [{c[0]:.6f}, {c[1]:.6f}, {c[2]:.6f}], radius: {r + pad:.6f} }}"

    out = [
        "//! The sphere tree of the collision model, link by link: generated by",
        "//! `scripts/panda_spheres.py` from the collision meshes of pybullet_data's Panda (do not",
        "//! edit by hand).",
        "",
        "use crate::kinematics::Link;",
        "use crate::spheres::{Node, Sphere};",
        "",
        "/// Fine spheres in the model.",
        f"pub const FINE_COUNT: usize = {len(fine)};",
        "",
        "/// Mid spheres in the model.",
        f"pub const MID_COUNT: usize = {len(mids)};",
        "",
        "/// Coarse spheres in the model.",
        f"pub const COARSE_COUNT: usize = {len(coarse)};",
        "",
        "/// Each link's tolerance (metres, in `LINKS`' order): no fine sphere of the link reaches",
        "/// farther than this outside its mesh.",
        "pub const TOLERANCE: [f64; 11] = [" + ", ".join(f"{x[5]}" for x in links) + "];",
        "",
        "/// One sphere per link of `LINKS`, enclosing its mid spheres, which are `children`.",
        "pub static LINK_NODES: [Node; 11] = [",
    ]
    for link, c, r, a, b, *_ in links:
        out.append(f"    Node {{ sphere: {sphere(link, c, r, 1e-5)}, children: {a}..{b} }},")
    out += ["];", "", "/// The mid spheres, link by link, each enclosing a group of coarse spheres (`children`).",
            "pub static MID: [Node; MID_COUNT] = ["]
    for link, c, r, a, b in mids:
        out.append(f"    Node {{ sphere: {sphere(link, c, r, 8e-6)}, children: {a}..{b} }},")
    out += ["];", "", "/// The coarse spheres, link by link, each enclosing a group of fine spheres (`children`).",
            "pub static COARSE: [Node; COARSE_COUNT] = ["]
    for link, c, r, a, b in coarse:
        out.append(f"    Node {{ sphere: {sphere(link, c, r, 6e-6)}, children: {a}..{b} }},")
    out += ["];", "", "/// The fine spheres, link by link in `LINKS`' order: they cover the meshes.", "pub static FINE: [Sphere; FINE_COUNT] = ["]
    for link, c, r in fine:
        out.append(f"    {sphere(link, c, r, 2e-6)},")
    out.append("];")
    print("\n".join(out))


if __name__ == "__main__":
    main()
