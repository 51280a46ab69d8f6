"""Runs VAMP's RRT-Connect on MotionBenchMaker's 700 Panda problems (7 sets x 100) and writes the
per-problem results as JSON, for comparison with pgvl's planner on the same problems.

Build/install VAMP first (bench/vamp/build.sh), then, with that Python:

    python bench/vamp/mbm_vamp.py --vamp-src /tmp/vamp-src --out /tmp/vamp-mbm.json --summary
    python bench/vamp/mbm_vamp.py --summary-only /tmp/vamp-mbm.json        # summarise a result file
    python bench/vamp/mbm_vamp.py --check-against /tmp/mbm.json            # compare problem loading

Problems: loaded the way VAMP's own evaluation (scripts/evaluate_mbm.py) loads them, i.e. from
`resources/panda/problems.pkl` as produced by VAMP's `resources/problem_tar_to_pkl_json.py` from
`resources/panda/problems.tar.bz2` (that script is run here if the pickle is missing; it needs
`pyyaml`, `fire` and `tqdm`), and turned into a collision environment by VAMP's
`vamp.problem_dict_to_vamp` (spheres; cylinders as capsules, except in the `box` set where they
are over-approximated by cuboids; boxes as cuboids).  Problems VAMP marks invalid (start or goal
in collision per VAMP's `validate`) are skipped as evaluate_mbm.py skips them (solved = false,
"valid": false), unless --plan-invalid.

Planner settings: exactly what evaluate_mbm.py uses by default, via
`vamp.configure_robot_and_planner_with_kwargs("panda", "rrtc")`: RRTCSettings() defaults
(dynamic_domain = True, radius = 4, alpha = 1e-4, min_radius = 1, balance = True, tree_ratio = 1,
start_tree_first = True) with range = vamp.constants.ROBOT_RRT_RANGES["panda"] (1.0) and
max_iterations = max_samples = vamp.constants.DEFAULT_ITERATIONS (1,000,000); simplification with
SimplifySettings() defaults (max_iterations = 5, operations = [SHORTCUT, BSPLINE], interpolate = 0);
the Halton sampler (`vamp.panda.halton()`), reset before each problem (so repetitions 2..N continue
its sequence, as evaluate_mbm.py's --trials does), planning towards the problem's one goal (VAMP's
multi-goal entry point with `data["goals"]`, as evaluate_mbm.py calls it).

Timing: `plan_ns` / `simplify_ns` are VAMP's own timing fields (`PlanningResult.nanoseconds` of
the planner and of `simplify`), the numbers evaluate_mbm.py reports.  VAMP starts that clock inside
the C++ planner after it has converted the environment and allocated its sample buffers (for
max_samples = 1e6), so it excludes those and Python overhead; `plan_wall_ns` / `simplify_wall_ns`
are the wall-clock times of the Python calls, for reference.  The planner is single-threaded;
the process can be pinned to one CPU with --cpu.

Output JSON: {"vamp_commit", "vamp_version", "cpu", "simd", "settings", "reps", "sets": {name:
[{"id", "valid", "solved", "solved_reps", "plan_ns", "simplify_ns", "plan_wall_ns",
"simplify_wall_ns", "iterations", "cost", "simplified_cost", "path", "raw_path", "plan_ns_all",
"simplify_ns_all"}]}}.  `id` is the MBM problem number (the NNNN of sceneNNNN.yaml /
requestNNNN.yaml, 1..100), the same as `id` in pgvl's scripts/mbm_to_json.py output.  `plan_ns`
is the median over repetitions of planning time (all repetitions, failed ones included);
`simplify_ns` the median over the solved repetitions (null if none); `solved` is true when every
repetition solved it.  `path` (simplified) and `raw_path` (RRT-Connect's) are from the first
solved repetition, as lists of 7 floats.
"""

import argparse
import json
import os
import pickle
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

SET_ORDER = ["bookshelf_small", "bookshelf_tall", "bookshelf_thin", "box", "cage", "table_pick", "table_under_pick"]


