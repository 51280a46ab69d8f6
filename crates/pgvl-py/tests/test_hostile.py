"""Hostile input at every entry point of the package.

Each row of a table is one bad argument (NaN, ±inf, a wrong shape, a wrong type, a huge or a
negative value, where the argument's kind has one) and the exception it must raise: `ValueError`
or `TypeError`, never `RuntimeError` or pyo3's `PanicException` (a `BaseException`), with a
message naming the argument. The rows of `generate` also check that nothing outside the output
changed and that no staging folder or lock file is left behind.
"""

import hashlib
import json
import math
import os
import pathlib
import struct
import subprocess
import sys
import tempfile

import gymnasium as gym
import numpy as np
import pytest

import pgvl

NAN, INF = math.nan, math.inf
TINY = {"plan": {"episodes": 2}, "demo": {"episodes": 2}, "auto": {"images": 2}, "test": {"episodes": 2}}


def raises(call, exc, match):
    """Runs `call`; it must raise `exc` (exactly ValueError or TypeError, not a subclass such as
    a wrapper's error) whose message holds every string of `match`."""
    try:
        call()
    except BaseException as e:  # a PanicException is a BaseException: catch it to report it
        assert type(e) is exc, f"raised {type(e).__name__}: {e}"
        for m in [match] if isinstance(match, str) else match:
            assert m in str(e), f"{m!r} not in the message: {e}"
        return str(e)
    pytest.fail(f"no {exc.__name__} was raised")


def fill(value, **names):
    """`value` (a string, or a list of them) with `{name}` replaced; anything else as it is."""
    if isinstance(value, list):
        return [fill(v, **names) for v in value]
    return value.format(**names) if isinstance(value, str) else value


