"""Shared fixtures: the repository's datasets and the command-line program
(``CBDO_BIN``, else ``target/release/cbdo`` or ``target/debug/cbdo``) to
compare with."""

import json
import os
import pathlib
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
GRIDS = ROOT / "data" / "grids"


def grid(name):
    """The physical and communication edge lists of a dataset."""
    return GRIDS / f"{name}.csv", GRIDS / f"{name}.comm.csv"


def _binary():
    env = os.environ.get("CBDO_BIN")
    if env:
        if not pathlib.Path(env).is_file():
            raise RuntimeError(f"CBDO_BIN={env} is not a file")
        return env
    for profile in ("release", "debug"):
        p = ROOT / "target" / profile / "cbdo"
        if p.is_file():
            return str(p)
    return None


@pytest.fixture(scope="session")
def cli():
    """Runs the command-line program; returns (exit code, stdout, stderr)."""
    exe = _binary()
    if exe is None:
        pytest.skip("no cbdo binary: build it (cargo build --release) or set CBDO_BIN")

    def run(*args):
        p = subprocess.run([exe, *map(str, args)], capture_output=True, text=True, timeout=600)
        return p.returncode, p.stdout, p.stderr

    return run


def read_json(path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)