def cpu_model():
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def vamp_commit(src, build_dir):
    if src is not None:
        try:
            return subprocess.run(["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True,
                                  check=True).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            pass
    f = Path(build_dir) / "vamp_commit.txt"  # written by bench/vamp/build.sh
    return f.read_text().strip() if f.exists() else "unknown"


def simd_description(build_dir):
    """Which ISA VAMP was built for: VAMP's SIMD layer on x86_64 is AVX2 (__m256 of 8 float32,
    src/impl/vamp/vector.hh), on aarch64 NEON; plus the -m/-O flags from the build's
    compile_commands.json (VAMP's default VAMP_ARCH is "-march=native -mavx2")."""
    machine = platform.machine()
    isa = {"x86_64": "AVX2 (__m256, 8 x f32)", "AMD64": "AVX2 (__m256, 8 x f32)",
           "aarch64": "NEON (float32x4_t)", "arm64": "NEON (float32x4_t)"}.get(machine, machine)
    flags = ""
    cc = Path(build_dir) / "compile_commands.json"
    if cc.exists():
        try:
            for entry in json.loads(cc.read_text()):
                if entry["file"].endswith("panda.cc"):
                    args = entry.get("command", " ".join(entry.get("arguments", []))).split()
                    seen = []
                    for a in args:
                        if (a.startswith("-m") or a.startswith("-O") or a == "-flto" or a.startswith("-flto=")) \
                                and a not in seen:
                            seen.append(a)
                    flags = " ".join(seen)
                    break
        except (ValueError, KeyError):
            pass
    host = []
    try:
        text = Path("/proc/cpuinfo").read_text()
        host = [f for f in ("avx2", "fma", "avx512f") if f" {f} " in text or f" {f}\n" in text]
    except OSError:
        pass
    s = f"{isa}; compiled with {flags or '(flags unknown: no compile_commands.json)'}"
    if host:
        s += f"; host has {','.join(host)}"
    return s


def load_problems(src, pkl):
    """VAMP's own problem interpretation: the pickle of resources/problem_tar_to_pkl_json.py."""
    if pkl is None:
        if src is None:
            sys.exit("need --vamp-src or --problems")
        pkl = Path(src) / "resources" / "panda" / "problems.pkl"
        if not pkl.exists():
            print(f"{pkl} missing: running VAMP's resources/problem_tar_to_pkl_json.py --robot panda",
                  file=sys.stderr)
            subprocess.run([sys.executable, "problem_tar_to_pkl_json.py", "--robot", "panda"],
                           cwd=Path(src) / "resources", check=True)
    with open(pkl, "rb") as fh:
        return pickle.load(fh), str(pkl)


def median(xs):
    return int(statistics.median(xs)) if xs else None


def path_list(path):
    return [[float(v) for v in row] for row in path.numpy().tolist()]


def run(args):
    if args.cpu is not None:
        os.sched_setaffinity(0, {args.cpu})
    import vamp

    data, pkl = load_problems(args.vamp_src, args.problems)
    robot = data.get("robot", "panda")
    assert robot == "panda", robot
    (vamp_module, planner_func, plan_settings, simp_settings) = \
        vamp.configure_robot_and_planner_with_kwargs("panda", "rrtc")
    sampler = getattr(vamp_module, args.sampler)()

    settings = {
        "planner": "rrtc",
        "sampler": args.sampler,
        "rrtc": {k: getattr(plan_settings, k) for k in
                 ("range", "dynamic_domain", "radius", "alpha", "min_radius", "balance", "tree_ratio",
                  "max_iterations", "max_samples", "start_tree_first")},
        "simplify": {
            "max_iterations": simp_settings.max_iterations,
            "interpolate": simp_settings.interpolate,
            "operations": [str(o).split(".")[-1] for o in simp_settings.operations],
        },
        "problems": pkl,
    }

    sets = [s for s in SET_ORDER if s in data["problems"]] + \
        sorted(s for s in data["problems"] if s not in SET_ORDER)
    if args.sets:
        sets = [s for s in sets if s in args.sets.split(",")]

    out = {
        "vamp_commit": vamp_commit(args.vamp_src, args.build_dir),
        "vamp_version": getattr(vamp, "__version__", None) or _dist_version(),
        "cpu": cpu_model(),
        "simd": simd_description(args.build_dir),
        "python": sys.version.split()[0],
        "pinned_cpu": args.cpu,
        "timing": "plan_ns/simplify_ns: VAMP's PlanningResult.nanoseconds (as evaluate_mbm.py); "
                  "*_wall_ns: Python-side wall clock around the call",
        "settings": settings,
        "reps": args.reps,
        "sets": {},
    }

    for name in sets:
        results = []
        t0 = time.perf_counter()
        for problem in sorted(data["problems"][name], key=lambda p: p["index"]):
            rec = {"id": int(problem["index"]), "valid": bool(problem["valid"])}
            if not problem["valid"] and not args.plan_invalid:
                rec.update(solved=False, solved_reps=0, plan_ns=None, simplify_ns=None, plan_wall_ns=None,
                           simplify_wall_ns=None, iterations=None, cost=None, simplified_cost=None,
                           path=[], raw_path=[], plan_ns_all=[], simplify_ns_all=[])
                results.append(rec)
                continue
            env = vamp.problem_dict_to_vamp(problem)
            sampler.reset()
            sampler.skip(args.skip_rng_iterations)
            plan_ns, simp_ns, plan_wall, simp_wall, iters = [], [], [], [], []
            first = None
            for _ in range(args.reps):
                w0 = time.perf_counter_ns()
                result = planner_func(problem["start"], problem["goals"], env, plan_settings, sampler)
                w1 = time.perf_counter_ns()
                plan_ns.append(int(result.nanoseconds))
                plan_wall.append(w1 - w0)
                iters.append(int(result.iterations))
                if not result.solved:
                    continue
                w0 = time.perf_counter_ns()
                simple = vamp_module.simplify(result.path, env, simp_settings, sampler)
                w1 = time.perf_counter_ns()
                simp_ns.append(int(simple.nanoseconds))
                simp_wall.append(w1 - w0)
                if first is None:
                    first = (result, simple)
            rec.update(
                solved=len(simp_ns) == args.reps,
                solved_reps=len(simp_ns),
                plan_ns=median(plan_ns),
                simplify_ns=median(simp_ns),
                plan_wall_ns=median(plan_wall),
                simplify_wall_ns=median(simp_wall),
                iterations=median(iters),
                cost=float(first[0].path.cost()) if first else None,
                simplified_cost=float(first[1].path.cost()) if first else None,
                path=path_list(first[1].path) if first else [],
                raw_path=path_list(first[0].path) if first else [],
                plan_ns_all=plan_ns,
                simplify_ns_all=simp_ns,
            )
            results.append(rec)
        out["sets"][name] = results
        n_ok = sum(r["solved"] for r in results)
        print(f"{name}: {n_ok}/{len(results)} solved ({time.perf_counter() - t0:.1f} s wall)", file=sys.stderr)

    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "w") as fh:
            json.dump(out, fh)
        print(f"wrote {args.out}", file=sys.stderr)
    return out


