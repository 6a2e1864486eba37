"""Shared fixtures: the repository's datasets and the command-line program
(``CBDO_BIN``, else ``target/release/cbdo`` or ``target/debug/cbdo``) to
compare with."""

import json
import os
import pathlib
import signal
import subprocess
import sys
import textwrap
import time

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


def interrupted(script):
    """Runs ``script`` in a fresh Python, which prints "ready" before its
    long call; sends it SIGINT half a second later. Returns its exit code,
    its standard error and how long it took to stop."""
    p = subprocess.Popen([sys.executable, "-c", textwrap.dedent(script)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        time.sleep(0.5)
        t0 = time.perf_counter()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
        return p.returncode, err, time.perf_counter() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
