#!/usr/bin/env bash
# Build VAMP (KavrakiLab/vamp, C++ + nanobind Python binding) from source, offline,
# and install its Python package `vamp` (distribution "vamp-planner") into a Python
# environment.
#
# Usage:
#   bench/vamp/build.sh VAMP_SRC DEPS_DIR [VENV]
#   bench/vamp/build.sh --prepare-deps MIRROR_DIR DEPS_DIR    # optional helper, see below
#
#   VAMP_SRC   a work tree of VAMP (checked: commit f6de6a7).  A bare mirror can be
#              turned into one with `git clone /work/.mirror/KavrakiLab+vamp/repo
#              /tmp/vamp-src` (a few large mesh/gif blobs are absent from the mirror;
#              checkout of those fails harmlessly -- they are not needed to build).
#   DEPS_DIR   a directory holding the dependency sources CPM would download:
#                nigh/          github.com/kavrakilab/nigh      @ 97130999440647c204e0265d05a997dbd8da4e70
#                pdqsort/       github.com/orlp/pdqsort         @ b1ef26a55cdb60d236a5cb199c4234c704f46726
#                SIMDxorshift/  github.com/lemire/SIMDxorshift  @ 857c1a01df53cf1ee1ae8db3238f0ef42ef8e490
#                CPM.cmake      CPM.cmake v0.40.1 release asset (sha256 117cbf27...ddc3ec); it equals
#                               cmake/CPM.cmake at tag v0.40.1 with CURRENT_CPM_VERSION set to 0.40.1
#                nanobind/      (optional) github.com/wjakob/nanobind @ 9a25aed8 (VAMP's pin) with
#                               ext/robin_map = github.com/Tessil/robin-map @ 4ec1bf19.  If absent,
#                               the pip `nanobind` package is used instead (installed as 2.8.0 if
#                               missing) through a generated wrapper CMakeLists.txt: find_package
#                               cannot take it, as VAMP's commit pin means "version 0" to CPM.
#              `--prepare-deps MIRROR_DIR DEPS_DIR` fills DEPS_DIR from bare git mirrors laid out
#              as MIRROR_DIR/<owner>+<name>/repo (what the `fetch` tool produces), at the pins above.
#   VENV       optional virtualenv to install into (created if missing).  Without it, the
#              `python3` on PATH is used (the current environment).
#
# Environment knobs:
#   VAMP_BUILD_DIR  build directory (default /tmp/vamp-build)
#   VAMP_ROBOTS     robots to compile: "panda" (default: the only one the MBM Panda benchmark needs,
#                   and each robot is a large translation unit), or "all" for VAMP's pyproject list
#                   sphere;ur5;panda;fetch;baxter, or an explicit list like "sphere;panda".
#   JOBS            parallel compile jobs (default 2); compilation is run under `nice`.
#
# What it needs: g++ (C++17), Eigen 3.4 headers (Debian: apt-get install libeigen3-dev; otherwise
# CPM would try to download Eigen), Python >= 3.8 with pip, and the pip packages scikit-build-core,
# cmake (<4), ninja, numpy, typing_extensions (+ nanobind if DEPS_DIR/nanobind is absent) -- these are
# installed from the pip registry if missing.  No network access besides that is required.
#
# How offline works: VAMP's cmake/FetchInitCPM.cmake does
#   file(DOWNLOAD .../CPM.cmake ${CMAKE_BINARY_DIR}/cmake/CPM.cmake EXPECTED_HASH SHA256=...)
# CMake skips that download when the destination already exists with the expected hash, so the
# local CPM.cmake is copied there before configuring.  The GitHub dependencies are given to CPM
# as CPM_<name>_SOURCE overrides (which CPM honours before anything else).  No VAMP file is patched.
#
# Build type / flags are VAMP's defaults for its Python wheel: Release, -O3 plus VAMP_FAST_ARGS,
# VAMP_ARCH="-march=native -mavx2" (x86_64), VAMP_LTO=OFF (pyproject.toml).  VAMP's SIMD layer on
# x86_64 is AVX2 (__m256, 8 x float32) regardless of AVX-512 being present; -march=native lets the
# compiler use AVX-512 elsewhere.
set -euo pipefail

die() { echo "build.sh: $*" >&2; exit 1; }

