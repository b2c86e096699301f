"""Fixtures: the durian binary and small real runs made with it."""

import os
import shutil
import subprocess
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def durian_binary() -> str:
    """$DURIAN (the Rust tests set it to their build), else the release
    build of this checkout, else `durian` on PATH."""
    for candidate in (os.environ.get("DURIAN"), REPO / "target" / "release" / "durian", shutil.which("durian")):
        if candidate and Path(candidate).is_file():
            return str(candidate)
    pytest.fail("no durian binary: build it (cargo build --release) or set DURIAN to it")


@pytest.fixture(scope="session")
def durian_bin():
    exe = durian_binary()
    # durian.live() and the analyzers ask this binary for the schema.
    os.environ["DURIAN"] = exe
    return exe


def sim_args(durian_bin, out, n=300, rate=1e-2, strain=0.3, seed=3, extra=()):
    return [durian_bin, "sim", "--n", str(n), "--shear-rate", str(rate), "--strain", str(strain),
            "--frame-strain", "1e-3", "--seed", str(seed), "--threads", "1", "--out", str(out),
            "--quiet", *extra]


@pytest.fixture(scope="session")
def run_dir(durian_bin, tmp_path_factory):
    """A finished mean-drag run of 300 disks to strain 0.6 (about 9 MB, a
    few chunks), with rheology run over its log."""
    out = tmp_path_factory.mktemp("run") / "run"
    subprocess.run(sim_args(durian_bin, out, strain=0.6), check=True)
    subprocess.run([durian_bin, "analyze", "rheology", "--log", str(out / "frames.mcap"),
                    "--param", "from=0.2", "--no-publish"], check=True, capture_output=True)
    return out


@pytest.fixture
def run_id():
    return f"pytest-{uuid.uuid4().hex[:12]}"
