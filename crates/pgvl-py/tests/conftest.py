"""Where the `pgvl` command-line program is: `PGVL_BIN`, else the cargo target folder."""

import os
import pathlib
import shutil

import pytest

REPO = pathlib.Path(__file__).resolve().parents[3]


@pytest.fixture(scope="module")
def pgvl_bin() -> str:
    candidates = [os.environ.get("PGVL_BIN")]
    target = os.environ.get("CARGO_TARGET_DIR", str(REPO / "target"))
    candidates += [os.path.join(target, "debug", "pgvl"), os.path.join(target, "release", "pgvl"), shutil.which("pgvl")]
    for c in candidates:
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    pytest.fail("the pgvl program was not found: build it (`cargo build -p pgvl`) or set PGVL_BIN")