prepare_deps() {
    local mirror=$1 deps=$2
    mkdir -p "$deps"
    co() { # mirror-name dest commit
        rm -rf "$deps/$2"
        git clone -q --no-checkout "$mirror/$1/repo" "$deps/$2"
        # Missing (large, unneeded) blobs in a snapshot make checkout complain; the rest is written.
        git -C "$deps/$2" checkout -q "$3" 2>/dev/null || echo "note: $2: some files not checked out" >&2
        echo "$2 @ $(git -C "$deps/$2" rev-parse HEAD)"
    }
    co KavrakiLab+nigh nigh 97130999440647c204e0265d05a997dbd8da4e70
    co orlp+pdqsort pdqsort b1ef26a55cdb60d236a5cb199c4234c704f46726
    co lemire+SIMDxorshift SIMDxorshift 857c1a01df53cf1ee1ae8db3238f0ef42ef8e490
    if [[ -d "$mirror/wjakob+nanobind/repo" && -d "$mirror/Tessil+robin-map/repo" ]]; then
        co wjakob+nanobind nanobind 9a25aed8a7edfe60ef9ad1c911e57667bc4916c4
        rmdir "$deps/nanobind/ext/robin_map" 2>/dev/null || true
        co Tessil+robin-map nanobind/ext/robin_map 4ec1bf19c6a96125ea22062f38c2cf5b958e448e
    fi
    git --git-dir="$mirror/cpm-cmake+CPM.cmake/repo" show v0.40.1:cmake/CPM.cmake |
        sed 's/^set(CURRENT_CPM_VERSION 1.0.0-development-version)$/set(CURRENT_CPM_VERSION 0.40.1)/' \
            >"$deps/CPM.cmake"
    echo "CPM.cmake sha256 $(sha256sum "$deps/CPM.cmake" | cut -d' ' -f1)"
}