def _dist_version():
    try:
        from importlib.metadata import version
        return version("vamp-planner")
    except Exception:
        return None


def percentile(xs, q):
    """Linear interpolation between closest ranks (numpy's / pandas' default)."""
    xs = sorted(xs)
    if not xs:
        return float("nan")
    k = (len(xs) - 1) * q
    lo = int(k)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (k - lo)


def summary(out, file=sys.stdout):
    """Per set: solved / valid / total, and median / p95 (µs) of planning time and of planning +
    simplification time, over the solved problems (as evaluate_mbm.py's statistics are)."""
    print(f"VAMP {out.get('vamp_commit', '?')[:12]}  cpu: {out.get('cpu')}  simd: {out.get('simd')}  "
          f"reps: {out.get('reps')}", file=file)
    hdr = f"{'set':<18} {'solved':>11} {'plan med':>10} {'plan p95':>10} {'+simp med':>10} {'+simp p95':>10}"
    print(hdr + "   (µs; VAMP's own timers)", file=file)
    allp, allt, tot_s, tot_v, tot_n = [], [], 0, 0, 0
    for name, results in out["sets"].items():
        ok = [r for r in results if r["solved"]]
        p = [r["plan_ns"] / 1e3 for r in ok]
        t = [(r["plan_ns"] + r["simplify_ns"]) / 1e3 for r in ok]
        allp += p
        allt += t
        nv = sum(r["valid"] for r in results)
        tot_s, tot_v, tot_n = tot_s + len(ok), tot_v + nv, tot_n + len(results)
        print(f"{name:<18} {f'{len(ok)}/{nv}/{len(results)}':>11} {percentile(p, .5):>10.1f} "
              f"{percentile(p, .95):>10.1f} {percentile(t, .5):>10.1f} {percentile(t, .95):>10.1f}", file=file)
    print(f"{'all':<18} {f'{tot_s}/{tot_v}/{tot_n}':>11} {percentile(allp, .5):>10.1f} "
          f"{percentile(allp, .95):>10.1f} {percentile(allt, .5):>10.1f} {percentile(allt, .95):>10.1f}", file=file)
    print("solved column: solved / valid (per VAMP) / total", file=file)