def snapshot(root):
    """Every path under `root` with what it is: a file's hash and mode, a link's target."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = os.path.join(dirpath, name)
            rel = os.path.relpath(p, root)
            st = os.lstat(p)
            if os.path.islink(p):
                out[rel] = ("link", os.readlink(p))
            elif os.path.isdir(p):
                out[rel] = ("dir", st.st_mode)
            else:
                out[rel] = ("file", st.st_mode, hashlib.sha256(pathlib.Path(p).read_bytes()).hexdigest())
    return out


def leftovers(root):
    """Staging folders and lock files of an output, anywhere under `root`."""
    found = []
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            if name.startswith(".") and (".partial-" in name or name.endswith(".lock")):
                found.append(os.path.join(dirpath, name))
    return found


# --- fixtures: a tiny dataset, bad files made from it, two tiny checkpoints ---------------------


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    out = tmp_path_factory.mktemp("hostile") / "data"
    pgvl.generate("grid", out, splits=TINY, seed=1)
    return out


def read_safetensors(path):
    raw = pathlib.Path(path).read_bytes()
    (n,) = struct.unpack("<Q", raw[:8])
    return json.loads(raw[8 : 8 + n]), raw[8 + n :]


def write_safetensors(path, header, body):
    text = json.dumps(header).encode()
    text += b" " * (-len(text) % 8)
    pathlib.Path(path).write_bytes(struct.pack("<Q", len(text)) + text + body)


def patched(src, dst, tensor, index, value, dtype):
    """A copy of split file `src` with value `index` of `tensor` set to `value`."""
    header, body = read_safetensors(src)
    body = bytearray(body)
    start = header[tensor]["data_offsets"][0] + index * np.dtype(dtype).itemsize
    body[start : start + np.dtype(dtype).itemsize] = np.array([value], dtype=dtype).tobytes()
    write_safetensors(dst, header, bytes(body))
    return dst


@pytest.fixture(scope="module")
def bad_files(data, tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    test = data / "test.safetensors"
    header, body = read_safetensors(test)
    steps = header["x"]["shape"][0]
    files = {
        "nan_x": patched(test, d / "nan_x.safetensors", "x", 1, NAN, np.float32),
        "inf_u": patched(test, d / "inf_u.safetensors", "u", 0, INF, np.float32),
        "ninf_y": patched(test, d / "ninf_y.safetensors", "y", 0, -INF, np.float32),
        "offsets_beyond": patched(
            test, d / "offsets_beyond.safetensors", "episode_offsets", header["episode_offsets"]["shape"][0] - 1,
            steps + 5, np.int64,
        ),
        "offsets_negative": patched(test, d / "offsets_negative.safetensors", "episode_offsets", 1, -3, np.int64),
    }
    # The auto split's metadata naming a 16×16 grid under 32×32 images.
    header, body = read_safetensors(data / "auto.safetensors")
    cfg = json.loads(header["__metadata__"]["world_config"])
    cfg["size"] = 16
    header["__metadata__"]["world_config"] = json.dumps(cfg)
    write_safetensors(d / "auto_wrong_size.safetensors", header, body)
    files["auto_wrong_size"] = d / "auto_wrong_size.safetensors"
    (d / "text.safetensors").write_text("not a safetensors file")
    files["text"] = d / "text.safetensors"
    return files


@pytest.fixture(scope="module")
def checkpoint_dirs(data, pgvl_bin, tmp_path_factory):
    """Checkpoints of π_mp and of BC from images, trained by the program for one epoch."""
    d = tmp_path_factory.mktemp("ckpt")
    for stage, extra in (("policy", ["fit.epochs=1", "policy.hidden=[8]"]), ("image-bc", ["fit.epochs=1"])):
        sets = [a for s in extra for a in ("--set", s)]
        cmd = [pgvl_bin, "train", stage, "--data", str(data), "--out", str(d / stage), "-q", *sets]
        o = subprocess.run(cmd, capture_output=True, text=True)
        assert o.returncode == 0, o.stderr
    return {"policy": d / "policy", "image-bc": d / "image-bc"}


@pytest.fixture(scope="module")
def checkpoints(checkpoint_dirs):
    return {k: pgvl.Policy(v) for k, v in checkpoint_dirs.items()}


# --- load, load_config ------------------------------------------------------------------------

LOAD_ROWS = [
    ("empty", "", ValueError, "path: expected a non-empty path"),
    ("wrong type", 3, TypeError, "path"),
    ("None", None, TypeError, "path"),
    ("NUL", "a\0b", ValueError, "path"),
    ("missing", "{tmp}/missing.safetensors", ValueError, "{tmp}/missing.safetensors"),
    ("no files in the folder", "{tmp}", ValueError, ["path", "no .safetensors"]),
]


@pytest.mark.parametrize("row, value, exc, match", LOAD_ROWS, ids=[r[0] for r in LOAD_ROWS])
def test_load_refuses_bad_paths(row, value, exc, match, tmp_path):
    raises(lambda: pgvl.load(fill(value, tmp=tmp_path)), exc, fill(match, tmp=tmp_path))


BAD_FILE_ROWS = [
    ("nan_x", ["tensor `x` holds NaN at step 0"]),
    ("inf_u", ["tensor `u` holds inf at step 0"]),
    ("ninf_y", ["tensor `y` holds -inf at step 0"]),
    ("offsets_beyond", ["episode_offsets must rise strictly from 0"]),
    ("offsets_negative", ["episode_offsets must rise strictly from 0"]),
    ("auto_wrong_size", ["images are 32×32", "renders 16×16"]),
    ("text", ["not a valid safetensors file"]),
]


@pytest.mark.parametrize("name, match", BAD_FILE_ROWS, ids=[r[0] for r in BAD_FILE_ROWS])
def test_load_runs_the_validating_reader_of_the_program(name, match, bad_files):
    path = bad_files[name]
    raises(lambda: pgvl.load(path), ValueError, [str(path), *match])
    # A folder holding the bad file is refused the same way.
    folder = path.parent / f"folder_{name}"
    folder.mkdir(exist_ok=True)
    target = folder / ("auto.safetensors" if name == "auto_wrong_size" else "test.safetensors")
    target.write_bytes(path.read_bytes())
    raises(lambda: pgvl.load(folder), ValueError, [str(target), *match])


def test_load_reads_good_splits_and_weights_with_non_finite_values(data, checkpoint_dirs, tmp_path):
    # Every split of a generated folder passes the validating readers.
    assert set(pgvl.load(data)) == {"plan", "demo", "auto", "test"}
    # A file that is no episode split (a checkpoint's weights) is read by the safetensors reader
    # alone: a NaN weight is the network's business, not the reader's.
    weights = pgvl.load(checkpoint_dirs["policy"] / "weights.safetensors")
    assert len(weights) > 0
    header = {"w": {"dtype": "F32", "shape": [2], "data_offsets": [0, 8]}}
    write_safetensors(tmp_path / "w.safetensors", header, np.array([NAN, 1.0], dtype=np.float32).tobytes())
    w = pgvl.load(tmp_path / "w.safetensors")["w"]
    assert np.isnan(w[0]) and w[1] == 1.0


LOAD_CONFIG_ROWS = [
    ("empty", "", ValueError, "folder: expected a non-empty path"),
    ("wrong type", 3.5, TypeError, "folder"),
    ("missing", "{tmp}/nowhere", ValueError, ["folder {tmp}/nowhere", "config.json"]),
    ("not JSON", "{tmp}/text", ValueError, ["folder {tmp}/text", "not JSON"]),
    ("not an object", "{tmp}/list", ValueError, ["folder {tmp}/list", "expected an object"]),
]


@pytest.mark.parametrize("row, value, exc, match", LOAD_CONFIG_ROWS, ids=[r[0] for r in LOAD_CONFIG_ROWS])
def test_load_config_refuses_bad_folders(row, value, exc, match, tmp_path):
    (tmp_path / "text").mkdir()
    (tmp_path / "text" / "config.json").write_text("{not json")
    (tmp_path / "list").mkdir()
    (tmp_path / "list" / "config.json").write_text("[1, 2]")
    raises(lambda: pgvl.load_config(fill(value, tmp=tmp_path)), exc, fill(match, tmp=tmp_path))


# --- generate ---------------------------------------------------------------------------------

GENERATE_ROWS = [
    # (id, world, keywords, exception, message parts)
    ("world wrong type", 3, {}, TypeError, "world"),
    ("world empty", "", {}, ValueError, "world"),
    ("world unknown", "mars", {}, ValueError, "world `mars`"),
    ("seed NaN", "grid", {"seed": NAN}, ValueError, "`seed`"),
    ("seed +inf", "grid", {"seed": INF}, ValueError, "`seed`"),
    ("seed -inf", "grid", {"seed": -INF}, ValueError, "`seed`"),
    ("seed negative", "grid", {"seed": -1}, ValueError, "`seed`"),
    ("seed huge", "grid", {"seed": 2**64}, ValueError, "`seed`"),
    ("seed wrong type", "grid", {"seed": object()}, TypeError, "`seed`"),
    ("seed a string", "grid", {"seed": "3"}, ValueError, "`seed`"),
    ("episodes NaN", "grid", {"splits": {"plan": {"episodes": NAN}}}, ValueError, "splits.plan.episodes"),
    ("episodes huge", "grid", {"splits": {"plan": {"episodes": 10**12}}}, ValueError, "splits.plan.episodes"),
    ("episodes negative", "grid", {"splits": {"plan": {"episodes": -2}}}, ValueError, "splits.plan.episodes"),
    ("splits wrong shape", "grid", {"splits": [1, 2]}, ValueError, "splits"),
    ("size wrong shape", "grid", {"size": [16, 16]}, ValueError, "grid.size"),
    ("size huge", "grid", {"size": 10**12, "splits": TINY}, ValueError, "grid.size"),
    ("max_step -inf", "reacher", {"max_step": -INF}, ValueError, "max_step"),
    ("max_step negative", "reacher", {"max_step": -0.1, "splits": TINY}, ValueError, "max_step"),
    (
        "obstacle radius beyond the workspace",
        "arm-obstacles",
        {"reacher": {"obstacles": {"radius": [2, 3]}}, "splits": TINY},
        ValueError,
        "reacher.obstacles",
    ),
    (
        "obstacle radius beyond the workspace, as a keyword",
        "arm-obstacles",
        {"obstacles": {"radius": [2, 3]}, "splits": TINY},
        ValueError,
        "reacher.obstacles",
    ),
]


@pytest.mark.parametrize("row, world, keywords, exc, match", GENERATE_ROWS, ids=[r[0] for r in GENERATE_ROWS])
def test_generate_refuses_bad_keywords_and_writes_nothing(row, world, keywords, exc, match, tmp_path):
    (tmp_path / "mine.txt").write_text("a user's file")
    before = snapshot(tmp_path)
    raises(lambda: pgvl.generate(world, tmp_path / "out", **keywords), exc, match)
    assert snapshot(tmp_path) == before
    assert not leftovers(tmp_path)


def foreign(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    return out


def foreign_with_config(tmp_path):
    out = foreign(tmp_path)
    (out / "config.json").write_text("{}")
    return out


def dangling(tmp_path):
    out = tmp_path / "out"
    out.symlink_to(tmp_path / "nowhere")
    return out


def a_file(tmp_path):
    out = tmp_path / "out"
    out.write_text("a user's file")
    return out


OUT_ROWS = [
    # (id, makes the output path, exception, message parts)
    ("empty", lambda t: "", ValueError, "out: expected a non-empty path"),
    ("wrong type", lambda t: 3, TypeError, "out"),
    ("None", lambda t: None, TypeError, "out"),
    ("a foreign folder", foreign, ValueError, ["out", "pgvl did not write it"]),
    ("a foreign folder with config.json {}", foreign_with_config, ValueError, ["out", "pgvl did not write it"]),
    ("a dangling link", dangling, ValueError, ["out", "dangling"]),
    ("a file", a_file, ValueError, ["out", "not a folder"]),
    ("the root", lambda t: "/", ValueError, "out"),
    ("a path ending in ..", lambda t: t / "sub" / "..", ValueError, "out"),
]


@pytest.mark.parametrize("row, make, exc, match", OUT_ROWS, ids=[r[0] for r in OUT_ROWS])
def test_generate_refuses_outputs_it_may_not_write(row, make, exc, match, tmp_path):
    (tmp_path / "mine.txt").write_text("a user's file")
    (tmp_path / "sub").mkdir()
    out = make(tmp_path)
    before = snapshot(tmp_path)
    raises(lambda: pgvl.generate("grid", out, splits=TINY), exc, match)
    assert snapshot(tmp_path) == before
    assert not leftovers(tmp_path)


def test_generate_refuses_the_working_folder(tmp_path, monkeypatch):
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    before = snapshot(tmp_path)
    raises(lambda: pgvl.generate("grid", os.getcwd(), splits=TINY), ValueError, ["out", "working folder"])
    raises(lambda: pgvl.generate("grid", tmp_path, splits=TINY), ValueError, ["out", "working folder"])
    assert work.is_dir() and os.getcwd() == str(work)
    assert snapshot(tmp_path) == before
    assert not leftovers(tmp_path)


def test_generate_refuses_a_dataset_folder_it_wrote_and_leaves_it(data, tmp_path):
    before = snapshot(data)
    raises(lambda: pgvl.generate("grid", data, splits=TINY), ValueError, ["out", "not empty"])
    assert snapshot(data) == before
    assert not leftovers(data.parent)


READ_ONLY_SCRIPT = """
import json, os, sys
import pgvl
os.setgid(65534)
os.setuid(65534)
out = sys.argv[1]
try:
    pgvl.generate("grid", out, splits=json.loads(sys.argv[2]))
    print(json.dumps(["none", ""]))