if [[ ${1:-} == --prepare-deps ]]; then
    [[ $# -eq 3 ]] || die "usage: $0 --prepare-deps MIRROR_DIR DEPS_DIR"
    prepare_deps "$2" "$3"
    exit 0
fi

[[ $# -ge 2 && $# -le 3 ]] || die "usage: $0 VAMP_SRC DEPS_DIR [VENV]   (see header)"
SRC=$(realpath "$1")
DEPS=$(realpath "$2")
VENV=${3:-}
BUILD=${VAMP_BUILD_DIR:-/tmp/vamp-build}
JOBS=${JOBS:-2}
ROBOTS=${VAMP_ROBOTS:-panda}
if [[ $ROBOTS == all ]]; then ROBOTS="sphere;ur5;panda;fetch;baxter"; fi
STRUCTS=$(python3 - "$ROBOTS" <<'EOF'
import sys
names = {"sphere": "Sphere", "ur5": "UR5", "panda": "Panda", "fetch": "Fetch", "baxter": "Baxter"}
print(";".join(names[r] for r in sys.argv[1].split(";")))
EOF
) || die "unknown robot in VAMP_ROBOTS=$ROBOTS"

[[ -f $SRC/CMakeLists.txt && -f $SRC/pyproject.toml ]] || die "$SRC is not a VAMP work tree"
for d in nigh pdqsort SIMDxorshift; do [[ -d $DEPS/$d ]] || die "missing $DEPS/$d"; done
[[ -f $DEPS/CPM.cmake ]] || die "missing $DEPS/CPM.cmake"
want=117cbf2711572f113bab262933eb5187b08cfc06dce0714a1ee94f2183ddc3ec
got=$(sha256sum "$DEPS/CPM.cmake" | cut -d' ' -f1)
[[ $got == "$want" ]] || die "$DEPS/CPM.cmake has sha256 $got, VAMP expects $want (v0.40.1)"

if [[ -n $VENV ]]; then
    [[ -x $VENV/bin/python ]] || python3 -m venv "$VENV"
    PY=$(realpath "$VENV")/bin/python
else
    PY=$(command -v python3)
fi
echo "python: $PY ($("$PY" --version))"

# Eigen: VAMP uses find_package(Eigen3) and only downloads it when that fails.
if ! [[ -f /usr/share/eigen3/cmake/Eigen3Config.cmake || -f /usr/lib/cmake/eigen3/Eigen3Config.cmake ||
        -f /usr/local/share/eigen3/cmake/Eigen3Config.cmake ]]; then
    echo "Eigen3 not found; trying apt-get install libeigen3-dev" >&2
    apt-get install -y libeigen3-dev || die "install Eigen 3.4 (libeigen3-dev) first"
fi

# Build-time Python packages (from the pip registry if missing).
need=()
"$PY" -c 'import scikit_build_core' 2>/dev/null || need+=("scikit-build-core>=0.10")
"$PY" -c 'import cmake' 2>/dev/null || need+=("cmake>=3.16,<4")
"$PY" -c 'import ninja' 2>/dev/null || need+=(ninja)
"$PY" -c 'import numpy' 2>/dev/null || need+=(numpy)
"$PY" -c 'import typing_extensions' 2>/dev/null || need+=(typing_extensions)
if [[ ! -f $DEPS/nanobind/CMakeLists.txt ]]; then
    # 2.8.0: the release VAMP's pinned commit (v2.8.0-7-g9a25aed8) is based on.
    "$PY" -c 'import nanobind' 2>/dev/null || need+=("nanobind==2.8.0")
fi
if [[ ${#need[@]} -gt 0 ]]; then
    echo "pip installing build requirements: ${need[*]}"
    "$PY" -m pip install "${need[@]}"
fi

mkdir -p "$BUILD/cmake"
cp "$DEPS/CPM.cmake" "$BUILD/cmake/CPM.cmake"   # where FetchInitCPM.cmake downloads it to

defs=(
    -C "build-dir=$BUILD"
    -C "cmake.define.CPM_nigh_SOURCE=$DEPS/nigh"
    -C "cmake.define.CPM_pdqsort_SOURCE=$DEPS/pdqsort"
    -C "cmake.define.CPM_SIMDxorshift_SOURCE=$DEPS/SIMDxorshift"
    -C "cmake.define.VAMP_ROBOT_MODULES=$ROBOTS"
    -C "cmake.define.VAMP_ROBOT_STRUCTS=$STRUCTS"
    -C "cmake.define.FETCHCONTENT_FULLY_DISCONNECTED=ON"
    -C "build.verbose=true"
)
if [[ -f $DEPS/nanobind/CMakeLists.txt ]]; then
    [[ -f $DEPS/nanobind/ext/robin_map/include/tsl/robin_map.h ]] ||
        die "$DEPS/nanobind lacks ext/robin_map (Tessil/robin-map)"
    defs+=(-C "cmake.define.CPM_nanobind_SOURCE=$DEPS/nanobind")
    echo "nanobind: local source $DEPS/nanobind @ $(git -C "$DEPS/nanobind" rev-parse --short HEAD 2>/dev/null || echo '?')"
else
    # VAMP asks CPM for nanobind at a commit (version "0"), so find_package(nanobind 0) rejects the
    # pip package (its config-version file demands the same major version).  Give CPM instead a
    # one-file source dir whose CMakeLists.txt just includes the pip package's nanobind-config.cmake
    # (what nanobind's own CMakeLists.txt does when used as a subproject).
    nbcmake=$("$PY" -m nanobind --cmake_dir)
    mkdir -p "$BUILD/nanobind-pip"
    cat >"$BUILD/nanobind-pip/CMakeLists.txt" <<NBEOF
cmake_minimum_required(VERSION 3.15...3.27)
project(nanobind LANGUAGES CXX)
include("$nbcmake/nanobind-config.cmake")
NBEOF
    defs+=(-C "cmake.define.CPM_nanobind_SOURCE=$BUILD/nanobind-pip")
    echo "nanobind: pip package $("$PY" -c 'import nanobind; print(nanobind.__version__)') ($nbcmake)"
fi

# Record which VAMP commit is being built (mbm_vamp.py reports it).
commit=$(git -C "$SRC" rev-parse HEAD 2>/dev/null || echo unknown)
echo "VAMP source: $SRC @ $commit; robots: $ROBOTS; build dir: $BUILD; jobs: $JOBS"

start=$(date +%s)
# --no-build-isolation: use the build tools installed above, never fetch a build env.
CMAKE_BUILD_PARALLEL_LEVEL=$JOBS nice -n 10 "$PY" -m pip install -v --no-build-isolation --no-deps \
    --no-index "${defs[@]}" "$SRC"
end=$(date +%s)
echo "$commit" >"$BUILD/vamp_commit.txt"
echo "build+install took $((end - start)) s"

# Smoke test (outside the source tree so the installed package is imported).
(cd / && "$PY" - <<'EOF'
import vamp
print("vamp imported from", vamp.__file__, "robots:", vamp.robots)
print("panda dimension", vamp.panda.dimension())
EOF
)