def check_against(args):
    """Compare VAMP's loading of the problems with pgvl's mbm.json (scripts/mbm_to_json.py): ids,
    starts, goals, and every obstacle (matched by centre): type, size, orientation (quaternions
    compared up to sign).  Also counts what VAMP's problem_dict_to_vamp does differently with the
    same data (cylinders become capsules; in the `box` set, cuboids)."""
    import numpy as np
    data, _ = load_problems(args.vamp_src, args.problems)
    with open(args.check_against) as fh:
        ours = json.load(fh)["sets"]
    worst = {"start": 0.0, "goal": 0.0, "centre": 0.0, "size": 0.0, "quat": 0.0}
    n_problems = n_obstacles = 0
    bad = []
    kinds = {}
    for name, plist in data["problems"].items():
        theirs = {p["index"]: p for p in plist}
        mine = {p["id"]: p for p in ours.get(name, [])}
        if set(theirs) != set(mine):
            bad.append(f"{name}: id sets differ: only VAMP {sorted(set(theirs) - set(mine))}, "
                       f"only ours {sorted(set(mine) - set(theirs))}")
        for i in sorted(set(theirs) & set(mine)):
            n_problems += 1
            t, m = theirs[i], mine[i]
            worst["start"] = max(worst["start"], float(np.max(np.abs(np.subtract(t["start"], m["start"])))))
            worst["goal"] = max(worst["goal"], float(np.max(np.abs(np.subtract(t["goals"][0], m["goal"])))))
            vobs = [(k, o) for k in ("sphere", "cylinder", "box") for o in t[k]]
            if len(vobs) != len(m["obstacles"]):
                bad.append(f"{name}/{i}: {len(vobs)} obstacles in VAMP, {len(m['obstacles'])} ours")
                continue
            left = list(m["obstacles"])
            for k, o in vobs:
                j = min(range(len(left)), key=lambda j: np.linalg.norm(np.subtract(left[j]["centre"], o["position"])))
                q = left.pop(j)
                n_obstacles += 1
                worst["centre"] = max(worst["centre"], float(np.max(np.abs(np.subtract(q["centre"], o["position"])))))
                want = {"sphere": "sphere", "cylinder": "cylinder", "box": "cuboid"}[k]
                if q["type"] != want:
                    bad.append(f"{name}/{i} {o['name']}: type {k} in VAMP, {q['type']} ours")
                    continue
                if k == "box":
                    d = np.abs(np.subtract(o["half_extents"], q["half_extents"]))
                elif k == "cylinder":
                    d = np.abs([o["radius"] - q["radius"], o["length"] / 2 - q["half_length"]])
                else:
                    d = np.abs([o["radius"] - q["radius"]])
                worst["size"] = max(worst["size"], float(np.max(d)))
                if k != "sphere":
                    a, b = np.array(o["orientation_quat_xyzw"]), np.array(q["orientation"])
                    worst["quat"] = max(worst["quat"], float(min(np.max(np.abs(a - b)), np.max(np.abs(a + b)))))
                how = ("cuboid (box-set hack)" if name == "box" else "capsule") if k == "cylinder" else want
                kinds[f"{k} -> {how}"] = kinds.get(f"{k} -> {how}", 0) + 1
    for line in bad[:20]:
        print(line)
    print(f"{n_problems} problems, {n_obstacles} obstacles compared; {len(bad)} mismatches")
    print("max |difference|: start {start:.3g}, goal {goal:.3g} (rad); obstacle centre {centre:.3g}, "
          "size {size:.3g} (m); quaternion {quat:.3g}".format(**worst))
    print("VAMP's environment (problem_dict_to_vamp):", ", ".join(f"{v} x {k}" for k, v in sorted(kinds.items())))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--vamp-src", type=Path, default=Path("/tmp/vamp-src"),
                    help="VAMP work tree (for resources/panda/problems.pkl and the commit id)")
    ap.add_argument("--problems", type=Path, default=None, help="VAMP problems pickle (default: from --vamp-src)")
    ap.add_argument("--build-dir", type=Path, default=Path(os.environ.get("VAMP_BUILD_DIR", "/tmp/vamp-build")),
                    help="VAMP build dir (for compile flags and commit)")
    ap.add_argument("--out", default="vamp_mbm.json", help="output JSON path")
    ap.add_argument("--reps", type=int, default=1, help="repetitions per problem (default 1)")
    ap.add_argument("--sets", default=None, help="comma-separated subset of sets")
    ap.add_argument("--sampler", default="halton", help="VAMP sampler (evaluate_mbm.py default: halton)")
    ap.add_argument("--skip-rng-iterations", type=int, default=0)
    ap.add_argument("--plan-invalid", action="store_true", help="also plan problems VAMP marks invalid")
    ap.add_argument("--cpu", type=int, default=None, help="pin this process to that CPU")
    ap.add_argument("--summary", action="store_true", help="print the per-set summary after running")
    ap.add_argument("--summary-only", metavar="JSON", help="only summarise an existing result file")
    ap.add_argument("--check-against", metavar="MBM_JSON",
                    help="compare VAMP's problem loading with pgvl's mbm.json and exit")
    args = ap.parse_args()
    if args.summary_only:
        with open(args.summary_only) as fh:
            summary(json.load(fh))
        return
    if args.check_against:
        check_against(args)
        return
    if args.reps < 1:
        ap.error("--reps must be >= 1")
    out = run(args)
    if args.summary:
        summary(out)


if __name__ == "__main__":
    main()