except BaseException as e:
    print(json.dumps([type(e).__name__, str(e)]))
"""


def test_generate_into_a_read_only_parent_folder_raises_and_writes_nothing():
    # A temporary folder outside pytest's (which only its owner may enter), so that the child
    # below, run as an unprivileged user where the tests run as root, can reach it.
    root = pathlib.Path(tempfile.mkdtemp())
    try:
        root.chmod(0o755)
        parent = root / "read-only"
        parent.mkdir()
        (parent / "mine.txt").write_text("a user's file")
        parent.chmod(0o555)
        out = parent / "data"
        before = snapshot(root)
        if os.geteuid() == 0:
            # Root writes into any folder: the call runs in a child that gives up root first.
            o = subprocess.run(
                [sys.executable, "-c", READ_ONLY_SCRIPT, str(out), json.dumps(TINY)],
                capture_output=True, text=True, cwd=root,
            )
            assert o.returncode == 0, o.stderr
            kind, message = json.loads(o.stdout.strip().splitlines()[-1])
            assert kind == "ValueError", f"{kind}: {message}"
        else:
            message = raises(lambda: pgvl.generate("grid", out, splits=TINY), ValueError, "out")
        assert "out" in message and str(out) in message, message
        assert snapshot(root) == before
        assert not leftovers(root)
    finally:
        for p in (root / "read-only", root):
            if p.exists():
                p.chmod(0o755)
        subprocess.run(["rm", "-rf", str(root)], check=True)


# --- plan, problems ---------------------------------------------------------------------------


def problem(**change):
    p = {"id": 1, "obstacles": [[0.5, 0.5, 0.1]], "start": [0.0, 0.0, 0.0], "goal": [0.5, 0.5, 0.5]}
    p.update(change)
    return p


PLAN_ROWS = [
    # (id, positional problems, keywords, exception, message parts)
    ("problems wrong type", 3, {}, TypeError, "problems"),
    ("problems a string", "abc", {}, TypeError, "problems"),
    ("start NaN", [problem(start=[0.0, NAN, 0.0])], {}, ValueError, "problems[0].start[1]"),
    ("goal +inf", [problem(goal=[INF, 0.0, 0.0])], {}, ValueError, "problems[0].goal[0]"),
    ("obstacle -inf", [problem(obstacles=[[0.5, 0.5, -INF]])], {}, ValueError, "problems[0].obstacles[0][2]"),
    ("start huge", [problem(start=[2**70, 0, 0])], {}, ValueError, "problems[0].start[0]"),
    ("seed negative", [problem()], {"seed": -1}, ValueError, "seed"),
    ("seed huge", [problem()], {"seed": 2**64}, ValueError, "seed"),
    ("seed NaN", [problem()], {"seed": NAN}, TypeError, "seed"),
    ("seed wrong type", [problem()], {"seed": "1"}, TypeError, "seed"),
    ("runs zero", [problem()], {"runs": 0}, ValueError, "runs"),
    ("runs negative", [problem()], {"runs": -4}, ValueError, "runs"),
    ("runs huge", [problem()], {"runs": 10**30}, ValueError, "runs"),
    ("runs wrong type", [problem()], {"runs": 2.0}, TypeError, "runs"),
    ("time_limit NaN", [problem()], {"time_limit": NAN}, ValueError, "time_limit"),
    ("time_limit +inf", [problem()], {"time_limit": INF}, ValueError, "time_limit"),
    ("time_limit -inf", [problem()], {"time_limit": -INF}, ValueError, "time_limit"),
    ("time_limit negative", [problem()], {"time_limit": -1.0}, ValueError, "time_limit"),
    ("time_limit huge", [problem()], {"time_limit": 1e9}, ValueError, "time_limit"),
    ("time_limit wrong type", [problem()], {"time_limit": "5"}, TypeError, "time_limit"),
    ("shortcut wrong type", [problem()], {"shortcut": "yes"}, TypeError, "shortcut"),
    ("motion_resolution NaN", [problem()], {"motion_resolution": NAN}, ValueError, "motion_resolution"),
    ("motion_resolution negative", [problem()], {"motion_resolution": -0.1}, ValueError, "motion_resolution"),
    ("motion_resolution wrong shape", [problem()], {"motion_resolution": [0.1]}, TypeError, "motion_resolution"),
    ("robot wrong type", [problem()], {"robot": "arm"}, TypeError, "robot"),
    (
        "robot link NaN",
        [problem()],
        {"robot": {"link_lengths": [1.0, NAN], "link_radius": 0.1, "base": [0, 0], "joint_limits": []}},
        ValueError,
        "robot.link_lengths[1]",
    ),
]


@pytest.mark.parametrize("row, problems, keywords, exc, match", PLAN_ROWS, ids=[r[0] for r in PLAN_ROWS])
def test_plan_refuses_bad_arguments(row, problems, keywords, exc, match):
    raises(lambda: pgvl.plan(problems, **keywords), exc, match)


def test_plan_reports_a_malformed_problem_in_its_own_outcome():
    # As `pgvl plan`: a problem that parses but does not fit (two joints for three) is an
    # error line of its own, and the others are planned.
    out = pgvl.plan([problem(start=[0.0, 0.0]), problem(id=2)], time_limit=1.0)
    assert not out[0]["solved"] and "start" in out[0]["error"]
    assert out[1].get("error") is None


PROBLEMS_ROWS = [
    ("count NaN", {"count": NAN}, ValueError, "count"),
    ("count +inf", {"count": INF}, ValueError, "count"),
    ("count huge", {"count": 10**12}, ValueError, "count"),
    ("count beyond 64 bits", {"count": 10**30}, ValueError, "count"),
    ("count negative", {"count": -1}, ValueError, "count"),
    ("count wrong type", {"count": "many"}, ValueError, "count"),
    ("count None", {"count": None}, ValueError, "count"),
    ("radius -inf", {"radius": [-INF, 0.2]}, ValueError, "radius[0]"),
    ("radius wrong shape", {"radius": [0.2]}, ValueError, "radius"),
    ("obstacles negative", {"obstacles": [-1, 2]}, ValueError, "obstacles"),
    ("seed negative", {"seed": -3}, ValueError, "seed"),
    ("seed wrong type", {"seed": object()}, TypeError, "seed"),
    ("unknown key", {"cout": 3}, ValueError, "cout"),
]


@pytest.mark.parametrize("row, keywords, exc, match", PROBLEMS_ROWS, ids=[r[0] for r in PROBLEMS_ROWS])
def test_problems_refuses_bad_keywords(row, keywords, exc, match):
    raises(lambda: pgvl.problems(**keywords), exc, match)


# --- environments -----------------------------------------------------------------------------

MAKE_ROWS = [
    ("size NaN", "pgvl/Grid-v0", {"size": NAN}, ValueError, "size"),
    ("size huge", "pgvl/GridObstacles-v0", {"size": 10**12}, ValueError, "grid.size"),
    ("size negative", "pgvl/Grid-v0", {"size": -1}, ValueError, "grid.size"),
    ("size wrong shape", "pgvl/Grid-v0", {"size": [16]}, ValueError, "grid.size"),
    ("size wrong type", "pgvl/Grid-v0", {"size": object()}, TypeError, "size"),
    ("max_step +inf", "pgvl/Reacher-v0", {"max_step": INF}, ValueError, "max_step"),
    ("max_step negative", "pgvl/ArmObstacles-v0", {"max_step": -0.1}, ValueError, "max_step"),
    ("unknown key", "pgvl/Reacher-v0", {"max_stp": 0.1}, ValueError, "max_stp"),
]


@pytest.mark.parametrize("row, env_id, keywords, exc, match", MAKE_ROWS, ids=[r[0] for r in MAKE_ROWS])
def test_make_refuses_bad_keywords(row, env_id, keywords, exc, match):
    raises(lambda: gym.make(env_id, **keywords), exc, match)
    raises(lambda: gym.make_vec(env_id, num_envs=2, **keywords), exc, match)


CONSTRUCTOR_ROWS = [
    ("world wrong type", lambda: pgvl.PgvlEnv(world=3), TypeError, "world"),
    ("world unknown", lambda: pgvl.PgvlEnv(world="mars"), ValueError, "mars"),
    ("render_mode wrong type", lambda: pgvl.PgvlEnv(render_mode=3), ValueError, "render_mode"),
    ("vector world wrong type", lambda: pgvl.PgvlVectorEnv(2, world=None), TypeError, "world"),
    ("num_envs zero", lambda: gym.make_vec("pgvl/Grid-v0", num_envs=0), ValueError, "num_envs"),
    ("num_envs negative", lambda: gym.make_vec("pgvl/Grid-v0", num_envs=-2), ValueError, "num_envs"),
    ("num_envs huge", lambda: gym.make_vec("pgvl/Grid-v0", num_envs=10**12), ValueError, "num_envs"),
    ("num_envs NaN", lambda: pgvl.PgvlVectorEnv(NAN), TypeError, "num_envs"),
    ("num_envs wrong type", lambda: pgvl.PgvlVectorEnv("4"), TypeError, "num_envs"),
    ("max_episode_steps zero", lambda: pgvl.PgvlVectorEnv(2, max_episode_steps=0), ValueError, "max_episode_steps"),
    ("max_episode_steps negative", lambda: pgvl.PgvlVectorEnv(2, max_episode_steps=-5), ValueError,
     "max_episode_steps"),
    ("max_episode_steps +inf", lambda: pgvl.PgvlVectorEnv(2, max_episode_steps=INF), TypeError, "max_episode_steps"),
]


@pytest.mark.parametrize("row, call, exc, match", CONSTRUCTOR_ROWS, ids=[r[0] for r in CONSTRUCTOR_ROWS])
def test_environment_constructors_refuse_bad_arguments(row, call, exc, match):
    raises(call, exc, match)


RESET_ROWS = [
    # (id, env id, reset keywords, exception, message parts); each is refused before anything
    # changes, but for the last two, which the world refuses after the reset
    ("seed negative", "pgvl/Grid-v0", {"seed": -1}, ValueError, "seed"),
    ("seed huge", "pgvl/Reacher-v0", {"seed": 2**64}, ValueError, "seed"),
    ("seed NaN", "pgvl/Grid-v0", {"seed": NAN}, TypeError, "seed"),
    ("seed +inf", "pgvl/Grid-v0", {"seed": INF}, TypeError, "seed"),
    ("seed wrong type", "pgvl/Grid-v0", {"seed": "0"}, TypeError, "seed"),
    ("options wrong type", "pgvl/Grid-v0", {"options": "x"}, TypeError, "options"),
    ("options unknown key", "pgvl/Grid-v0", {"options": {"z": 1}}, ValueError, ["options", "z"]),
    ("x NaN", "pgvl/Reacher-v0", {"options": {"x": [0.0, NAN, 0.0]}}, ValueError, ["options['x']", "index 1"]),
    ("x +inf", "pgvl/Reacher-v0", {"options": {"x": [INF, 0.0, 0.0]}}, ValueError, ["options['x']", "index 0"]),
    ("y -inf", "pgvl/ArmObstacles-v0", {"options": {"y": [0.0] * 2 + [-INF]}}, ValueError, "options['y']"),
    ("x wrong shape", "pgvl/Grid-v0", {"options": {"x": [3.0]}}, ValueError, ["options['x']", "shape"]),
    ("x wrong type", "pgvl/Grid-v0", {"options": {"x": ["a", "b"]}}, TypeError, "options['x']"),
    ("x huge", "pgvl/Reacher-v0", {"options": {"x": [1e39, 0.0, 0.0]}}, ValueError, ["options['x']", "index 0"]),
    ("x off the grid", "pgvl/Grid-v0", {"options": {"x": [1000.0, 3.0]}}, ValueError, "x[0]"),
    ("x negative", "pgvl/Grid-v0", {"options": {"x": [-3.0, 3.0]}}, ValueError, "x[0]"),
]
CHANGES_STATE = {"x off the grid", "x negative"}


@pytest.mark.parametrize("row, env_id, keywords, exc, match", RESET_ROWS, ids=[r[0] for r in RESET_ROWS])
def test_reset_refuses_bad_seeds_and_options(row, env_id, keywords, exc, match):
    env = gym.make(env_id)
    env.reset(seed=3)
    before = env.unwrapped.state()
    raises(lambda: env.reset(**keywords), exc, match)
    if row not in CHANGES_STATE:
        for a, b in zip(env.unwrapped.state(), before):
            np.testing.assert_array_equal(a, b)


STEP_ROWS = [
    # (id, env id, action, exception, message parts)
    ("move NaN", "pgvl/Grid-v0", NAN, ValueError, "action"),
    ("move +inf", "pgvl/Grid-v0", INF, ValueError, "action"),
    ("move -inf", "pgvl/GridObstacles-v0", -INF, ValueError, "action"),
    ("move wrong shape", "pgvl/Grid-v0", [1, 2], ValueError, ["action", "shape"]),
    ("move wrong type", "pgvl/Grid-v0", "a", TypeError, "action"),
    ("move None", "pgvl/Grid-v0", None, TypeError, "action"),
    ("move bool", "pgvl/Grid-v0", True, TypeError, "action"),
    ("move huge", "pgvl/Grid-v0", 10**30, ValueError, "action"),
    ("move negative", "pgvl/Grid-v0", -1, ValueError, "action"),
    ("move past the space", "pgvl/Grid-v0", 9, ValueError, "action"),
    ("move a fraction", "pgvl/Grid-v0", 2.5, ValueError, "action"),
    ("joints NaN", "pgvl/Reacher-v0", [0.0, 0.0, NAN], ValueError, ["action", "index 2"]),
    ("joints +inf", "pgvl/Reacher-v0", [INF, 0.0, 0.0], ValueError, ["action", "index 0"]),
    ("joints -inf", "pgvl/ArmObstacles-v0", [0.0, -INF, 0.0], ValueError, ["action", "index 1"]),
    ("joints wrong shape", "pgvl/Reacher-v0", [0.0, 0.0], ValueError, ["action", "shape"]),
    ("joints wrong type", "pgvl/Reacher-v0", ["a", "b", "c"], TypeError, "action"),
    ("joints None", "pgvl/Reacher-v0", None, TypeError, "action"),
    ("joints a dict", "pgvl/Reacher-v0", {"u": 1}, TypeError, "action"),
]


@pytest.mark.parametrize("row, env_id, action, exc, match", STEP_ROWS, ids=[r[0] for r in STEP_ROWS])
def test_step_refuses_actions_outside_the_rule(row, env_id, action, exc, match):
    env = gym.make(env_id)
    env.reset(seed=0)
    before = env.unwrapped.state()
    raises(lambda: env.step(action), exc, match)
    after = env.unwrapped.state()
    np.testing.assert_array_equal(after[0], before[0])


@pytest.mark.parametrize("env_id", ["pgvl/Reacher-v0", "pgvl/ArmObstacles-v0"])
def test_continuous_actions_outside_the_box_are_clipped_by_the_world(env_id):
    env = gym.make(env_id).unwrapped
    m = float(env.action_space.high[0])
    for huge in ([1e30, -1e30, 0.5], [3.0e39, -1e300, -0.5]):
        env.reset(seed=0)
        x0, y = env.state()
        # Mid-range joints, so that no limit stops the clipped step.
        start = np.zeros_like(x0)
        env.set_state(start, y)
        env.step(huge)
        moved = env.state()[0] - start
        want = np.clip(np.sign(huge) * np.minimum(np.abs(huge), m), -m, m)
        np.testing.assert_allclose(moved, want, atol=1e-3)


SET_STATE_ROWS = [
    ("x NaN", lambda e: e.set_state([NAN, 3.0], [5.0, 5.0]), ValueError, ["x", "index 0"]),
    ("y +inf", lambda e: e.set_state([3.0, 3.0], [5.0, INF]), ValueError, ["y", "index 1"]),
    ("x wrong shape", lambda e: e.set_state([3.0, 3.0, 3.0], [5.0, 5.0]), ValueError, ["x", "shape"]),
    ("y wrong type", lambda e: e.set_state([3.0, 3.0], "y"), TypeError, "y"),
]


@pytest.mark.parametrize("row, call, exc, match", SET_STATE_ROWS, ids=[r[0] for r in SET_STATE_ROWS])
def test_set_state_refuses_bad_states(row, call, exc, match):
    env = gym.make("pgvl/Grid-v0").unwrapped
    env.reset(seed=0)
    raises(lambda: call(env), exc, match)


VEC_ROWS = [
    # (id, env id, call on the reset vector env of 2, exception, message parts)
    ("reset seed negative", "pgvl/Grid-v0", lambda v: v.reset(seed=-1), ValueError, "seed"),
    ("reset seed list negative", "pgvl/Grid-v0", lambda v: v.reset(seed=[0, -1]), ValueError, "seed[1]"),
    ("reset seed list wrong shape", "pgvl/Grid-v0", lambda v: v.reset(seed=[0]), ValueError, "seed"),
    ("reset seed wrong type", "pgvl/Grid-v0", lambda v: v.reset(seed="0"), TypeError, "seed"),
    ("reset seed NaN", "pgvl/Grid-v0", lambda v: v.reset(seed=[0, NAN]), TypeError, "seed[1]"),
    ("reset seed huge", "pgvl/Grid-v0", lambda v: v.reset(seed=2**64 - 1), ValueError, "seed"),
    (
        "reset x NaN",
        "pgvl/Reacher-v0",
        lambda v: v.reset(seed=0, options={"x": [[0.0, 0.0, 0.0], [0.0, NAN, 0.0]]}),
        ValueError,
        ["options['x']", "(1, 1)"],
    ),
    (
        "reset y wrong shape",
        "pgvl/Grid-v0",
        lambda v: v.reset(seed=0, options={"y": [5.0, 5.0]}),
        ValueError,
        ["options['y']", "shape"],
    ),
    ("reset options wrong type", "pgvl/Grid-v0", lambda v: v.reset(options=[1]), TypeError, "options"),
    ("moves NaN", "pgvl/Grid-v0", lambda v: v.step([0, NAN]), ValueError, ["actions", "index 1"]),
    ("moves +inf", "pgvl/Grid-v0", lambda v: v.step([INF, 0]), ValueError, ["actions", "index 0"]),
    ("moves -inf", "pgvl/GridObstacles-v0", lambda v: v.step([-INF, 0]), ValueError, "actions"),
    ("moves wrong shape", "pgvl/Grid-v0", lambda v: v.step([0, 1, 2]), ValueError, ["actions", "shape"]),
    ("moves wrong type", "pgvl/Grid-v0", lambda v: v.step(["a", "b"]), TypeError, "actions"),
    ("moves huge", "pgvl/Grid-v0", lambda v: v.step([10**30, 0]), ValueError, "actions"),
    ("moves negative", "pgvl/Grid-v0", lambda v: v.step([0, -1]), ValueError, ["actions", "index 1"]),
    ("joints NaN", "pgvl/Reacher-v0", lambda v: v.step([[0, 0, 0], [0, 0, NAN]]), ValueError, ["actions", "(1, 2)"]),
    ("joints +inf", "pgvl/ArmObstacles-v0", lambda v: v.step([[INF, 0, 0], [0, 0, 0]]), ValueError, "(0, 0)"),
    ("joints wrong shape", "pgvl/Reacher-v0", lambda v: v.step([0.0, 0.0, 0.0]), ValueError, ["actions", "shape"]),
    ("joints wrong type", "pgvl/Reacher-v0", lambda v: v.step([[None] * 3] * 2), TypeError, "actions"),
    (
        "set_states y -inf",
        "pgvl/Grid-v0",
        lambda v: v.unwrapped.set_states([[3, 3], [4, 4]], [[-INF, 5], [5, 5]]),
        ValueError,
        ["y", "(0, 0)"],
    ),
]


@pytest.mark.parametrize("row, env_id, call, exc, match", VEC_ROWS, ids=[r[0] for r in VEC_ROWS])
def test_the_vector_env_refuses_bad_input(row, env_id, call, exc, match):
    vec = gym.make_vec(env_id, num_envs=2)
    vec.reset(seed=5)
    raises(lambda: call(vec), exc, match)
    # Nothing moved: the next step from here is that of a fresh environment reset the same way.
    ref = gym.make_vec(env_id, num_envs=2)
    ref.reset(seed=5)
    discrete = isinstance(vec.single_action_space, gym.spaces.Discrete)
    stay = np.full(2, pgvl.STAY) if discrete else np.zeros((2, vec.single_action_space.shape[0]), np.float32)
    a, b = vec.step(stay)[0], ref.step(stay)[0]
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


# --- policies ---------------------------------------------------------------------------------

POLICY_LOAD_ROWS = [
    ("empty", "", ValueError, "checkpoint: expected a non-empty path"),
    ("wrong type", 3, TypeError, "checkpoint"),
    ("missing", "{tmp}/missing", ValueError, "{tmp}/missing"),
    ("a dataset folder", "{data}", ValueError, "{data}"),
]


@pytest.mark.parametrize("row, value, exc, match", POLICY_LOAD_ROWS, ids=[r[0] for r in POLICY_LOAD_ROWS])
@pytest.mark.parametrize("opener", [pgvl.Policy, pgvl.Policy.load], ids=["Policy", "Policy.load"])
def test_policy_refuses_what_is_not_a_checkpoint(opener, row, value, exc, match, tmp_path, data):
    raises(lambda: opener(fill(value, tmp=tmp_path, data=data)), exc, fill(match, tmp=tmp_path, data=data))


def observation(**change):
    obs = {"x": np.array([3.0, 3.0], np.float32), "goal": np.array([9.0, 9.0], np.float32)}
    obs["image"] = np.zeros((32, 32, 1), np.uint8)
    obs.update(change)
    return obs


ACT_ROWS = [
    # (id, policy, observation, exception, message parts)
    ("observation wrong type", "policy", [1, 2], TypeError, "observation"),
    ("x missing", "policy", {"goal": [9.0, 9.0]}, ValueError, ["observation", "`x`"]),
    ("x NaN", "policy", observation(x=[3.0, NAN]), ValueError, ["observation['x']", "index 1"]),
    ("x +inf", "policy", observation(x=[INF, 3.0]), ValueError, ["observation['x']", "index 0"]),
    ("x -inf in a batch", "policy", observation(x=[[3.0, 3.0], [-INF, 3.0]], goal=[[9, 9], [9, 9]]), ValueError,
     ["observation['x']", "(1, 0)"]),
    ("x huge", "policy", observation(x=[1e39, 3.0]), ValueError, ["observation['x']", "index 0"]),
    ("x wrong shape", "policy", observation(x=[3.0, 3.0, 3.0]), ValueError, ["observation['x']", "shape"]),
    ("x flat batch", "policy", observation(x=[3.0, 3.0, 4.0, 4.0]), ValueError, ["observation['x']", "shape"]),
    ("x wrong type", "policy", observation(x=["a", "b"]), TypeError, "observation['x']"),
    ("goal NaN", "policy", observation(goal=[NAN, 9.0]), ValueError, ["observation['goal']", "index 0"]),
    ("goal wrong shape", "policy", observation(goal=[9.0]), ValueError, "env_dim"),
    ("goal batch of the wrong size", "policy", observation(x=[[3, 3]], goal=[[9, 9], [9, 9]]), ValueError,
     "observation['goal']"),
    ("y +inf", "policy", {"x": [3.0, 3.0], "y": [9.0, INF]}, ValueError, ["observation['y']", "index 1"]),
    ("y wrong type", "policy", {"x": [3.0, 3.0], "y": None}, TypeError, "observation['y']"),
    ("image missing", "image-bc", {"x": [3.0, 3.0], "goal": [9.0, 9.0]}, ValueError, "image"),
    ("image NaN", "image-bc", observation(image=np.full((32, 32, 1), NAN)), ValueError,
     ["observation['image']", "(0, 0, 0)"]),
    ("image +inf", "image-bc", observation(image=np.full((32, 32), INF)), ValueError, "observation['image']"),
    ("image huge", "image-bc", observation(image=np.full((32, 32), 300)), ValueError,
     ["observation['image']", "0-255"]),
    ("image negative", "image-bc", observation(image=np.full((32, 32), -1.0)), ValueError,
     ["observation['image']", "0-255"]),
    ("image a fraction", "image-bc", observation(image=np.full((32, 32), 0.5)), ValueError,
     ["observation['image']", "0-255"]),
    ("image wrong shape", "image-bc", observation(image=np.zeros((16, 16), np.uint8)), ValueError,
     ["observation['image']", "shape"]),
    ("image wrong type", "image-bc", observation(image="picture"), TypeError, "observation['image']"),
]


@pytest.mark.parametrize("row, which, obs, exc, match", ACT_ROWS, ids=[r[0] for r in ACT_ROWS])
def test_act_refuses_bad_observations(row, which, obs, exc, match, checkpoints):
    raises(lambda: checkpoints[which].act(obs), exc, match)


def test_act_takes_what_the_environment_gives(checkpoints):
    env = gym.make("pgvl/Grid-v0")
    obs, _ = env.reset(seed=2)
    for policy in checkpoints.values():
        a = policy.act(obs)
        assert isinstance(a, int) and env.action_space.contains(a)
        # A float image of whole values 0-255 is the same image.
        same = dict(obs, image=obs["image"].astype(np.float32))
        assert policy.act(same) == a
    vec = gym.make_vec("pgvl/Grid-v0", num_envs=3)
    batch, _ = vec.reset(seed=2)
    for policy in checkpoints.values():
        k = policy.act(batch)
        assert k.shape == (3,) and vec.action_space.contains(k.astype(np.int64))


def test_the_core_refuses_non_finite_values_itself(checkpoints):
    # The extension module checks its own input too, for callers of `pgvl._pgvl`.
    core = checkpoints["policy"]._core
    x = np.array([[3.0, 3.0]], np.float32).tobytes()
    y = np.array([[9.0, NAN]], np.float32).tobytes()
    raises(lambda: core.act(x, y, b"", 1), ValueError, ["y", "(0, 1)"])
    raises(lambda: core.act(x, x + x, b"", 1), ValueError, "y")


def test_generate_removes_the_staging_folder_a_killed_run_left(tmp_path):
    # What a `kill -9` of `pgvl.generate` leaves: its staging folder, half written.
    out = tmp_path / "data"
    stale = tmp_path / ".data.partial-4194304"
    stale.mkdir()
    (stale / "plan.safetensors").write_bytes(b"half")
    pgvl.generate("grid", out, splits=TINY)
    assert not stale.exists()
    assert leftovers(tmp_path) == []
    assert sorted(os.listdir(out)) == [".pgvl", "auto.safetensors", "config.json", "demo.safetensors", "plan.safetensors", "test.safetensors"]
